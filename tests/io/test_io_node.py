"""Smoke test of the thin node: parameters declared with ranges, lockstep ticks call the core."""
import pytest

import rclpy


def _capture(node):
    sent = {}
    for attr in ('_pub_measurement', '_pub_valve', '_pub_timing', '_pub_events', '_pub_counters'):
        sent[attr] = []
        getattr(node, attr).publish = sent[attr].append
    return sent


def test_node_lockstep_tick(ros):
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from clamp_io.node import IoRackNode
    from clamp_io.telegram import unpack
    node = IoRackNode(parameter_overrides=[Parameter('use_sim_time', value=True),
                                           Parameter('adc_bits', value=16)])
    try:
        assert node.rack.config.adc_bits == 16
        d = node.describe_parameters(['adc_bits'])[0]
        assert d.integer_range[0].from_value == 1 and d.integer_range[0].to_value == 24 and d.read_only
        sent = _capture(node)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = 0, 50_000_000                     # t_50: tick 50 pending
        node._on_clock(clock)
        node._on_analog([50.0, 1.25, 50e5, 10e5, 0.0])                          # Y_50 = y(t_50)
        assert sent['_pub_valve'] == []                                          # still waits for U_49
        node._on_command([1.0])                                                  # malformed
        node._on_command([49.0, 49.0, 2.5, 1.0])                                # U_49: tick 50 runs
        node._on_clock(clock)                                                    # duplicate ignored
        m = unpack(sent['_pub_measurement'][0])
        v = unpack(sent['_pub_valve'][0])
        assert len(sent['_pub_valve']) == 1
        assert (m.seq, m.tick) == (50, 50) and m.values[0] == pytest.approx(1.25, abs=2 / 2 ** 17)
        assert (v.tick, v.values[1]) == (50, 1.0) and v.values[0] == pytest.approx(2.5, abs=0.003)
        assert sent['_pub_timing'] == [] and node._timer.steps == 1   # one row per window of 50 steps
        assert node._schedule.malformed == 1
    finally:
        node.destroy_node()


def test_node_refuses_bad_parameter(ros):
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    from clamp_io.node import IoRackNode
    with pytest.raises(ParameterException):
        IoRackNode(parameter_overrides=[Parameter('adc_bits', value=30)])


def test_loop_logger_throttles_per_key_on_the_clock_it_is_given(ros, capfd):
    from rclpy.node import Node

    from clamp_io.endpoints import LoopLogger
    node = Node('loop_logger_test')
    now = [0.0]
    log = LoopLogger(node, clock=lambda: now[0])
    try:
        log.warn('tick 1: watchdog_trip', key='trip', every_s=1.0)
        log.warn('tick 2: watchdog_trip', key='trip', every_s=1.0)      # same key within 1 s: dropped
        log.warn('tick 2: other', key='other', every_s=1.0)
        now[0] = 1.5
        log.warn('tick 1502: watchdog_trip', key='trip', every_s=1.0)
        log.info('phase closing')
        err = capfd.readouterr().err
        assert [line.split(']: ')[-1] for line in err.splitlines() if 'loop_logger_test' in line] == [
            'tick 1: watchdog_trip', 'tick 2: other', 'tick 1502: watchdog_trip', 'phase closing']
        assert '[WARN]' in err and '[INFO]' in err
    finally:
        node.destroy_node()


def test_non_finite_analog_sample_rejected_counted_the_held_one_measured(ros):
    import json
    import math

    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from clamp_io.node import IoRackNode
    from clamp_io.telegram import unpack
    node = IoRackNode(parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        sent = _capture(node)
        clock = Clock()
        node._on_clock(clock)                                           # tick 0
        node._on_analog([0.0, 1.25, 50e5, 10e5, math.nan])              # Y_0: pressures, no force: fine
        clock.clock.nanosec = 1_000_000
        node._on_clock(clock)                                           # tick 1
        node._on_command([0.0, 0.0, 1.0, 0.0])
        node._on_analog([1.0, math.nan, 50e5, 10e5, math.nan])          # NaN position: rejected
        node._on_analog([1.0, 1.0, math.inf, 10e5, math.nan])           # inf pressure: rejected
        assert node._schedule.analog_rejected == 2
        events = [m.event for m in sent['_pub_events']]
        assert events == ['analog_rejected_nonfinite'] * 2
        rows = [unpack(r) for r in sent['_pub_measurement']]
        assert [r.tick for r in rows] == [0, 1]                         # tick 1 ran with the held sample
        assert rows[1].values[0] == rows[0].values[0] and all(map(math.isfinite, rows[1].values[:3]))
    finally:
        node.destroy_node()
