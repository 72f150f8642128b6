<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dhc_ros_util</name>
  <version>0.1.0</version>
  <description>Shared helpers of the dhc nodes (like nav2_util): declared parameters with descriptions, QoS profiles, diagnostics, lifecycle autostart.</description>
  <maintainer email="dhc-maintainers@example.com">dhc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
