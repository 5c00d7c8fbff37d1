# A stand-in for ROS 2's tf2_msgs with its TFMessage only (see package.xml); built by the
# Makefile into the venv when no tf2_msgs is importable there.
cmake_minimum_required(VERSION 3.22)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The PyPI ROS wheels' imported targets name include folders of the machine that built
# them; drop those (the same fix as msg_defs/CMakeLists.txt).
include(${CMAKE_CURRENT_SOURCE_DIR}/../../pypi_include_fix.cmake)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
