"""
A fleet over DDS: N controller processes and one fleet_sim process, recorded, summarised.

A params file with a ``fleet_sim`` section (``config/fleet_3.yaml``) runs ``fleet_sim`` and
one ``controller`` per robot, in the namespace ``robot{i}`` with the remappings
``neighbor_ahead/range`` -> ``/robot{i+1}/range`` and ``neighbor_behind/range`` ->
``/robot{i-1}/range`` (``core.ring``), all in lockstep on fleet_sim's /clock. The
controllers take the ``controller`` section, fleet_sim the ``fleet_sim`` section and, by
``-p``, the ``sim_robot`` section and the controllers' barriers. It records every robot's
range, cmd_vel, odom, range_ahead and range_behind, the target's pose (``robot0/target_pose``:
one target) and /diagnostics to the bag ``OUT/<config>``, and writes ``OUT/<config>.png``:
every robot's path around the target, its range, and the gaps over time, from the recorded
poses. Exit status 0: the barrier held for every robot and the run reached its duration;
the spacing error and the closest pair are reported, not judged. With ``all_pairs`` the
controllers get ``peers`` (every robot's name) and no remapping, and the recording leaves
out range_ahead and range_behind; a leave or a join is refused (a robot silent for part of
the run: ``circumnav sim`` and ``circumnav preflight`` run them).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import time
from typing import Any, TYPE_CHECKING

import numpy as np

from circumnav_ros.core.ring import namespace, neighbours
from circumnav_ros.demo.children import DemoError, node_command
from circumnav_ros.demo.reading import distinct_steps, read_runs, trajectory
from circumnav_ros.demo.recording import (annulus_parameters, LOCKSTEP_TIMEOUT,
                                          node_parameters, Plan, record_plan)

if TYPE_CHECKING:
    from circumnav_ros.config import Run

RECORDED = ('range', 'cmd_vel', 'odom', 'range_ahead', 'range_behind')  # per robot
TARGET = 'robot0/target_pose'  # every robot's target_pose is the one target's
# of each robot's range: three controllers (own, both neighbours; with all pairs only its own:
# the others hear its relay), the recorder, the gate
LISTENERS = 5


def plan(args: argparse.Namespace, run: Run) -> tuple[dict[str, Any], Plan]:
    """Return the recorded topics (name -> type) and the node processes of a fleet run."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from visualization_msgs.msg import MarkerArray

    assert run.fleet is not None
    robots, all_pairs = run.fleet.robots, run.fleet.all_pairs
    if run.fleet.leave_robot >= 0 or run.fleet.join_robot >= 0:
        raise DemoError('leave_robot and join_robot: a robot that is silent for part of the '
                        'run is not recorded by the demo; run them offline (circumnav sim, '
                        'circumnav preflight)')
    kinds = dict(zip(RECORDED, (Range, TwistStamped, Odometry, Range, Range)))
    recorded = RECORDED[:3] if all_pairs else RECORDED  # peers: no range_ahead, range_behind
    types = {f'{namespace(i)}/{kind}': kinds[kind] for i in range(robots) for kind in recorded}
    types.update({TARGET: PoseStamped, '/diagnostics': DiagnosticArray,
                  '/markers': MarkerArray})
    controller = node_parameters(run.params, use_sim_time=True, cmd_vel_stamped=True)
    if all_pairs:  # one list for every robot: each finds itself by its namespace
        controller['peers'] = [namespace(i) for i in range(robots)]
    nodes = []
    for i in range(robots):
        ahead, behind = neighbours(i, robots)
        cmd = node_command('controller', args.config, **controller)
        cmd += ['-r', f'__ns:=/{namespace(i)}']
        if not all_pairs:
            cmd += ['-r', f'neighbor_ahead/range:=/{namespace(ahead)}/range',
                    '-r', f'neighbor_behind/range:=/{namespace(behind)}/range']
        nodes.append((f'{namespace(i)}/controller', cmd))
    sim = node_parameters(run.scenario, **node_parameters(run.fleet),
                          **annulus_parameters(run.params), publish_clock=True,
                          lockstep=True, cmd_vel_stamped=True,
                          lockstep_subscribers=LISTENERS - (2 if all_pairs else 0),
                          lockstep_timeout=LOCKSTEP_TIMEOUT, stop_after=run.scenario.duration)
    nodes.append(('fleet_sim', node_command('fleet_sim', args.config, **sim)))
    heard = ['/clock', *(f'/{t}' for t in types if t not in ('/diagnostics', '/markers'))]
    ranges = [f'{namespace(i)}/range' for i in range(robots)]
    return types, Plan(nodes=nodes, heard=heard, gate=dict.fromkeys(ranges, Range),
                       answers={r: (r.replace('/range', '/cmd_vel'),) for r in ranges},
                       quiet=[f'{namespace(i)}/odom' for i in range(robots)], sim='fleet_sim')


