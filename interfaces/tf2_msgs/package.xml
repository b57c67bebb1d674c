<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- A subset of ROS 2 Jazzy's tf2_msgs (only TFMessage, the definition unchanged, so the
       type name and type hash are the upstream ones), built from source by
       scripts/build_interfaces.sh where no ROS install provides tf2_msgs. On a ROS install
       the system's tf2_msgs is used and this directory is ignored (COLCON_IGNORE). -->
  <name>tf2_msgs</name>
  <version>0.36.14</version>
  <description>TFMessage, as in ROS 2 Jazzy's tf2_msgs (built locally for tests).</description>
  <maintainer email="maintainers@mpc-follower.org">mpc_follower maintainers</maintainer>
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
