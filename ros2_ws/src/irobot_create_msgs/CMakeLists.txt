# The few irobot_create_msgs types the dhc Create 3 bridge uses, built from the published
# definitions (iRobotEducation/irobot_create_msgs 2.1.0, the version Humble and Jazzy
# robots run) for installs where the released package is not available (pip wheels).
# Field names and types are exactly upstream's, so the RIHS01 type hashes match a real
# robot (tests/unit/test_irobot_create_msgs_hash.py); the comments are ours.
# On a full ROS install with ros-jazzy-irobot-create-msgs this package is skipped
# (scripts/setup.sh passes --packages-skip; see README.md).
cmake_minimum_required(VERSION 3.8)
project(irobot_create_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
set(create_msg_deps builtin_interfaces std_msgs)
foreach(dep ${create_msg_deps})
  find_package(${dep} REQUIRED)
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DockStatus.msg"
  "msg/HazardDetection.msg"
  "msg/HazardDetectionVector.msg"
  "msg/KidnapStatus.msg"
  DEPENDENCIES ${create_msg_deps}
)

include(cmake/fix_wheel_python_includes.cmake)
dhc_fix_wheel_python_includes(${create_msg_deps})

ament_export_dependencies(rosidl_default_runtime)
ament_package()
