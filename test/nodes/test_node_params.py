"""Controller node parameters: descriptors from the core, whole-set validation, atomic retune."""
from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter

from circumnav_ros import config
from circumnav_ros.nodes.controller import Controller
from circumnav_ros.core.params import ControllerParams, describe, names, specs
from circumnav_ros.nodes.mocap_range import MocapRange
from circumnav_ros.config.options import ControllerOptions, SimRobotOptions
from circumnav_ros.nodes.fleet_sim import FleetSim
from circumnav_ros.nodes.sim_robot import SimRobot
from circumnav_ros.sim.fleet import Fleet
from conftest import CONFIG

# (changes, message): each rule of core.params that a well-typed, in-range value can break
RULES = [
    ({'safe_radius': 0.8}, 'safe_radius: must be < desired_radius'),
    ({'desired_radius': 0.4}, 'safe_radius: must be < desired_radius'),
    ({'sensing_radius': 0.7}, 'sensing_radius: must be > desired_radius'),
    ({'desired_radius': 1.5}, 'sensing_radius: must be > desired_radius'),
    ({'linear_speed': 0.0}, 'linear_speed: must be non-zero'),
    ({'linear_speed': 1e-300}, 'linear_speed: must be non-zero'),
    ({'design_power': 2}, 'design_power: must be an odd integer'),
    ({'design_function': 'cubic'}, 'design_function: must be one of'),
    ({'law': 'bearing'}, 'law: must be one of'),
    ({'saturation': 'soft'}, 'saturation: must be one of'),
    ({'z_clock': 'wall'}, 'z_clock: must be one of'),
    ({'z_init': 'zero'}, 'z_init: must be one of'),
    ({'barrier_margin': 0.3}, 'barrier_margin: must be smaller'),
    ({'saturation': 'clip', 'linear_speed': 0.9}, 'linear_speed: |v| must be <'),
    # a value outside the descriptor's range: rclpy's own message names it
    ({'step_guard': 1.0}, 'step_guard out of range'),
    ({'max_turn_rate': 1e-300}, 'max_turn_rate: must be 0 (off) or at least'),
    ({'k1': 'fast'}, 'k1: must be a finite number'),
    ({'k1': 3, 'initial_z': 5.0}, 'initial_z: is used only with z_init: value'),
    # the crashes: values a descriptor range lets through, applied atomically
    ({'saturation': 'clip', 'wheel_base': 5e-324}, 'wheel_base out of range'),
    ({'k1': 5e-324, 'safe_radius': 0.3, 'desired_radius': 0.5}, 'k1 out of range'),
    ({'k2': 5e-324, 'safe_radius': 0.3, 'desired_radius': 0.5}, 'k2 out of range'),
    ({'k1': 3, 'max_turn_rate': 1e-300}, 'max_turn_rate: must be 0 (off) or at least'),
    ({'use_sim_time': True}, 'use_sim_time: fixed at start-up'),
]


def declared_names(node) -> set[str]:
    return set(node.list_parameters([], 0).names)


def values(node) -> dict:
    return {name: node.get_parameter(name).value for name in names()}


def test_every_core_parameter_is_declared_with_its_descriptor(ros):
    node = ros.add(Controller)
    spec = describe()
    for name in names():
        d = node.describe_parameter(name)
        assert spec[name]['description'] in d.description
        if spec[name]['unit']:
            assert f'[{spec[name]["unit"]}]' in d.description
        if spec[name]['type'] is float:
            assert d.floating_point_range[0].from_value == spec[name]['low']
            assert d.floating_point_range[0].to_value == spec[name]['high']
        if spec[name]['choices']:
            assert all(c in d.additional_constraints for c in spec[name]['choices'])
    assert values(node) == {n: getattr(ControllerParams(), n) for n in names()}


def test_params_file_keys_equal_declared_parameters(ros):
    """config/*.yaml name exactly the parameters the nodes declare (plus use_sim_time)."""
    ctrl = ros.add(Controller)
    sim = ros.add(SimRobot)
    fleet = ros.add(FleetSim)
    declared = {'controller': declared_names(ctrl), 'sim_robot': declared_names(sim),
                'fleet_sim': declared_names(fleet)}
    for path in sorted(CONFIG.glob('*.yaml')):
        for node, params in config.read_sections(path).items():
            if node == 'fleet_sim':  # the rest of the node's: in the other sections
                assert set(params) <= set(specs(Fleet)), path.name
            assert set(params) <= declared[node], (path.name, node)
    assert set(names()) | set(specs(ControllerOptions)) <= declared['controller']


@pytest.mark.parametrize('changes, message', RULES)
def test_rejected_set_names_the_rule_and_changes_nothing(ros, changes, message):
    node = ros.add(Controller)
    before, core_before = values(node), node.core.params
    result = node.set_parameters_atomically([Parameter(k, value=v) for k, v in changes.items()])
    assert not result.successful
    assert message in result.reason
    assert values(node) == before
    assert node.params is core_before and node.core.params is core_before