def demo(args: argparse.Namespace, run: Run, bag: Path, png: Path
         ) -> tuple[dict[str, Any], bool]:
    """Record a fleet ``run`` into ``bag``, draw its panels to ``png``; (summary, success)."""
    from circumnav_ros.figures import fleet_panels
    from circumnav_ros.sim.closed_loop import Trajectory
    from circumnav_ros.sim.fleet import FleetRun, SPACED_WINDOW, summarize_fleet

    params, scenario = run.params, run.scenario
    assert run.fleet is not None
    robots = run.fleet.robots
    types, run_plan = plan(args, run)
    start = time.monotonic()
    counts = record_plan(args, bag, types, run_plan, scenario)
    wall = time.monotonic() - start
    recorded_runs = read_runs(bag,
                              [f'{namespace(i)}/' for i in range(robots)], f'/{TARGET}')
    trajs = []
    for i, one in enumerate(recorded_runs):
        recorded = len(distinct_steps(one['odom']))
        if recorded < scenario.steps:
            raise DemoError(f'the recording has {recorded} of the run\'s {scenario.steps} steps '
                            f'of {namespace(i)}: the recorder missed messages')
        trajs.append(trajectory(one))
    n = min(len(traj.t) for traj in trajs)
    trajs = [Trajectory(*(np.asarray(column)[:n] for column in traj)) for traj in trajs]
    if n < 2 or any(not np.array_equal(traj.t, trajs[0].t) for traj in trajs):
        raise DemoError(f'the robots\' recorded steps differ (or fewer than 2): {counts}')
    t = trajs[0].t
    ring_run = FleetRun.of(trajs)
    shape = ring_run.ring
    fleet_summary = summarize_fleet(ring_run, params)
    fleet_panels(png, t, np.array([traj.x for traj in trajs]),
                 np.array([traj.y for traj in trajs]), (trajs[0].target_x, trajs[0].target_y),
                 shape.gaps, params,
                 title=f'{args.config.name}: {robots} robots, DDS, lockstep, '
                       f'{scenario.range_rate_hz:g} Hz')
    k = int(np.argmin(shape.min_distance))
    closest = (f'{namespace(shape.closest[k, 0])}, {namespace(shape.closest[k, 1])}: '
               f'{shape.min_distance[k]:.3f} m at t = {t[k]:.2f} s')
    summary: dict[str, Any] = {'robots': robots}
    for i, s in enumerate(fleet_summary['robots']):
        summary[namespace(i)] = (f'range {s["min_range"]:.3f} .. {s["max_range"]:.3f} m, '
                                 + ('barrier held' if s['barrier_held'] else 'a barrier reached'))
    complete = bool(t[-1] >= scenario.duration - 1.5 / scenario.range_rate_hz)
    summary.update({
        'barrier_held': fleet_summary['barrier_held'],
        'spacing_error_deg': fleet_summary['spacing_error_deg'],
        'min_robot_distance': fleet_summary['min_robot_distance'], 'closest_pair': closest,
        'simulated_s': float(t[-1]), 'wall_s': round(wall, 2), 'messages': counts})
    summary['outcome'] = ', '.join([
        'barrier held for every robot' if summary['barrier_held'] else 'a barrier reached',
        f'spacing error {summary["spacing_error_deg"]:.1f} deg (the largest over the last '
        f'{SPACED_WINDOW:g} s)', f'closest pair {summary["min_robot_distance"]:.3f} m',
        'the run complete' if complete else f'stopped at {summary["simulated_s"]:g} s'])
    return summary, bool(summary['barrier_held'] and complete)
