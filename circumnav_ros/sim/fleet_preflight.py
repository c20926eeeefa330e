"""
Fleet preflight: seeded random fleet starts, each run to the end, and the fleet's goals.

Run k (k = 0 .. runs - 1) is ``fleet.simulate_fleet`` with ``fleet_seed`` = first seed + k
(its starts and inter-robot streams) and the scenario as given (the robots' target-range
streams from its ``seed``), so it is exactly ``circumnav sim --set fleet_seed=...`` of the
same file and sensing. Only per-run outcomes are kept.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple, Sequence

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim.fleet import Fleet, simulate_fleet, SPACED_DEG, summarize_fleet
from circumnav_ros.sim.processes import map_processes
from circumnav_ros.sim.scenario import Scenario

COLLISION_DISTANCE = 0.15
"""m: a pair closer than this has touched (a Khepera IV is 0.14 m across, + 1 cm)."""


class FleetOutcome(NamedTuple):
    """One fleet run's outcome (the ``outcomes`` rows of ``preflight --json``)."""

    fleet_seed: int
    barrier_held: bool        # every robot inside (r_i, r_o) at every sample
    spacing_error_deg: float  # largest |gap - 360/N| over the last SPACED_WINDOW s (deg)
    min_robot_distance: float  # closest pair over the whole run (m)
    barrier_margin: float     # smallest distance of any robot to either barrier (m; < 0: out)
    respaced_time: float | None = None  # after a leave or join: when re-spaced (s; None: not)


def run_one(params: ControllerParams, scenario: Scenario, fleet: Fleet,
            fleet_seed: int) -> FleetOutcome:
    """Simulate the fleet from ``fleet_seed``'s starts and return its outcome."""
    summary = summarize_fleet(simulate_fleet(params, scenario,
                                             replace(fleet, fleet_seed=fleet_seed)), params)
    margin = min(min(r['min_range'] - params.safe_radius,
                     params.sensing_radius - r['max_range']) for r in summary['robots'])
    return FleetOutcome(fleet_seed, summary['barrier_held'], summary['spacing_error_deg'],
                        summary['min_robot_distance'], margin, summary['respaced_time'])


def run(params: ControllerParams, scenario: Scenario, fleet: Fleet, runs: int,
        workers: int = 1) -> list[FleetOutcome]:
    """
    Simulate ``runs`` fleets, seeds ``fleet.fleet_seed`` onwards, over ``workers`` processes.

    The outcomes do not depend on ``workers``.
    """
    if runs < 1:
        raise ValueError(f'runs: must be >= 1 (got {runs})')
    jobs = [(params, scenario, fleet, fleet.fleet_seed + k) for k in range(runs)]
    return map_processes(run_one, jobs, workers)


def _worst(outcomes: Sequence[FleetOutcome], field: str, largest: bool = False
           ) -> dict[str, Any]:
    pick = max if largest else min
    o = pick(outcomes, key=lambda o: getattr(o, field))
    return {'fleet_seed': o.fleet_seed, 'value': getattr(o, field)}


def summarize(outcomes: Sequence[FleetOutcome]) -> dict[str, Any]:
    """
    Return the fleet's goals over the runs: the keys of ``circumnav preflight --json``.

    Safe: every robot inside (r_i, r_o) the whole run; spaced: ``spacing_error_deg`` <=
    ``SPACED_DEG``; collision-free: the closest pair >= ``COLLISION_DISTANCE``. ``worst``
    gives the seed and figure of the closest pair, the largest spacing error and the
    smallest barrier margin (the first such seed on a tie).
    """
    n = len(outcomes)
    return {
        'runs': n,
        'safe_fraction': sum(o.barrier_held for o in outcomes) / n,
        'spaced_fraction': sum(o.spacing_error_deg <= SPACED_DEG for o in outcomes) / n,
        'collision_free_fraction':
            sum(o.min_robot_distance >= COLLISION_DISTANCE for o in outcomes) / n,
        'worst': {'min_robot_distance': _worst(outcomes, 'min_robot_distance'),
                  'spacing_error_deg': _worst(outcomes, 'spacing_error_deg', largest=True),
                  'barrier_margin': _worst(outcomes, 'barrier_margin')},
        'outcomes': [o._asdict() for o in outcomes],
    }
