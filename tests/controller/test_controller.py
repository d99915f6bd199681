"""Closed loop on a fake force-source plant with the DESIGN tick schedule (1 ms in, 1 ms out, 12-bit ADC)."""
import math

import numpy as np
import pytest

from controller_fakes import FakePlant, FakeReducedModel, Ref, closing_profile, run_loop

from clamp_controller.controller import Controller
from clamp_controller.errors import ControllerError, ControllerParamError
from clamp_controller.params import PARAMS, ControllerParams


def closing_ref(k, plant):
    v, a = closing_profile(k * 1e-3)
    return Ref(v, a, 'closing', differential_on=k * 1e-3 < 0.8)


def arr(rows):
    return np.array([r[:9] for r in rows], dtype=float)


def rms_error(rows, skip=100):
    r = arr(rows)
    return float(np.sqrt(np.mean((r[skip:, 2] - r[skip:, 3]) ** 2)))


@pytest.fixture(scope='module')
def ff_runs():
    out = {}
    for use_ff in (True, False):
        ctrl = Controller(ControllerParams({'use_ff': use_ff}), FakeReducedModel())
        out[use_ff] = run_loop(ctrl, FakePlant(FakeReducedModel()), closing_ref, 1100)
    return out


def test_feedforward_reduces_the_velocity_error(ff_runs):
    with_ff, without = rms_error(ff_runs[True]), rms_error(ff_runs[False])
    assert with_ff < 0.03            # m/s, with a perfect model (only estimator / I/O lag left)
    assert with_ff < without / 3
    r = arr(ff_runs[True])
    assert np.max(np.abs(r[:, 4])) <= 10.0
    # with the model right, the PID only makes small corrections (Fig. 4-13)
    assert np.sqrt(np.mean(r[100:, 7] ** 2)) < 0.3 * np.sqrt(np.mean(r[100:, 6] ** 2))


@pytest.mark.parametrize('estimator', ['stork', 'svf1', 'svf2'])
def test_every_estimator_tracks(estimator):
    ctrl = Controller(ControllerParams({'estimator': estimator}), FakeReducedModel())
    rows = run_loop(ctrl, FakePlant(FakeReducedModel()), closing_ref, 900)
    assert rms_error(rows) < 0.03


def test_deterministic(ff_runs):
    ctrl = Controller(ControllerParams({'use_ff': True}), FakeReducedModel())
    again = run_loop(ctrl, FakePlant(FakeReducedModel()), closing_ref, 1100)
    assert np.array_equal(arr(again), arr(ff_runs[True]))


def test_bumpless_segment_change_at_mold_protection_start():
    def ref(k, plant):
        v, a = closing_profile(k * 1e-3, v_max=0.5, t_acc=0.1)
        return Ref(v, a, 'closing')
    params = ControllerParams({'mold_protection_kp': 15.0, 'mold_protection_tau_i_s': 0.05})
    ctrl = Controller(params, FakeReducedModel())
    rows = run_loop(ctrl, FakePlant(FakeReducedModel(), q0=0.6), ref, 700)
    r = arr(rows)
    k = int(np.argmax(r[:, 1] < 0.41)) + 2          # first tick the controller saw q <= 0.41
    jumps = np.abs(np.diff(r[:, 4]))
    assert r[-1, 1] < 0.38
    assert jumps[k - 3:k + 3].max() < 3 * np.median(jumps[200:]) + 0.02


