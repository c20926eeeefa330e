"""
One robot over DDS: ``sim_robot`` and ``controller`` in lockstep, recorded, summarised.

The simulated robot owns time (/clock) and steps in lockstep with the controller, one DDS
round trip per range sample: the machine's speed changes the wall time, not the run. The
recording holds range, cmd_vel, wheel_speeds, odom, target_pose, /diagnostics and markers
(the annulus, which Foxglove draws); the
summary and the four panels are read back from it (with the target's recorded path when
it moves).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
import time
from typing import Any, TYPE_CHECKING

from circumnav_ros.demo.children import DemoError, node_command
from circumnav_ros.demo.reading import distinct_steps, read_run, trajectory
from circumnav_ros.demo.recording import (annulus_parameters, LOCKSTEP_TIMEOUT,
                                          node_parameters, Plan, record_plan)

if TYPE_CHECKING:
    from circumnav_ros.config import Run

TOPICS = ('range', 'cmd_vel', 'wheel_speeds', 'odom', 'target_pose', '/diagnostics', 'markers')
# the recorder hears a publisher on each of these before sim_robot may start stepping
HEARD = ('/range', '/odom', '/target_pose', '/clock', '/cmd_vel', '/wheel_speeds')


def plan(args: argparse.Namespace, run: Run) -> tuple[dict[str, Any], Plan]:
    """Return the recorded topics (name -> type) and the node processes of a single run."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from std_msgs.msg import Float64MultiArray
    from visualization_msgs.msg import MarkerArray

    # the commands go as TwistStamped, stamped with the range they answer: the recording
    # then pairs each command with its range exactly (``circumnav replay``), however late
    # the recorder hears either
    types = dict(zip(TOPICS, (Range, TwistStamped, Float64MultiArray, Odometry, PoseStamped,
                              DiagnosticArray, MarkerArray)))
    # lockstep starts once the controller, the recorder and run_nodes' gate are subscribed; the
    # sim stops by itself at the duration and stays up until every message is recorded
    sim = node_parameters(run.scenario, **annulus_parameters(run.params),
                          publish_clock=True, lockstep=True,
                          lockstep_subscribers=3, cmd_vel_stamped=True,
                          lockstep_timeout=LOCKSTEP_TIMEOUT, stop_after=run.scenario.duration)
    controller = node_parameters(run.params, use_sim_time=True, cmd_vel_stamped=True)
    return types, Plan(nodes=[('controller', node_command('controller', args.config,
                                                          **controller)),
                              ('sim_robot', node_command('sim_robot', args.config, **sim))],
                       heard=HEARD, gate={'range': types['range'], 'odom': types['odom']},
                       answers={'range': ('cmd_vel', 'wheel_speeds')}, quiet=('odom',))


def demo(args: argparse.Namespace, run: Run, bag: Path, png: Path
         ) -> tuple[dict[str, Any], bool]:
    """Record ``run`` into ``bag``, draw its four panels to ``png``; return (summary, success)."""
    from circumnav_ros.sim import target as target_motion
    from circumnav_ros.sim.closed_loop import judge, summarize

    params, scenario = run.params, run.scenario
    start = time.monotonic()
    types, run_plan = plan(args, run)
    counts = record_plan(args, bag, types, run_plan, scenario)
    wall = time.monotonic() - start
    recording = read_run(bag)
    recorded = len(distinct_steps(recording['odom']))
    if recorded < scenario.steps:
        first = recording['odom'][0, 0] if len(recording['odom']) else math.nan
        raise DemoError(f'the recording has {recorded} of the run\'s {scenario.steps} steps '
                        f'(the first at t = {first:.2f} s): the recorder missed messages')
    traj = trajectory(recording)
    if len(traj.t) < 2:
        raise DemoError(f'too short to summarise: {len(traj.t)} step(s), {counts}')
    summary = summarize(traj, params)
    last = recording['diagnostics'][-1] if recording['diagnostics'] else {}
    low = float(last.get('certified_range_low', 'nan'))
    high = float(last.get('certified_range_high', 'nan'))
    # the controller's own estimate, as its last diagnostics said it
    estimate = float(last.get('target_speed_estimate', 'nan'))
    summary['target_speed_estimate'] = estimate if math.isfinite(estimate) else None
    summary['sensor'] = sensor_line(last, scenario)
    moving = target_motion.motion(scenario).speed > 0.0
    from circumnav_ros.figures import four_panels
    four_panels(png, traj.t, traj.range, traj.angular, params,
                xy=(traj.x, traj.y),
                target=(traj.target_x, traj.target_y) if moving
                else (scenario.target_x, scenario.target_y),
                # the certificate (Theorem 4) is a static target's
                e_r_bounds=(low - params.desired_radius, high - params.desired_radius)
                if math.isfinite(low) and not moving else None,
                title=f'{args.config.name}: DDS, lockstep, {scenario.range_rate_hz:g} Hz')
    summary.update({'target_motion': scenario.target_motion,
                    'target_end': [round(float(traj.target_x[-1]), 4),
                                   round(float(traj.target_y[-1]), 4)],
                    'certified_range': [low, high], 'simulated_s': float(traj.t[-1]),
                    'wall_s': round(wall, 2), 'messages': counts})
    complete = bool(traj.t[-1] >= scenario.duration - 1.5 / scenario.range_rate_hz)
    summary['outcome'] = outcome(summary, complete, moving, scenario.noise_std)
    return summary, bool(summary['barrier_held'] and (moving or judge(
        summary, scenario.noise_std)[0]) and complete)


def sensor_line(diagnostics: dict[str, str], s: Any) -> str:
    """
    Say what the controller estimated of its range input beside the model's true values.

    Its diagnostics (``core.range_quality``): the noise, the age of a range when it arrived
    (the measurement latency; the link's delay after it is not seen from the controller),
    the rate and the fraction of outliers the gate rejected.
    """
    def value(key: str) -> float:
        return float(diagnostics.get(key, 'nan'))
    return (f'noise {value("range_noise_estimate"):.4f} m (model {s.noise_std:g}), age '
            f'{value("range_age"):.3f} s (model latency {s.measurement_latency:g}), rate '
            f'{value("range_rate_hz"):.0f} Hz (model {s.range_rate_hz:g}, {s.dropout:.0%} '
            f'lost), outliers rejected {value("outlier_fraction"):.1%} (model '
            f'{s.outlier_probability:.0%})')


def outcome(summary: dict[str, Any], complete: bool, moving: bool = False,
            noise_std: float = 0.0) -> str:
    """
    Say in one line what the exit status judges: the barrier, convergence, the duration.

    Convergence is judged by the range noise of the sensor model (``closed_loop.goal``: a
    noisy sensor is held to the preflight's settled or near). A moving target is not
    converged to: its run is judged by the barrier and the duration, and the line gives the
    steady radial error instead.
    """
    from circumnav_ros.sim.closed_loop import judge, RADIAL_ERROR_WINDOW

    if moving:
        error = summary.get('radial_error_p95')
        middle = 'steady radial error ' + (
            'unknown' if error is None or not math.isfinite(error) else
            f'{error * 100:.1f} cm (p95 of |r - d| over the last {RADIAL_ERROR_WINDOW:g} s)')
    else:
        met, what = judge(summary, noise_std)
        middle = f'converged ({what})' if met else f'not converged ({what})'
    return ', '.join([
        'barrier held' if summary['barrier_held'] else 'a barrier reached', middle,
        'the run complete' if complete else f'stopped at {summary["simulated_s"]:g} s'])
