"""
``fleet_sim`` node: N simulated robots around one target, each with sim_robot's topics.

Robot i (ids 0..N-1, counter-clockwise around the target at the start: ``sim.fleet.starts``
between ``safe_radius`` + ``start_margin`` and ``sensing_radius`` - ``start_margin``) lives
in the topic namespace ``robot{i}/`` (relative: under the node's own namespace). Each robot
is sim_robot's (``sim.robot.Robot``: wheel limit, command timeout, latency; its range noise
and dropout from the seed ``seed + i``) and publishes what sim_robot publishes: ``range``,
``range_rate``, ``odom``, ``target_pose``, ``robot_pose`` (no TF), and subscribes
``cmd_vel``. Besides, it publishes the inter-robot ranges ``range_ahead`` (to robot i + 1
mod N) and ``range_behind`` (to i - 1 mod N): sensor_msgs/Range, each link a range sensor
of the fleet's inter-robot model (``inter_sensor_profile`` and the ``inter_`` fields: bias,
noise, outliers, losses, ``inter_rate_hz``; ``sim.fleet.Radio``: the offline loop's ranges
for the same ``fleet_seed``). A controller i in namespace ``robot{i}``
hears its neighbours' target ranges by remapping ``neighbor_ahead/range`` to
``/robot{i+1}/range`` and ``neighbor_behind/range`` to ``/robot{i-1}/range``. A failed
radio (``radio_failure_robot`` over [``radio_failure_start``, ``radio_failure_end``) s of
simulated time, ``sim.fleet.links_down``) drops the inter-robot ranges to and from that
robot; the neighbours' target ranges are the robots' own ``range`` topics, which their own
controllers need, so they still flow, but without the distance a controller has no gap:
it and its neighbours circle alone, as offline.

Parameters: the ``Fleet`` group (the ``fleet_sim`` section of a params file), sim_robot's
(``Scenario`` but the start pose, ``SimRobotOptions`` and ``AnnulusOptions``: the
controllers' barriers, between which the starts are drawn, and the markers' annulus).
With ``publish_clock`` it owns /clock; in lockstep it steps once
every robot whose range went out has answered (or after ``lockstep_timeout``), and starts
once each robot's ``range`` has ``lockstep_subscribers`` subscribers (its own controller
and its two neighbours': 3, plus e.g. a recorder) and its ``cmd_vel`` a publisher.
"""
from __future__ import annotations

from typing import Sequence

from sensor_msgs.msg import Range

from circumnav_ros.core.ring import namespace
from circumnav_ros.nodes.sim_robot import range_message, SimRobot
from circumnav_ros.ros import parameters as ros_params
from circumnav_ros.ros.executor import run
from circumnav_ros.sim import fleet
from circumnav_ros.sim.robot import Reading
from circumnav_ros.sim.world import World

SIDES = ('ahead', 'behind')


class FleetSim(SimRobot):
    """N simulated robots around one target, with inter-robot ranges to ring neighbours."""

    NAME = 'fleet_sim'

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        links = self.world.radio.links
        if self.fleet.all_pairs:  # robot{i}/peers/robot{j}/range and .../target_range
            self.inter_pubs = [[self.create_publisher(
                Range, f'{namespace(i)}/peers/{namespace(j)}/range', 10) for j in links[i]]
                for i in range(self.fleet.robots)]
            self.relay_pubs = [[self.create_publisher(
                Range, f'{namespace(i)}/peers/{namespace(j)}/target_range', 10)
                for j in links[i]] for i in range(self.fleet.robots)]
        else:
            self.inter_pubs = [[self.create_publisher(Range, f'{namespace(i)}/range_{side}', 10)
                                for side in SIDES] for i in range(self.fleet.robots)]
            self.relay_pubs = []

    def make_world(self) -> World:
        """Return the fleet's world (``sim.fleet.world``): the offline loop's, for a seed."""
        self.fleet = ros_params.declare(self, fleet.Fleet, read_only=True)
        return fleet.world(self.annulus, self.scenario, self.fleet)  # type: ignore[arg-type]

    def prefixes(self) -> list[str]:
        """Return ``robot{i}/`` for each robot."""
        return [namespace(i) + '/' for i in range(self.fleet.robots)]

    def connected(self) -> bool:
        """
        Tell whether each robot's range has its listeners and its cmd_vel a publisher.

        With ``all_pairs``, also whether every peer topic has its controller.
        """
        peers = all(pub.get_subscription_count() >= 1 for pubs in self.relay_pubs
                    for pub in pubs)
        return peers and all(t.connected(self.lockstep_subscribers, 0) for t in self.topics)

    def publish_more(self, stamp, redraw: bool, readings: list[Reading], taken) -> None:
        """
        Publish the inter-robot ranges of the step (before the robots' own ranges).

        With ``all_pairs`` also each robot's target range to every other robot in the ring
        (``peers/<name>/target_range``, stamped as its own ``range``), as a fleet's data
        link relays it.
        """
        variance = self.fleet.inter_noise_std ** 2
        world = self.world
        for i, row in enumerate(world.distances(redraw)):
            for k, d in enumerate(row):
                if d == d:  # NaN: lost, or a radio down
                    self.inter_pubs[i][k].publish(range_message(stamp, d, variance,
                                                                self.frame_id))
        if not self.relay_pubs:
            return
        variance = self.scenario.noise_std ** 2
        links = world.radio.links
        for i, pubs in enumerate(self.relay_pubs):
            for pub, j in zip(pubs, links[i]):
                if readings[j].measured is not None and world.ringed[j]:
                    pub.publish(range_message(taken, readings[j].measured, variance,
                                              self.frame_id))


def main(args: Sequence[str] | None = None) -> int:
    """Run the fleet simulation node."""
    return run(FleetSim, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
