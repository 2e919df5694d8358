"""The package's ROS 2 nodes (sim_node is a top-level package of its own)."""
