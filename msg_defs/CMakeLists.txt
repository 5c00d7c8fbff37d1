cmake_minimum_required(VERSION 3.22)
project(ldog_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

include(${CMAKE_CURRENT_SOURCE_DIR}/pypi_include_fix.cmake)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FootForces.msg"
  "msg/RobotState.msg"
  "msg/TorqueCommand.msg"
  "msg/PolynomialSegment.msg"
  "msg/Footstep.msg"
  "msg/WalkPlan.msg"
  "msg/ControllerDiagnostics.msg"
  "msg/SimStatus.msg"
  "msg/ObstacleContacts.msg"
  "msg/HeightMap.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
