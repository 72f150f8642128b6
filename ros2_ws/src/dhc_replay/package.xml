<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dhc_replay</name>
  <version>0.1.0</version>
  <description>dhc-replay: headless replay of a recorded bag through the robot's LandmarkEstimator (no rclpy), with damage-tolerant MCAP reading.</description>
  <maintainer email="dhc-maintainers@example.com">dhc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>dhc_triangulation</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <dhc_pip_depend>dhc_hardware</dhc_pip_depend>
    <dhc_pip_depend>planner_core</dhc_pip_depend>
  </export>
</package>
