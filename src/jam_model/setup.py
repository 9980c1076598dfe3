from setuptools import find_packages, setup

package_name = 'jam_model'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='jam stack developers',
    maintainer_email='dev@jam-stack.invalid',
    description=('Pure numpy/scipy models of tensile jamming fibers, Ogden actuators, constant-curvature chains '
                 'and membranes, plus the model node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'model = jam_model.model_node:main',
        ],
    },
)
