"""The thin plant node: a valve telegram with NaN/inf is rejected and counted, never stepped into the state."""
import json
import math

import pytest

import rclpy


def test_non_finite_valve_rejected_counted_state_untouched(ros):
    from rclpy.parameter import Parameter

    from clamp_plant.node import PlantNode
    node = PlantNode(parameter_overrides=[Parameter('use_sim_time', value=False)])
    sent = {'analog': [], 'events': []}
    node._pub_analog.publish = sent['analog'].append
    node._pub_state.publish = lambda raw: None
    node._pub_forces.publish = lambda row: None
    node._pub_events.publish = sent['events'].append
    try:
        node._on_valve([0.0, 0.0, 2.0, 0.0])                  # V_0 = 2 V: the plant steps
        x = list(node._plant.x)
        node._on_valve([1.0, 1.0, math.nan, 0.0])             # rejected
        node._on_valve([2.0, 2.0, math.inf, 0.0])             # rejected
        assert node._plant.x == x and node._schedule.rejected_nonfinite == 2
        assert [m.event for m in sent['events']] == ['valve_rejected_nonfinite'] * 2
        node._on_valve([3.0, 3.0, 2.0, 0.0])                  # V_3: ticks 1, 2 held at 2 V, then 3
        assert all(math.isfinite(v) for v in node._plant.x) and len(sent['analog']) == 4
    finally:
        node.destroy_node()
