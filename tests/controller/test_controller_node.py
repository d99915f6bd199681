"""Telegram decoding, the lockstep stepper (U_k from M_{k-1}, R_{k-1}) and a short rclpy smoke test."""
import math
import os
import time

import pytest

from clamp_io import topics

from clamp_controller.controller import Controller
from clamp_controller.errors import TelegramLayoutError
from clamp_controller.lockstep import ControllerStepper
from clamp_controller.params import ControllerParams
from clamp_controller.telegrams import COMMAND_DIAGNOSTIC_FIELDS, decode_measurement, decode_reference

A_A, A_B = 0.022698, 0.011349


def meas(tick, q, p_a=50e5, p_b=10e5, force=math.nan):
    row = {'seq': tick, 'tick': tick, 'crosshead_position_m': q, 'p_a_pa': p_a, 'p_b_pa': p_b,
           'cylinder_force_n': force}
    return [float(row[f]) for f in topics.MEASUREMENT_FIELDS]


def ref(tick, v=-0.2, phase='closing'):
    row = {'seq': tick, 'tick': tick, 'v_ref_mps': v, 'a_ref_mps2': 0.0, 'phase_code': topics.phase_code(phase),
           'differential_on': 0.0, 'done': 0.0, 'target_position_m': math.nan}
    return [float(row[f]) for f in topics.REFERENCE_FIELDS]


def test_decoding_force_from_pressures_or_the_force_field():
    m = decode_measurement(meas(3, 1.0), A_A, A_B)
    assert m.tick == 3 and m.cylinder_force_n == pytest.approx(50e5 * A_A - 10e5 * A_B)
    m = decode_measurement(meas(3, 1.0, math.nan, math.nan, 1234.0), A_A, A_B)
    assert m.cylinder_force_n == 1234.0
    r = decode_reference(ref(4, -0.3, 'opening'))
    assert r.phase == 'opening' and r.v_ref_mps == -0.3
    with pytest.raises(TelegramLayoutError, match='phase_code'):
        decode_reference(ref(4)[:4] + [99.0] + ref(4)[5:])
    with pytest.raises(TelegramLayoutError, match='measurement'):
        decode_measurement([1.0, 2.0], A_A, A_B)


def _stepper():
    ctrl = Controller(ControllerParams({'use_ff': False}))
    return ControllerStepper(ctrl, 1e-3, A_A, A_B)


def test_stepper_waits_for_the_telegrams_of_the_previous_tick():
    st = _stepper()
    assert st.on_clock(1) == []
    assert st.on_measurement(meas(0, 1.0)) == []
    out = st.on_reference(ref(0))
    assert [k for k, _, _ in out] == [1]
    assert st.on_measurement(meas(1, 1.0)) == []           # M_1 is for tick 2
    assert st.on_clock(2) == []
    out = st.on_reference(ref(1))
    k, data, cmd = out[0]
    assert k == 2 and data[topics.COMMAND_FIELDS.index('tick')] == 2.0
    assert len(data) == len(topics.COMMAND_FIELDS) + len(COMMAND_DIAGNOSTIC_FIELDS)
    assert data[topics.COMMAND_FIELDS.index('valve_v')] == cmd.valve_v


def test_stepper_holds_the_last_telegram_when_one_is_lost():
    st = _stepper()
    st.on_measurement(meas(0, 1.0))
    st.on_reference(ref(0))
    assert len(st.on_clock(1)) == 1
    st.on_reference(ref(1))                                 # M_1 lost
    assert st.on_clock(2) == []
    out = st.on_clock(3)                                    # the clock moved on: tick 2 with M_0
    assert [k for k, _, _ in out] == [2] and st.stale_ticks == 1


def test_real_time_stepper_stays_bounded_while_the_reference_is_missing():
    """Real time (wait=False): measurements keep coming but no reference ever does -- no command can be
    computed, and the stored telegrams must not pile up (each tick would scan them all: a CPU hog at
    SCHED_FIFO, seen once in a real-time run)."""
    st = _stepper()
    for k in range(1, 2001):
        st.on_measurement(meas(k - 1, 1.0))
        assert st.on_clock(k, wait=False) == []
    assert len(st._measurements) <= 2 and st._pending == []
    st.on_reference(ref(2000))
    st.on_measurement(meas(2000, 1.0))
    [(k, _, _)] = st.on_clock(2001, wait=False)           # and it works again once the reference is in
    assert k == 2001


