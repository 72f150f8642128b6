<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dhc_bringup</name>
  <version>0.1.0</version>
  <description>Team description, process launcher/supervisor and the dhc-mission command for dhc robot teams.</description>
  <maintainer email="dhc-maintainers@example.com">dhc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>dhc_interfaces</exec_depend>
  <exec_depend>dhc_recorder</exec_depend>
  <exec_depend>dhc_visualization</exec_depend>
  <exec_depend>dhc_ros_util</exec_depend>
  <!-- robot_container (composition: robot) imports the robot nodes -->
  <exec_depend>dhc_create_driver</exec_depend>
  <exec_depend>dhc_create3_bridge</exec_depend>
  <exec_depend>dhc_servo_driver</exec_depend>
  <exec_depend>dhc_stereo_driver</exec_depend>
  <exec_depend>dhc_triangulation</exec_depend>
  <exec_depend>dhc_navigation</exec_depend>
  <exec_depend>dhc_auction</exec_depend>
  <exec_depend>dhc_lifecycle_manager</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
