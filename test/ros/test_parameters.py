"""ROS parameters from the parameter groups (``ros.parameters``): descriptors, declaration."""
from __future__ import annotations

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from circumnav_ros.config.options import SimRobotOptions
from circumnav_ros.core.params import ControllerParams, specs
from circumnav_ros.ros import parameters as ros_params


def test_a_float_parameters_descriptor_carries_its_spec():
    d = ros_params.descriptor(specs(ControllerParams)['k1'])
    assert d.name == 'k1' and d.description.endswith('[1/m^2]')
    (span,) = d.floating_point_range
    assert (span.from_value, span.to_value) == (0.001, 1.0e4)
    assert d.dynamic_typing and not d.read_only  # an integer is accepted; the rules decide


@pytest.mark.parametrize('name, constraint', [
    ('saturation', 'one of: scale, clip, none'),
    ('max_turn_rate', '0 (off) or at least 0.001'),
    ('linear_speed', 'non-zero, at least 0.001 in magnitude')])
def test_choices_and_minimums_are_additional_constraints(name, constraint):
    assert ros_params.descriptor(specs(ControllerParams)[name]).additional_constraints == \
        constraint


def test_an_integer_parameter_has_an_integer_range_and_read_only_is_kept():
    d = ros_params.descriptor(specs(SimRobotOptions)['lockstep_subscribers'], read_only=True)
    (span,) = d.integer_range
    assert (span.from_value, span.to_value, d.read_only) == (1, 100, True)


def test_declare_builds_a_validated_group_and_stores_integers_as_doubles(ros):
    node = ros.add(Node, {'k1': 5, 'kappa': 2.5}, node_name='declare_probe')
    params = ros_params.declare(node, ControllerParams)
    assert (params.k1, params.kappa) == (5.0, 2.5) and isinstance(params.k1, float)
    assert node.get_parameter('k1').type_ == Parameter.Type.DOUBLE
    assert node.describe_parameter('k1').type == ParameterType.PARAMETER_DOUBLE


def test_declare_refuses_a_set_that_breaks_a_rule(ros):
    node = ros.add(Node, {'safe_radius': 0.9}, node_name='refuse_probe')
    with pytest.raises(ValueError, match='safe_radius: must be < desired_radius'):
        ros_params.declare(node, ControllerParams)


def test_retuned_validates_the_whole_set_or_says_why():
    base = ControllerParams()
    new, why = ros_params.retuned([Parameter('k1', value=2.0), Parameter('k2', value=0.5)],
                                  base)
    assert why == '' and (new.k1, new.k2) == (2.0, 0.5)
    assert ros_params.retuned([Parameter('frame_id', value='x')], base) == (base, '')
    none, why = ros_params.retuned([Parameter('safe_radius', value=0.8)], base)
    assert none is None and why.startswith('safe_radius: must be < desired_radius')


def test_integers_become_doubles_for_float_parameters_only():
    floats = ros_params.float_names(ControllerParams)
    assert 'k1' in floats and 'design_power' not in floats
    out = ros_params.as_doubles([Parameter('k1', value=3), Parameter('design_power', value=5)],
                                floats)
    assert [(p.name, p.type_) for p in out] == [('k1', Parameter.Type.DOUBLE),
                                                ('design_power', Parameter.Type.INTEGER)]


def test_use_sim_time_is_fixed_at_start_up():
    refused = ros_params.refuse_fixed([Parameter('use_sim_time', value=True)])
    assert refused is not None and not refused.successful and 'restart' in refused.reason
    assert ros_params.refuse_fixed([Parameter('k1', value=2.0)]) is None
