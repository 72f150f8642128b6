# tf2_msgs/TFMessage (the message of /tf and /tf_static) built from the published
# definition (ros2/geometry2, tf2_msgs 0.36.x, Jazzy) for installs where the released
# package is not available (pip wheels). The field name and type are exactly upstream's,
# so the RIHS01 type hash matches every real TF publisher and subscriber
# (tests/unit/test_tf2_msgs_hash.py). On a full ROS install the released tf2_msgs is used
# and this package is skipped (scripts/setup.sh passes --packages-skip; see README.md).
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
set(tf2_msg_deps builtin_interfaces geometry_msgs)
foreach(dep ${tf2_msg_deps})
  find_package(${dep} REQUIRED)
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES ${tf2_msg_deps}
)

include(cmake/fix_wheel_python_includes.cmake)
# geometry_msgs brings std_msgs in: its wheel target needs the same fix.
dhc_fix_wheel_python_includes(${tf2_msg_deps} std_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
