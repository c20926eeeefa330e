"""
The ROS shell around the core: parameters, options, diagnostics, executor, recorder.

``options`` is pure (the offline tools read it); the other modules import rclpy.
"""
