"""Cross-port leakage past the piston (hydraulics.py, `leakage_conductance_m3_per_s_pa`).

Expected values from the mass balances by hand: with the spool centred (every edge closed), the crosshead at rest
and the relief valves closed, the only flow is Q_leak = G (p_A - p_B) from A to B, so
dp_A/dt = -beta G (p_A - p_B) / V_A and dp_B/dt = +beta G (p_A - p_B) / V_B, with
V_A = V_dead,A + A_A (stroke - q), V_B = V_dead,B + A_B q (the module docstring). G = 0 is the model without it.
"""
import math

import numpy as np
import pytest

from clamp_plant.errors import PlantError
from clamp_plant.hydraulics import HydraulicActuator, HydraulicParams
from clamp_plant.plant import Plant
from clamp_plant.spec import MachineSpec

BAR = 1e5
G = 5.0e-11          # m^3/(s Pa): 0.3 l/min per bar


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


def test_parameter_declared_with_unit_and_range():
    assert HydraulicParams().leakage_conductance_m3_per_s_pa == 0.0
    for bad in (-1e-12, 2e-10, float('nan')):
        with pytest.raises(PlantError, match='leakage_conductance_m3_per_s_pa'):
            HydraulicParams(leakage_conductance_m3_per_s_pa=bad)


def test_centred_spool_pressures_move_by_the_leakage_alone(spec):
    act = HydraulicActuator(spec, HydraulicParams(leakage_conductance_m3_per_s_pa=G))
    q = 1.0
    x = [0.0, 100 * BAR, 20 * BAR, 140 * BAR, 0.0, 0.0]       # spool centred, A 100 bar, B 20 bar
    _, dx = act.force(q, 0.0, x, 0.0, False)
    # by hand: the machine spec's cylinder (piston 170 mm, rod 120.2 mm, stroke 1.70 m), dead volumes 5 / 3 l,
    # beta 1e9 Pa
    area_a = math.pi / 4 * 0.170 ** 2
    area_b = area_a - math.pi / 4 * 0.1202 ** 2
    v_a = 5.0e-3 + area_a * (1.70 - q)
    v_b = 3.0e-3 + area_b * q
    q_leak = G * 80 * BAR                                      # 4e-4 m^3/s = 24 l/min
    assert dx[1] == pytest.approx(-1e9 * q_leak / v_a, rel=1e-9)
    assert dx[2] == pytest.approx(+1e9 * q_leak / v_b, rel=1e-9)
    assert dx[1] == pytest.approx(-1.915e7, rel=2e-3)         # -191 bar/s: the figure by hand
    # without leakage the trapped oil holds
    _, dx0 = HydraulicActuator(spec).force(q, 0.0, x, 0.0, False)
    assert dx0[1] == 0.0 and dx0[2] == 0.0


def test_leakage_adds_to_the_valve_flows(spec):
    """Spool open: the slopes differ from the tight seal's by exactly the leakage term."""
    tight = HydraulicActuator(spec)
    leaky = HydraulicActuator(spec, HydraulicParams(leakage_conductance_m3_per_s_pa=G))
    x = [0.4, 60 * BAR, 90 * BAR, 130 * BAR, 0.0, 0.0]
    q = 0.8
    _, d0 = tight.force(q, -0.3, x, 4.0, False)
    _, d1 = leaky.force(q, -0.3, x, 4.0, False)
    v_a, v_b = tight.chamber_volumes_m3(q)
    q_leak = G * (60 - 90) * BAR                               # negative: B above A, leakage B -> A
    assert d1[1] - d0[1] == pytest.approx(-tight.beta * q_leak / v_a, rel=1e-7)
    assert d1[2] - d0[2] == pytest.approx(+tight.beta * q_leak / v_b, rel=1e-7)
    assert d1[0] == d0[0] and d1[3] == d0[3]


def _run(spec, params, u, n_diff=0):
    plant = Plant(spec, actuator=HydraulicActuator(spec, params), q0_m=1.2, substeps=10)
    rows = []
    for k, v in enumerate(u):
        o = plant.step(float(v), k < n_diff)
        rows.append((o.crosshead_position_m, o.crosshead_velocity_mps, o.p_a_pa, o.p_b_pa))
    return np.array(rows)


def test_zero_leakage_is_the_model_without_it_sample_for_sample(spec):
    """A run on a valve command sequence: G = 0 given explicitly records the same samples as the default
    parameters (the compiled kernel's branch); G > 0 does not."""
    rng = np.random.default_rng(3)
    u = np.clip(np.cumsum(rng.normal(0.0, 0.4, 400)), -10, 10)
    base = _run(spec, HydraulicParams(), u, 200)
    assert np.array_equal(base, _run(spec, HydraulicParams(leakage_conductance_m3_per_s_pa=0.0), u, 200))
    assert not np.array_equal(base, _run(spec, HydraulicParams(leakage_conductance_m3_per_s_pa=G), u, 200))


def test_leakage_damps_the_oil_column(spec):
    """Closing at 3 V, then the spool centred: the crosshead rings on the trapped oil; with leakage the ringing
    after the stop is smaller (the leakage coefficient adds to the damping of the oil column)."""
    u = np.concatenate([np.full(300, 3.0), np.zeros(400)])
    tail = slice(450, 700)

    def ringing(g):
        v = _run(spec, HydraulicParams(leakage_conductance_m3_per_s_pa=g), u)[:, 1]
        return float(np.sqrt(np.mean((v[tail] - v[tail].mean()) ** 2)))

    tight, leaky = ringing(0.0), ringing(1.0e-10)
    assert tight > 0.0
    assert leaky < 0.8 * tight
