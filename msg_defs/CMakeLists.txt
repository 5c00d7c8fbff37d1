cmake_minimum_required(VERSION 3.22)
project(ldog_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

# The PyPI ROS wheels export *__rosidl_generator_py targets whose include folders
# name the machine that built the wheels (/opt/python/...). CMake refuses imported
# targets with missing include folders, so drop those entries. A regular ROS 2
# install has no such entries and is left untouched.
get_property(_ldog_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _ldog_imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    list(FILTER _dirs EXCLUDE REGEX "^/opt/python/")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
  endif()
endforeach()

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