def test_obstacle_stop_with_valve_release_mode():
    """stop_hold_velocity=false: after the obstacle stop the valve is released to 0 V (the default holds the
    crosshead with a v = 0 loop instead, tested on the real plant in tests/control)."""
    model = FakeReducedModel()
    plant = FakePlant(model, q0=0.45)
    q_obstacle = 0.38

    def ref(k, plant):
        # obstacle: stiff spring pushing +q below q_obstacle (e.g. a robot arm between the halves)
        plant.external_force_n = 5e7 * max(0.0, q_obstacle - plant.q)
        v, a = closing_profile(k * 1e-3, v_max=0.5, t_acc=0.1)
        return Ref(v, a, 'closing')

    def cylinder_force(plant):   # thesis actuator: F_cyl = gain * valve; measured through the rack
        return plant.last_force if hasattr(plant, 'last_force') else 0.0

    ctrl = Controller(ControllerParams({'stop_hold_velocity': False}), model)
    orig_step = plant.step

    def step(valve, diff, dt=1e-3):
        plant.last_force = 31300.0 * valve
        orig_step(valve, diff, dt)
    plant.step = step
    rows = run_loop(ctrl, plant, ref, 1500, force_fn=cylinder_force)
    events = [e for r in rows for e in r[9]]
    kinds = [e.kind for e in events]
    assert 'obstacle' in kinds
    obstacle = events[kinds.index('obstacle')]
    assert obstacle.value > 80e3 and obstacle.position_m <= 0.41
    r = arr(rows)
    k_stop = int(np.argmax(r[:, 8] > 0))
    assert ctrl.stopped and r[-1, 4] == 0.0           # latched, valve released (force source: no hold force)
    assert r[:, 1].min() > q_obstacle - 0.01          # the crosshead did not crush through
    assert r[k_stop:, 1].min() > r[k_stop, 1] - 0.005  # and did not advance after the stop
    assert np.all(r[k_stop:, 6] == 0.0)               # no feed-forward while stopped


def test_frozen_sensor_gives_sensor_fault_and_stop():
    model = FakeReducedModel()
    plant = FakePlant(model)
    frozen = {}
    real = plant.measured_position

    def measured():
        if plant.q < 1.3:
            frozen.setdefault('q', real())
            return frozen['q']
        return real()
    plant.measured_position = measured
    ctrl = Controller(ControllerParams(), model)
    rows = run_loop(ctrl, plant, closing_ref, 1200)
    events = [e for r in rows for e in r[9]]
    assert [e.kind for e in events] == ['sensor_fault']
    t_freeze = next(r[0] for r in rows if r[1] < 1.3)
    assert 0.02 < events[0].t_s - t_freeze < 0.05      # the 20 ms plausibility time + the estimator's decay
    assert arr(rows)[-1, 4] == 0.0


def test_position_loop_locks_at_one_millimetre():
    def ref(k, plant):
        return Ref(0.0, 0.0, 'clamping', target_position_m=0.001)
    ctrl = Controller(ControllerParams(), FakeReducedModel())
    plant = FakePlant(FakeReducedModel(), q0=0.012)
    rows = run_loop(ctrl, plant, ref, 1500)
    lsb = 2.0 / 4096
    assert abs(plant.q - 0.001) < lsb and abs(plant.v) < 0.005


def test_hold_lets_the_valve_decay_to_zero():
    ctrl = Controller(ControllerParams({'use_ff': False}))
    cmd = None
    for k in range(100):
        cmd = ctrl.step(k * 1e-3, 0.5, Ref(-0.2, 0.0, 'closing'), 0.0)   # below the plausibility speed
    assert cmd.valve_v > 1.0 and not cmd.stopped
    hold = [ctrl.step((100 + k) * 1e-3, 0.5, Ref(0.0, 0.0, 'hold'), 0.0).valve_v for k in range(200)]
    assert hold[19] == pytest.approx(cmd.valve_v * math.exp(-20e-3 / 0.02), rel=1e-6)
    assert hold[-1] == 0.0


def test_parameter_and_input_validation():
    with pytest.raises(ControllerParamError, match='closing_kp'):
        ControllerParams({'closing_kp': -1.0})
    with pytest.raises(ControllerParamError, match='estimatr'):
        ControllerParams({'estimatr': 'svf1'})
    with pytest.raises(ControllerError, match='use_ff'):
        Controller(ControllerParams())          # use_ff needs a model
    ctrl = Controller(ControllerParams({'use_ff': False}))
    with pytest.raises(ControllerError, match='phase'):
        ctrl.step(0.0, 1.0, Ref(0.0, 0.0, 'dancing'), 0.0)
    assert len({p.name for p in PARAMS}) == len(PARAMS)
