"""
Params files (``config/*.yaml``), ``--ros-args`` and the nodes' own parameter groups.

Read by the same rules as the nodes (``core.params``): ``params_file`` reads a file's
sections and builds the controller's parameters, the simulated robot's scenario and the
fleet; ``ros_arguments`` checks a node executable's ``--ros-args`` before rclpy starts;
``options`` holds the nodes' own parameters. YAML, no rclpy.
"""
from circumnav_ros.config.params_file import (check_section, command_overrides, ConfigError,
                                              controller_params, CONTROLLER_NODE_ONLY, load,
                                              load_fleet, load_run, NODES, parse_assignment,
                                              parse_yaml, read_all_sections, read_sections,
                                              read_text, ROS_COMMON, Run, scenario,
                                              SIM_ROBOT_NODE_ONLY, simulator_parameters)
from circumnav_ros.config.ros_arguments import node_arguments

__all__ = ['check_section', 'command_overrides', 'ConfigError', 'controller_params',
           'CONTROLLER_NODE_ONLY', 'load', 'load_fleet', 'load_run', 'node_arguments', 'NODES',
           'parse_assignment', 'parse_yaml', 'read_all_sections', 'read_sections', 'read_text',
           'ROS_COMMON', 'Run', 'scenario', 'SIM_ROBOT_NODE_ONLY', 'simulator_parameters']
