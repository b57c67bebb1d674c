<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- bond's messages (ros/bond_core, branch ros2, commit e6d0fc2cf132: msg/Status.msg and
       msg/Constants.msg, the definitions unchanged, so the type names and type hashes are the
       upstream ones), built from source by scripts/build_interfaces.sh where no ROS install
       provides bond. On a ROS install the system's bond is used and this directory is
       ignored (COLCON_IGNORE). -->
  <name>bond</name>
  <version>4.0.0</version>
  <description>bond/msg/Status and Constants, as in ROS 2's bond_core (built locally).</description>
  <maintainer email="maintainers@mpc-follower.org">mpc_follower maintainers</maintainer>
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
