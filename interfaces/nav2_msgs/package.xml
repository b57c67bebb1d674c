<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- A subset of Nav2 Jazzy's nav2_msgs (ros-navigation/navigation2, tag 1.3.13, commit
       f4108e5b1c2b: only action/FollowPath.action and msg/SpeedLimit.msg, the definitions
       unchanged, so the type names and type hashes are the upstream ones), built from source
       by scripts/build_interfaces.sh where no ROS install provides nav2_msgs. On a ROS
       install the system's nav2_msgs is used and this directory is ignored (COLCON_IGNORE). -->
  <name>nav2_msgs</name>
  <version>1.3.13</version>
  <description>FollowPath and SpeedLimit, as in Nav2 Jazzy's nav2_msgs (built locally).</description>
  <maintainer email="maintainers@mpc-follower.org">mpc_follower maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>nav_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
