<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jam_controller</name>
  <version>0.1.0</version>
  <description>Planner (target direction or pose to valve pattern and pressure) and simulated valve driver.</description>
  <maintainer email="dev@jam-stack.invalid">jam stack developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>jam_model</exec_depend>
  <exec_depend>jam_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- jam.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend version_gte="1.21.5">python3-numpy</exec_depend>
  <exec_depend version_gte="1.8.0">python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- board:=serial (boards/serial.py, virtual_board) and board:=modbus (boards/modbus.py) -->
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-pymodbus</exec_depend>
  <!-- the demo's plots -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- recording and replay (make demo, target record, replay): rosbags has no rosdep key; it is
       installed with pip (requirements.txt: rosbags==0.11.9) and imported only by those tools. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