def test_out_of_range_and_wrong_type_are_rejected(ros):
    node = ros.add(Controller)
    before = values(node)
    for param in (Parameter('k1', value=-1.0), Parameter('k1', value='fast'),
                  Parameter('k1', value=2e4), Parameter('k1', value=math.nan),
                  Parameter('k1', value=5e-324), Parameter('kappa', value=5e-324),
                  Parameter('k1', value=None)):
        result = node.set_parameters([param])[0]
        assert not result.successful and 'k' in result.reason, param.name
    assert values(node) == before


def test_an_integer_for_a_double_is_accepted_and_stored_as_a_double(ros):
    """The same rule as offline: ints are accepted where a double is declared."""
    node = ros.add(Controller, {'k2': 2})
    assert node.params.k2 == 2.0
    assert node.get_parameter('k2').type_ == Parameter.Type.DOUBLE
    assert node.set_parameters([Parameter('k1', value=6)])[0].successful
    assert node.core.params.k1 == 6.0 and node.get_parameter('k1').value == 6.0
    assert node.get_parameter('k1').type_ == Parameter.Type.DOUBLE


def test_use_sim_time_is_fixed_at_start_up(ros):
    """A peer switching the clock at run time would stop the watchdog's node clock."""
    node = ros.add(Controller)
    result = node.set_parameters([Parameter('use_sim_time', value=True)])[0]
    assert not result.successful and 'fixed at start-up' in result.reason
    assert node.get_parameter('use_sim_time').value is False
    assert not node.get_clock().ros_time_is_active


def test_a_set_valid_only_as_a_whole_is_applied_atomically(ros):
    """Moving d beyond r_o is valid only together with the new r_o: one call, both or none."""
    node = ros.add(Controller)
    change = [Parameter('desired_radius', value=1.6), Parameter('sensing_radius', value=2.0)]
    assert not node.set_parameters([change[0]])[0].successful  # alone: rejected
    assert node.set_parameters_atomically(change).successful
    assert node.core.params.desired_radius == 1.6 and node.core.params.sensing_radius == 2.0
    assert node.supervisor.retunes == 1


def test_retune_mid_run_through_the_parameter_service(ros):
    """Retune through set_parameters_atomically from another node; a bad set gives its reason."""
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.node import Node
    from sensor_msgs.msg import Range

    node = ros.add(Controller)
    peer = ros.add(Node, node_name='peer')
    pub = peer.create_publisher(Range, 'range', 10)
    client = peer.create_client(SetParametersAtomically, 'controller/set_parameters_atomically')
    assert ros.spin_until(lambda: client.service_is_ready() and pub.get_subscription_count())

    def send(k: int) -> None:
        msg = Range(range=0.9)
        msg.header.stamp.sec = k
        pub.publish(msg)

    def call(**changes):
        req = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in changes.items()])
        future = client.call_async(req)
        assert ros.spin_until(future.done)
        return future.result().result

    send(1)
    assert ros.spin_until(lambda: node.supervisor.accepted == 1)
    omega_before = node.supervisor.last.angular
    bad = call(k2=2.0, safe_radius=0.9)
    assert not bad.successful and 'safe_radius: must be < desired_radius' in bad.reason
    assert node.params.k2 == 1.0
    good = call(k2=2.0, k1=6.0)
    assert good.successful
    assert node.core.params.k2 == 2.0 and node.core.params.k1 == 6.0
    assert node.supervisor.certificate is not None and node.supervisor.certificate.range_low > 0.0
    send(2)
    assert ros.spin_until(lambda: node.supervisor.accepted == 2)
    assert node.core.started and node.supervisor.last.angular != omega_before


def test_sim_robot_and_mocap_parameters_have_descriptors(ros):
    sim = ros.add(SimRobot)
    mocap = ros.add(MocapRange)
    for node in (sim, mocap):
        for name in declared_names(node) - set(config.ROS_COMMON):
            assert node.describe_parameter(name).description, name
    assert sim.describe_parameter('range_rate_hz').floating_point_range[0].to_value > 0.0
    assert sim.get_parameter('cmd_timeout').value == 1.0


def test_offline_config_reader_knows_the_node_only_parameters(ros):
    """config.py derives the node-only names from the same groups the nodes declare."""
    ctrl = ros.add(Controller)
    sim = ros.add(SimRobot)
    fleet = ros.add(FleetSim)
    assert set(config.CONTROLLER_NODE_ONLY) == set(specs(ControllerOptions))
    assert set(config.SIM_ROBOT_NODE_ONLY) == set(specs(SimRobotOptions))
    declared = {'controller': declared_names(ctrl), 'sim_robot': declared_names(sim),
                'fleet_sim': declared_names(fleet)}
    for node, groups in config.NODES.items():
        if node in declared:
            names_ = {n for g in groups for n, s in specs(g).items() if s.ros}
            assert declared[node] == names_ | set(config.ROS_COMMON), node
