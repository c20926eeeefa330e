"""
Bag tools: read any ROS bag, replay it through the controller, write MCAP bags.

Imports rosbags and the core, never rclpy.
"""
