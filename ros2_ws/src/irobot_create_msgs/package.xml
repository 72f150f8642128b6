<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>irobot_create_msgs</name>
  <version>2.1.0</version>
  <description>Subset of the iRobot Create 3 interfaces (HazardDetection, HazardDetectionVector, DockStatus, KidnapStatus) built from the published irobot_create_msgs 2.1.0 definitions, for installs without the released package. Skipped where the released package is installed.</description>
  <maintainer email="dhc-maintainers@example.com">dhc maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
