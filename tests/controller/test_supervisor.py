"""Supervisor: speed limits on the estimated speed, die-kiss detection, mold protection, plausibility."""
import pytest

from clamp_controller.errors import SupervisorError
from clamp_controller.supervisor import Supervisor, SupervisorLimits

T = 1e-3


def run(sup, samples):
    """samples: (q, v_est, v_ref, phase, force); returns all events."""
    events = []
    for k, (q, v, vr, ph, f) in enumerate(samples):
        events += sup.step(k, k * T, T, q, v, vr, ph, f)
    return events


def test_mold_protection_speed_limit_event_once_per_violation_and_only_while_closing():
    sup = Supervisor()
    samples = [(0.42 - 1e-3 * k, -0.70, -0.66, 'closing', 1e4) for k in range(30)]
    ev = run(sup, samples)
    kinds = [e.kind for e in ev]
    assert kinds == ['speed_limit_mold_protection']
    assert ev[0].position_m <= 0.41 and ev[0].value == pytest.approx(0.70)
    assert run(Supervisor(), [(0.35, 0.9, 0.9, 'opening', 0.0)] * 10) == []
    assert run(Supervisor(), [(0.35, -0.60, -0.6, 'closing', 0.0)] * 10) == []


def test_die_kiss_speed_limit_until_contact():
    sup = Supervisor()
    ev = run(sup, [(0.26, -0.30, -0.225, 'closing', 1e4)] * 5)
    assert [e.kind for e in ev] == ['speed_limit_die_kiss']
    ev = run(sup, [(0.18, -0.10, -0.225, 'closing', 5e4)])     # force rise below x_dk = contact
    assert [e.kind for e in ev] == ['die_kiss'] and sup.die_kiss_detected
    assert run(sup, [(0.17, -0.50, -0.5, 'closing', 2e5)] * 5) == []   # no limit, no obstacle after contact
    assert not sup.stopped


def test_obstacle_in_mold_protection_zone_stops_and_latches():
    sup = Supervisor()
    ev = run(sup, [(0.35, -0.2, -0.66, 'closing', 9e4)] * 5)
    assert [e.kind for e in ev] == ['obstacle'] and ev[0].value == 9e4
    assert ev[0].tick == 2                       # after the 3 ms debounce
    assert sup.stopped and sup.stop_reason == 'obstacle'
    run(sup, [(0.35, 0.0, -0.66, 'closing', 0.0)] * 5)
    assert sup.stopped
    assert [e.kind for e in sup.reset_stop(10, 0.01, 0.35)] == ['stop_reset'] and not sup.stopped


def test_no_obstacle_outside_the_zone_or_after_the_clamping_phase_started():
    assert run(Supervisor(), [(0.5, -0.6, -0.66, 'closing', 2e5)] * 10) == []
    sup = Supervisor()
    ev = run(sup, [(0.30, -0.2, -0.5, 'clamping', 2e5)] * 10)
    assert [e.kind for e in ev] == ['die_kiss'] and not sup.stopped
    assert not Supervisor().stopped


def test_frozen_position_sensor_is_a_sensor_fault_after_20_ms():
    sup = Supervisor()
    assert run(sup, [(1.0, 0.0, -0.5, 'closing', 0.0)] * 18) == []
    sup = Supervisor()
    ev = run(sup, [(1.0, 0.0, -0.5, 'closing', 0.0)] * 30)
    assert [e.kind for e in ev] == ['sensor_fault'] and sup.stopped
    assert 20 <= ev[0].tick <= 22
    assert run(Supervisor(), [(1.0, 0.0, -0.2, 'closing', 0.0)] * 100) == []   # slow reference: no check


def test_limits_validate():
    with pytest.raises(SupervisorError, match='mold_protection_force_n'):
        SupervisorLimits(mold_protection_force_n=-1.0)
    with pytest.raises(SupervisorError, match='die_kiss_position_m'):
        SupervisorLimits(die_kiss_position_m=0.5)


def test_trip_latches_a_stop_found_outside_the_supervisor_once():
    # the flow-valve controller's motion witness (a frozen sensor below the 0.3 m/s plausibility speed) latches its
    # sensor fault here: one event, the stop latched until the operator's reset, and no second event meanwhile
    sup = Supervisor()
    events = sup.trip('sensor_fault', 1711, 1.711, 0.32, -0.002)
    assert [(e.kind, e.tick, e.value) for e in events] == [('sensor_fault', 1711, -0.002)]
    assert sup.stopped and sup.stop_reason == 'sensor_fault'
    assert sup.trip('sensor_fault', 1712, 1.712, 0.32, -0.002) == ()
    assert sup.step(1713, 1.713, 0.001, 0.32, 0.0, -0.225, 'closing', 0.0) == ()
    assert sup.reset_stop(2000, 2.0, 0.32)[0].kind == 'stop_reset' and not sup.stopped
    with pytest.raises(SupervisorError, match='stop reason'):
        sup.trip('watchdog', 2001, 2.001, 0.32, 0.0)