def test_real_time_stepper_holds_a_late_reference():
    """Real time: the reference telegrams stop for a few ticks (its node delayed) while measurements go on:
    every tick still gets a command, computed with the newest reference (seen as a burst of missing
    commands that tripped the rack's watchdog)."""
    st = _stepper()
    st.on_reference(ref(0))
    for k in range(1, 12):
        st.on_measurement(meas(k - 1, 1.0))
        if k < 3:
            st.on_reference(ref(k))
        out = st.on_clock(k, wait=False)
        assert [t for t, _, _ in out] == [k], k


def _run_at_constant_speed(lost: range, v_mps=-0.224, q0=0.26, ticks=120):
    """Real time: the crosshead moves at a constant speed and M_j arrives every tick except for j in ``lost`` (the
    rack's lost marker: every value NaN); (tick, velocity estimate, valve command) of every command."""
    st = _stepper()
    out = []
    for k in range(1, ticks):
        j = k - 1
        q = q0 + v_mps * j * 1e-3
        st.on_reference(ref(j, v=v_mps))
        st.on_measurement(meas(j, math.nan, math.nan, math.nan, math.nan) if j in lost else meas(j, q))
        out += [(t, cmd.v_est_mps, cmd.valve_v) for t, _, cmd in st.on_clock(k, wait=False)]
    return out


def test_lost_measurements_do_not_stop_the_crosshead_for_the_velocity_estimator():
    """A burst of lost markers (a late real-time tick) in the die-kiss approach: the controller carries the last good
    position forward with its velocity estimate instead of holding it, so the estimate stays at the true speed and the
    valve command does not jump (held, the position stood still for the estimator: the estimate fell, the PID opened
    the valve and the true speed overshot the 0.24 m/s die-kiss limit once the samples came back)."""
    v = -0.224
    steady = _run_at_constant_speed(range(0))
    burst = _run_at_constant_speed(range(80, 84), v)
    assert [t for t, _, _ in burst] == [t for t, _, _ in steady]       # a command every tick, burst or not
    for (t, v_steady, u_steady), (_, v_burst, u_burst) in zip(steady, burst):
        if t >= 60:                                                     # the estimator has settled on the speed
            assert v_steady == pytest.approx(v, rel=0.01)
            assert v_burst == pytest.approx(v, rel=0.01), t              # during the burst and after it
            assert u_burst == pytest.approx(u_steady, abs=0.01), t
    st = _stepper()                                # no good measurement yet: nothing to carry forward, at rest 0 V
    st.on_reference(ref(0))
    st.on_measurement(meas(0, math.nan, math.nan, math.nan, math.nan))
    assert [cmd.valve_v for _, _, cmd in st.on_clock(1, wait=False)] == [0.0]


def test_rclpy_node_publishes_a_command_for_a_clock_tick():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from clamp_controller.node import ControllerNode
    from clamp_interfaces.msg import CommandTelegram, MeasurementTelegram, Setpoint

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('CLAMP_CONTROLLER_TEST_DOMAIN', '173')))
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('use_ff', value=False)])
        helper = rclpy.create_node('controller_test_helper', context=ctx)
        got = []
        # the helper uses the Python message classes by field name (the nodes send and read the same bytes raw)
        helper.create_subscription(CommandTelegram, topics.CONTROLLER_COMMAND.name,
                                   lambda m: got.append([getattr(m, f) for f in topics.CONTROLLER_COMMAND.fields]),
                                   topics.qos_profile('loop'))
        pubs = {t.name: helper.create_publisher(cls, t.name, topics.qos_profile(t.qos))
                for t, cls in ((topics.IO_MEASUREMENT, MeasurementTelegram), (topics.REFERENCE_SETPOINT, Setpoint),
                               (topics.CLOCK_TOPIC, Clock))}
        # the command's second loop reader (the reference: hold requests), so the node's start gate opens
        reader = rclpy.create_node('controller_test_reader', context=ctx)
        reader.create_subscription(CommandTelegram, topics.CONTROLLER_COMMAND.name, lambda m: None,
                                   topics.qos_profile('loop'))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(helper)
        ex.add_node(reader)
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            pubs[topics.IO_MEASUREMENT.name].publish(
                MeasurementTelegram(**dict(zip(topics.MEASUREMENT_FIELDS, meas(0, 1.0)))))
            pubs[topics.REFERENCE_SETPOINT.name].publish(Setpoint(**dict(zip(topics.REFERENCE_FIELDS, ref(0)))))
            clock = Clock()
            clock.clock.nanosec = 1_000_000
            pubs[topics.CLOCK_TOPIC.name].publish(clock)
            ex.spin_once(timeout_sec=0.05)
        assert got and got[0][topics.COMMAND_FIELDS.index('tick')] == 1.0
        ex.shutdown()
        node.destroy_node()
        helper.destroy_node()
        reader.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
