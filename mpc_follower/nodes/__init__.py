"""ROS 2 nodes of mpc_follower."""
