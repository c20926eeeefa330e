"""
The nodes' own parameters, beside the core groups (``ControllerParams``, ``Scenario``).

Pure data, defined with ``core.params.parameter`` like the core groups, so that the ROS
declarations, the params files and the offline reader check them by the same rules.
Every one of them is read-only on the node (set at start-up: params file or ``-p``).
"""
from __future__ import annotations

from dataclasses import dataclass

from circumnav_ros.core.params import ControllerParams, parameter, Parameters, same_as


@dataclass(frozen=True)
class ControllerOptions(Parameters):
    """The controller node's own parameters (outputs), besides ``ControllerParams``."""

    cmd_vel_stamped: bool = parameter(False, 'publish geometry_msgs/TwistStamped on cmd_vel '
                                      '(diff_drive_controller)')
    wheel_radius: float = parameter(0.021, 'wheel radius for the wheel_velocities JointState '
                                    '(Khepera IV)', 'm', 1e-4, 10.0)
    frame_id: str = parameter('base_link', 'frame_id of TwistStamped and JointState headers')
    autostart: bool = parameter(True, 'configure and activate at start (lifecycle); false: '
                                'wait unconfigured for a lifecycle manager')
    peers: tuple[str, ...] = parameter((), 'fleet, all-pairs ranging: the fleet\'s robots in '
                                       'ring order (counter-clockwise; this robot, by its '
                                       'namespace, may be among them), heard on '
                                       'peers/<name>/range and peers/<name>/target_range '
                                       'instead of the neighbour topics (empty: neighbours)')


@dataclass(frozen=True)
class SimRobotOptions(Parameters):
    """The sim_robot node's own parameters (time, lockstep, frames), besides ``Scenario``."""

    cmd_vel_stamped: bool = parameter(False, 'subscribe geometry_msgs/TwistStamped on cmd_vel')
    publish_clock: bool = parameter(False, 'own simulated time: publish /clock (use_sim_time '
                                    'on the other nodes)')
    lockstep: bool = parameter(False, 'step only when the command for the last range arrived')
    lockstep_timeout: float = parameter(0.2, 'lockstep: wall-clock wait for the command before '
                                        'stepping with the held one', 's', 1e-3, 60.0)
    lockstep_subscribers: int = parameter(1, 'lockstep: start once this many subscribers hear '
                                          'range and odom (the controller, plus e.g. a '
                                          'recorder)', '', 1, 100)
    stop_after: float = parameter(0.0, 'stop stepping (hold the pose, publish nothing more) '
                                  'once the simulated time reaches this (0: never)', 's',
                                  0.0, 1.0e6)
    frame_id: str = parameter('base_link', 'frame_id of the range messages')
    odom_frame: str = parameter('odom', 'odometry frame')
    base_frame: str = parameter('base_link', 'robot body frame')


@dataclass(frozen=True)
class MocapRangeOptions(Parameters):
    """The mocap_range node's parameters."""

    fixed_target: bool = parameter(False, 'use target_x, target_y instead of target_pose')
    target_x: float = parameter(0.0, 'fixed target x (fixed_target)', 'm', -1e3, 1e3)
    target_y: float = parameter(0.0, 'fixed target y (fixed_target)', 'm', -1e3, 1e3)
    max_target_age: float = parameter(0.5, 'no range when the target pose is older than this '
                                      'relative to the robot pose (0: no check)', 's', 0.0,
                                      3600.0)
    frame_id: str = parameter('base_link', 'frame_id of the range messages')
    min_range: float = parameter(0.0, 'Range.min_range (0 with max_range 0: not filled)', 'm',
                                 0.0, 1e3)
    max_range: float = parameter(0.0, 'Range.max_range (0 with min_range 0: not filled)', 'm',
                                 0.0, 1e3)

    def rules(self) -> list[str]:
        """Return the cross-field rules this set breaks."""
        if self.max_range < self.min_range:
            return [f'max_range: must be >= min_range ({self.min_range:g}) '
                    f'(got {self.max_range!r})']
        return []


@dataclass(frozen=True)
class AnnulusOptions(Parameters):
    """
    The annulus a node draws (``markers``) and fleet_sim draws its starts in: r_i, d, r_o.

    The controller's values (declared once: the simulators and mocap_range take them from
    the params file's controller section).
    """

    desired_radius: float = same_as(ControllerParams, 'desired_radius')
    safe_radius: float = same_as(ControllerParams, 'safe_radius')
    sensing_radius: float = same_as(ControllerParams, 'sensing_radius')

    def rules(self) -> list[str]:
        """Return the cross-field rules this set breaks."""
        if not self.safe_radius < self.desired_radius < self.sensing_radius:
            return [f'desired_radius: must lie between safe_radius ({self.safe_radius:g}) and '
                    f'sensing_radius ({self.sensing_radius:g}) (got {self.desired_radius!r})']
        return []

    @property
    def radii(self) -> tuple[float, float, float]:
        """Return (r_i, d, r_o)."""
        return self.safe_radius, self.desired_radius, self.sensing_radius
