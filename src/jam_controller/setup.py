from glob import glob

from setuptools import find_packages, setup

package_name = 'jam_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # Scenes are found by name through the ament index (jam_controller.scene_files).
        ('share/' + package_name + '/config/scenes', sorted(glob('config/scenes/*.yaml'))),
        ('share/' + package_name + '/config/boards', sorted(glob('config/boards/*.yaml'))),
        ('share/' + package_name + '/config', sorted(glob('config/*.rviz') + glob('config/*.json'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='jam stack developers',
    maintainer_email='dev@jam-stack.invalid',
    description=('Planner (target direction or pose to valve pattern and pressure) valve driver (lifecycle) with '
                 'simulated, serial and Modbus boards, virtual board.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner = jam_controller.planner_node:main',
            'valve_driver = jam_controller.valve_driver_node:main',
            'demo = jam_controller.demo:main',
            'target = jam_controller.target_cli:main',
            'replay = jam_controller.replay:main',
            'calibrate = jam_controller.calibrate:main',
            'display_config = jam_controller.display_configs:main',
            'virtual_board = jam_controller.virtual_board:main',
            'board_conformance = jam_controller.board_conformance:main',
            'modbus_conformance = jam_controller.modbus_conformance:main',
        ],
        # Valve boards by name (board:=<name>); a lab adds its own the same way, in its own package.
        'jam_controller.boards': [
            'sim = jam_controller.boards.sim:SimulatedBoard',
            'serial = jam_controller.boards.serial:SerialBoard',
            'modbus = jam_controller.boards.modbus:ModbusBoard',
        ],
    },
)
