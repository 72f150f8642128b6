<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dhc_create3_bridge</name>
  <version>0.1.0</version>
  <description>iRobot Create 3 / TurtleBot 4 base in place of create_driver: cmd_vel in; odom, hazards, battery, diagnostics out, over the robot's own ROS 2 topics.</description>
  <maintainer email="dhc-maintainers@example.com">dhc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>irobot_create_msgs</exec_depend>
  <exec_depend>dhc_interfaces</exec_depend>
  <exec_depend>dhc_ros_util</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <dhc_pip_depend>dhc_hardware</dhc_pip_depend>
  </export>
</package>
