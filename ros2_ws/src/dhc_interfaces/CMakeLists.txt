cmake_minimum_required(VERSION 3.8)
project(dhc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
set(dhc_msg_deps builtin_interfaces geometry_msgs std_msgs)
foreach(dep ${dhc_msg_deps})
  find_package(${dep} REQUIRED)
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AuctionState.msg"
  "msg/Bid.msg"
  "msg/CreateHazards.msg"
  "msg/LandmarkEstimate.msg"
  "msg/LandmarkEstimateArray.msg"
  "msg/LandmarkSighting.msg"
  "msg/NavigationTask.msg"
  "msg/PairDecision.msg"
  "msg/StereoObservation.msg"
  "msg/TaskStatus.msg"
  DEPENDENCIES ${dhc_msg_deps}
)

include(cmake/fix_wheel_python_includes.cmake)
dhc_fix_wheel_python_includes(${dhc_msg_deps} std_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
