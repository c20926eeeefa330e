"""
The pure core: the law, its parameters, the controller's state machine, the certificates.

Standard library and numpy only (no clock, no I/O, no ROS). ``RangeController`` and
``ControllerParams`` are the API that scripts use: ``RangeController.update`` returns a
``Command`` or a ``Rejection``.
"""
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_controller import Command, RangeController, Rejection

__all__ = ['Command', 'ControllerParams', 'RangeController', 'Rejection']
