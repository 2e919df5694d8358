"""ROS 2 simulator node package (dynamics simulator standing in for motion capture); the node itself is built on quad_mrp_control.core.dynamics."""
