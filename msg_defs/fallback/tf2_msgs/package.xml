<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- A stand-in for ROS 2's tf2_msgs (TFMessage only), built into the venv by `make setup`
       only when the PyPI ROS wheels provide no tf2_msgs. COLCON_IGNORE keeps it out of a
       colcon workspace: there the real tf2_msgs of the ROS 2 install is used. -->
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>TFMessage (the message of /tf and /tf_static), the same definition as ROS 2's tf2_msgs.</description>
  <maintainer email="ldog@example.org">ldog developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
