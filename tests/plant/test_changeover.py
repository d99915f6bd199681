"""The differential circuit's changeover time (hydraulics.py, `differential_changeover_time_constant_s`).

Expected values from construction: the B->T edge's flow with the changeover at s is s times the flow into the
pump line (differential on) plus (1 - s) times the flow to the tank (off); the changeover state is a first-order
lag (63.2 % after one time constant); time constant 0 is the instantaneous switch.
"""
import math

import numpy as np
import pytest

from clamp_plant.errors import PlantError
from clamp_plant.hydraulics import HydraulicActuator, HydraulicParams
from clamp_plant.plant import Plant, PlantKernel, PlantModel
from clamp_plant.spec import MachineSpec

BAR = 1e5
TAU = 0.055
I_S = HydraulicActuator.state_names.index('changeover')


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


def _state(s):
    # spool open 0.3 towards closing, p_A 60, p_B 140, p_P 120 bar: B above the pump line + cracking, and the tank
    return [0.3, 60 * BAR, 140 * BAR, 120 * BAR, 0.0, s]


def test_parameter_declared_with_unit_and_range():
    assert HydraulicParams().differential_changeover_time_constant_s == 0.0
    with pytest.raises(PlantError, match='differential_changeover_time_constant_s'):
        HydraulicParams(differential_changeover_time_constant_s=-0.01)
    with pytest.raises(PlantError, match='differential_changeover_time_constant_s'):
        HydraulicParams(differential_changeover_time_constant_s=float('nan'))


def test_edge_flow_blends_pump_line_and_tank(spec):
    inst = HydraulicActuator(spec)
    lag = HydraulicActuator(spec, HydraulicParams(differential_changeover_time_constant_s=TAU))
    on = inst.operating_point(1.0, 0.0, _state(0.0), 5.0, True)
    off = inst.operating_point(1.0, 0.0, _state(0.0), 5.0, False)
    assert on.q_bt_m3s > 0.0 and off.q_bt_m3s > on.q_bt_m3s     # into the pump line: the smaller drop
    for s in (0.0, 0.25, 0.5, 1.0):
        for diff in (False, True):
            op = lag.operating_point(1.0, 0.0, _state(s), 5.0, diff)
            assert op.q_bt_m3s == pytest.approx(s * on.q_bt_m3s + (1 - s) * off.q_bt_m3s, rel=1e-12)
            # the pump line gets the s part: its balance Q_pump - Q_PA + s Q_BT,on (no P->B, relief closed)
            _, dx = lag.force(1.0, 0.0, _state(s), 5.0, diff)
            want = lag.beta / lag.pump_line_volume_m3 * (op.q_pump_m3s - op.q_pa_m3s + s * on.q_bt_m3s)
            assert dx[3] == pytest.approx(want, rel=1e-9)
            assert dx[I_S] == pytest.approx(((1.0 if diff else 0.0) - s) / TAU, rel=1e-12)
    # time constant 0: the switch at once, whatever the changeover state holds
    for s in (0.0, 0.5):
        assert inst.operating_point(1.0, 0.0, _state(s), 5.0, True).q_bt_m3s == on.q_bt_m3s
        assert inst.force(1.0, 0.0, _state(s), 5.0, True)[1][I_S] == 0.0


def test_changeover_is_a_first_order_lag_in_the_plant_integrator(spec):
    """Driven kernel (the mechanics held at rest), differential on at t = 0 from s = 0: s = 1 - exp(-t / tau)."""
    act = HydraulicActuator(spec, HydraulicParams(differential_changeover_time_constant_s=TAU))
    model = PlantModel(spec, actuator=act)
    kernel = PlantKernel(model, 'hydraulic', driven=True)
    nb, ns = model.n_base, model.n_states
    n = int(round(3 * TAU / 1e-3))
    x = [0.0] * ns
    x[0] = 1.0
    x[nb:nb + act.n_states] = act.initial_state(1.0, 0.0)
    out = np.empty(n * ns)
    kernel.drive(x, np.full(n, 1.0), np.zeros(n), np.zeros(n), np.ones(n), 1e-4, 10, out)
    s = out.reshape(n, ns)[:, nb + I_S]
    t = np.arange(1, n + 1) * 1e-3
    assert np.max(np.abs(s - (1.0 - np.exp(-t / TAU)))) < 1e-9
    assert s[int(round(TAU / 1e-3)) - 1] == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)


def test_zero_time_constant_is_the_instantaneous_switch_sample_for_sample(spec):
    """A closing with the differential switched off mid-stroke: tau 0 (default) and a changeover state that
    starts at the differential (always settled) give the same samples; tau 55 ms brakes later (B keeps its
    pressure longer: F_cyl lower than with the instant switch in the 20 ms after it)."""
    def run(params, n_on=400, n=520):
        p = Plant(spec, actuator=HydraulicActuator(spec, params), substeps=10)
        rows = []
        for k in range(n):
            o = p.step(10.0 if k < n_on else 4.0, k < n_on)
            rows.append((o.crosshead_position_m, o.crosshead_velocity_mps, o.cylinder_force_n, o.p_a_pa, o.p_b_pa))
        return np.array(rows), p
    base, p0 = run(HydraulicParams())
    again, _ = run(HydraulicParams(differential_changeover_time_constant_s=0.0))
    assert np.array_equal(base, again)
    assert p0.x[p0.model.n_base + I_S] == 0.0          # not used at tau 0
    slow, p1 = run(HydraulicParams(differential_changeover_time_constant_s=TAU))
    # during the differential the changeover rises to 1 - exp(-0.4 / 0.055) = 0.9993 and falls after the switch
    s_end = p1.x[p1.model.n_base + I_S]
    s_at_switch = 1.0 - math.exp(-0.4 / TAU)
    assert s_end == pytest.approx(s_at_switch * math.exp(-0.12 / TAU), rel=1e-6)
    # with the changeover B still discharges partly into the pump line after the switch: its pressure stays higher
    k = slice(401, 420)
    assert np.all(slow[k, 4] > base[k, 4])
