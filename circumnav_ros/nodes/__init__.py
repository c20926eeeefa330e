"""The ROS 2 nodes, one module per executable: controller, sim_robot, mocap_range."""
