"""Hydraulic actuator (valve, chambers, pump, differential circuit): sections 2.5, 5.2.2, eqs. 2.5 / 2.6, Table 2-2.

Figures printed with `pytest -s`; they are quoted in the report of the hydraulics work.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clamp_plant.actuators import ThesisActuator
from clamp_plant.errors import PlantError
from clamp_plant.hydraulics import HYDRAULIC_PARAMETERS, HydraulicActuator, HydraulicParams, orifice_flow
from clamp_plant.plant import Plant, plant_rhs
from clamp_plant.spec import Friction, MachineSpec

BAR = 1e5
LPM = 1e-3 / 60.0
SUBSTEPS = 10          # the recommendation measured in test_substeps_*
RK4_REAL_AXIS_LIMIT = 2.785


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


@pytest.fixture(scope='module')
def act(spec):
    return HydraulicActuator(spec)


def rk4_actuator(act, q, v_of_t, valve_v, diff, t_end_s, h_s, xa=None):
    """Integrate the actuator states alone at a prescribed crosshead motion (q fixed, v(t) given)."""
    xa = list(act.initial_state(q, 0.0) if xa is None else xa)
    n = int(round(t_end_s / h_s))
    t = 0.0
    for _ in range(n):
        def f(tt, x):
            return act.force(q, v_of_t(tt), x, valve_v, diff)[1]
        k1 = f(t, xa)
        k2 = f(t + h_s / 2, [a + h_s / 2 * b for a, b in zip(xa, k1)])
        k3 = f(t + h_s / 2, [a + h_s / 2 * b for a, b in zip(xa, k2)])
        k4 = f(t + h_s, [a + h_s * b for a, b in zip(xa, k3)])
        xa = [a + h_s / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(xa, k1, k2, k3, k4)]
        t += h_s
    return xa


def run_plant(spec, valve_v, diff, seconds, q_stop_m=None, **kw):
    plant = Plant(spec, actuator=HydraulicActuator(spec), substeps=SUBSTEPS, **kw)
    rows = []
    for _ in range(int(round(seconds * 1000))):
        o = plant.step(valve_v, diff)
        op = plant.model.actuator.operating_point(o.crosshead_position_m, o.crosshead_velocity_mps,
                                                  plant.x[plant.model.n_base:], valve_v, diff)
        rows.append((o.t_s, o.crosshead_position_m, o.crosshead_velocity_mps, op.p_a_pa, op.p_pump_pa,
                     op.q_pump_m3s, o.cylinder_force_n, o.work_cylinder_j,
                     plant.x[plant.model.n_base + HydraulicActuator.state_names.index("w_pump_j")]))
        if q_stop_m is not None and o.crosshead_position_m < q_stop_m:
            break
    return plant, np.array(rows)


# -- parameters and the valve law ---------------------------------------------------------------------------
def test_params_table_and_validation(spec):
    defaults = HydraulicParams()
    for name, _, default, _, (low, high), _ in HYDRAULIC_PARAMETERS:
        assert getattr(defaults, name) == default and low <= default <= high
    with pytest.raises(PlantError, match='bulk_modulus_pa'):
        HydraulicParams(bulk_modulus_pa=5e10)
    with pytest.raises(PlantError, match='cavitation_pressure_pa'):
        HydraulicParams(cavitation_pressure_pa=-2.0 * BAR)          # below 0 bar absolute
    with pytest.raises(PlantError, match='spool_time_constant_s'):
        HydraulicParams(spool_time_constant_s=float('nan'))
    with pytest.raises(PlantError, match='relief_pressure_pa'):
        HydraulicActuator(spec, HydraulicParams(relief_pressure_pa=100 * BAR))


def test_orifice_reproduces_both_data_sheet_points(act):
    """Machine spec: 2245 / 1122.5 l/min per edge at 35 bar; sidecar M01.json: 848.5 / 424.3 l/min at 5 bar."""
    lam2 = act.params.laminar_dp_pa ** 2
    for k, q35, q5 in ((act.k_pa, 2245.0, 848.5), (act.k_at, 2245.0, 848.5),
                       (act.k_pb, 1122.5, 424.3), (act.k_bt, 1122.5, 424.3)):
        assert orifice_flow(k, 1.0, 35 * BAR, lam2) / LPM == pytest.approx(q35, rel=1e-4)
        assert orifice_flow(k, 1.0, 5 * BAR, lam2) / LPM == pytest.approx(q5, rel=3e-3)
        assert orifice_flow(k, 0.5, -35 * BAR, lam2) / LPM == pytest.approx(-q35 / 2, rel=1e-4)
    # smooth through dp = 0 with the finite laminar slope k / sqrt(dp_lam)
    d = 1.0
    slope = (orifice_flow(act.k_pa, 1.0, d, lam2) - orifice_flow(act.k_pa, 1.0, -d, lam2)) / (2 * d)
    assert slope == pytest.approx(act.k_pa / math.sqrt(act.params.laminar_dp_pa), rel=1e-6)


def test_spool_lag_and_saturation(act):
    """First-order spool: 63 % after tau, saturated at the full opening (+-10 V)."""
    tau = act.params.spool_time_constant_s
    xa = rk4_actuator(act, 1.0, lambda t: 0.0, 5.0, False, tau, 1e-5)
    assert xa[0] == pytest.approx(0.5 * (1 - math.exp(-1.0)), rel=1e-6)
    xa = rk4_actuator(act, 1.0, lambda t: 0.0, 30.0, False, 10 * tau, 1e-4)
    assert 0.9999 < xa[0] <= 1.0


# -- (1) stall forces, Table 2-2 ---------------------------------------------------------------------------
@pytest.mark.parametrize('q', [0.0, 1.0, 1.62])
def test_stall_force_without_differential(spec, act, q):
    xa = rk4_actuator(act, q, lambda t: 0.0, 10.0, False, 0.3, 1e-3 / SUBSTEPS)
    f = act.force(q, 0.0, xa, 10.0, False)[0]
    hyd, cyl = spec.hydraulics, spec.cylinder
    expected = hyd.supply_pressure_pa * cyl.area_a_m2 - hyd.tank_pressure_pa * cyl.area_b_m2
    print(f'\nstall q={q}: {f / 1e3:.1f} kN, p_s A_A - p_t A_B = {expected / 1e3:.1f} kN, Table 2-2: 313 kN')
    assert f == pytest.approx(expected, rel=2e-3)
    assert f == pytest.approx(313e3, rel=0.015)


def test_stall_force_with_differential(spec, act):
    """After moving (B compressed up to the pump line), blocked: F = p_s A_A - (p_s + dp_check) A_B ~ p_s A_B."""
    q = 1.0
    h = 1e-3 / SUBSTEPS
    moving = rk4_actuator(act, q, lambda t: -0.1, 10.0, True, 0.3, h)        # creeping closing
    xa = rk4_actuator(act, q, lambda t: 0.0, 10.0, True, 0.3, h, xa=moving)  # then blocked
    f = act.force(q, 0.0, xa, 10.0, True)[0]
    hyd, cyl = spec.hydraulics, spec.cylinder
    ps = hyd.supply_pressure_pa
    expected = ps * cyl.area_a_m2 - (ps + act.params.check_valve_cracking_pa) * cyl.area_b_m2
    print(f'\nstall with differential: {f / 1e3:.1f} kN, p_s A_A - (p_s + dp_c) A_B = {expected / 1e3:.1f} kN, '
          f'p_s (A_A - A_B) = {ps * (cyl.area_a_m2 - cyl.area_b_m2) / 1e3:.1f} kN, Table 2-2: 141 kN')
    assert f == pytest.approx(expected, rel=2e-3)
    # half of the force without the differential (eq. 2.6, small dp): the area ratio is 2:1
    assert f / (ps * cyl.area_a_m2) == pytest.approx(0.5, abs=0.01)


def test_differential_from_rest_traps_b_behind_the_check_valve(spec, act):
    """Blocked from rest, B (20 bar) cannot discharge: the check valve opens only above the pump line."""
    xa = rk4_actuator(act, 1.0, lambda t: 0.0, 10.0, True, 0.3, 1e-3 / SUBSTEPS)
    p_b0 = act.initial_state(1.0, 0.0)[2]
    assert xa[2] == pytest.approx(p_b0, rel=1e-9)
    f = act.force(1.0, 0.0, xa, 10.0, True)[0]
    assert f == pytest.approx(spec.hydraulics.supply_pressure_pa * spec.cylinder.area_a_m2
                              - p_b0 * spec.cylinder.area_b_m2, rel=2e-3)


# -- (2) free closing speed ----------------------------------------------------------------------------------
def test_free_closing_without_differential_is_pump_limited(spec):
    _, r = run_plant(spec, 10.0, False, 1.0)
    w = (r[:, 0] > 0.4)
    v_mean = (r[w, 1][-1] - r[w, 1][0]) / (r[w, 0][-1] - r[w, 0][0])
    v_pump = spec.hydraulics.pump_max_flow_m3s / spec.cylinder.area_a_m2
    print(f'\nfree closing 10 V, no differential: mean v = {v_mean:.3f} m/s, Q_max / A_A = {v_pump:.3f} m/s')
    assert np.all(r[w, 5] == pytest.approx(spec.hydraulics.pump_max_flow_m3s))   # pump at its flow limit
    assert -v_mean == pytest.approx(v_pump, rel=0.03)


def test_free_closing_with_differential_pump_limited_without_friction(spec):
    """Frictionless: the force suffices and the speed is Q_max / (A_A - A_B) = 1.32 m/s (eq. 2.6 circuit)."""
    s0 = spec.with_changes(friction=Friction(0.0, 0.0, spec.friction.g_mps2))
    _, r = run_plant(s0, 10.0, True, 0.6)
    w = (r[:, 0] > 0.15)
    v_mean = (r[w, 1][-1] - r[w, 1][0]) / (r[w, 0][-1] - r[w, 0][0])
    v_pump = spec.hydraulics.pump_max_flow_m3s / (spec.cylinder.area_a_m2 - spec.cylinder.area_b_m2)
    print(f'\nfree closing 10 V, differential, no friction: mean v = {v_mean:.3f} m/s, '
          f'Q_max / (A_A - A_B) = {v_pump:.3f} m/s')
    assert np.all(r[w, 5] > 0.97 * spec.hydraulics.pump_max_flow_m3s)
    assert -v_mean == pytest.approx(v_pump, rel=0.03)


def test_free_closing_with_differential_real_friction_is_force_limited(spec):
    """With the spec friction (42.9 kN s/m on the crosshead) the differential force, reduced by the valve
    drops, runs out before the pump flow: the plateau lies below 1.32 m/s and the pump is not saturated."""
    _, r = run_plant(spec, 10.0, True, 1.0)
    w = (r[:, 1] < 1.5) & (r[:, 1] > 0.9)
    v_pump = spec.hydraulics.pump_max_flow_m3s / (spec.cylinder.area_a_m2 - spec.cylinder.area_b_m2)
    v = -r[w, 2]
    print(f'\nfree closing 10 V, differential, spec friction: v in [{v.min():.3f}, {v.max():.3f}] m/s for '
          f'q in [0.9, 1.5] m, pump {r[w, 5].min() / LPM:.0f}-{r[w, 5].max() / LPM:.0f} l/min, '
          f'p_pump {r[w, 4].min() / BAR:.1f} bar')
    assert np.all(v < v_pump) and np.all(v > 0.85 * v_pump)
    assert np.all(r[w, 5] < spec.hydraulics.pump_max_flow_m3s)
    # the pump then delivers what B does not: Q_pump ~ (A_A - A_B) |v| (up to the compressibility flows)
    assert np.allclose(r[w, 5], (spec.cylinder.area_a_m2 - spec.cylinder.area_b_m2) * v, rtol=0.03)


# -- (3) 0 V holds ---------------------------------------------------------------------------------------------
def test_zero_volt_holds_at_rest(spec):
    plant, r = run_plant(spec, 0.0, False, 1.0, q0_m=1.0)
    drift = np.max(np.abs(r[:, 1] - 1.0))
    print(f'\n0 V at rest, 1 s: drift {drift * 1e3:.2e} mm')
    assert drift < 1e-4
    p_a0, p_b0 = plant.model.actuator.initial_state(1.0, 0.0)[1:3]
    assert plant.output.p_a_pa == pytest.approx(p_a0, abs=1.0)
    assert plant.output.p_b_pa == pytest.approx(p_b0, abs=1.0)
    assert plant.output.cylinder_force_n == pytest.approx(0.0, abs=1.0)


def test_zero_volt_stops_a_moving_crosshead_unlike_the_thesis_gain(spec):
    """The trapped oil stops a crosshead launched at 5 cm/s within ~2 mm; the force-gain model coasts."""
    excursion = {}
    for name, actuator in (('hydraulic', HydraulicActuator(spec)), ('thesis', ThesisActuator(spec.cylinder))):
        plant = Plant(spec, actuator=actuator, substeps=SUBSTEPS, q0_m=1.0, v0_mps=-0.05)
        q = np.array([plant.step(0.0, False).crosshead_position_m for _ in range(1500)])
        excursion[name] = 1.0 - q.min()
    print(f'\n0 V from 5 cm/s: hydraulic excursion {excursion["hydraulic"] * 1e3:.2f} mm, '
          f'thesis gain model {excursion["thesis"] * 1e3:.1f} mm')
    assert excursion['hydraulic'] < 3e-3
    assert excursion['thesis'] > 10 * excursion['hydraulic']


# -- (4) energy -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize('valve_v, diff', [(10.0, True), (10.0, False), (4.0, False)])
def test_pump_energy_covers_the_mechanical_work(spec, valve_v, diff):
    _, r = run_plant(spec, valve_v, diff, 0.8)
    w_pump, w_cyl = r[:, 8], r[:, 7]
    print(f'\n{valve_v} V diff={diff}: W_pump {w_pump[-1] / 1e3:.1f} kJ, W_cyl {w_cyl[-1] / 1e3:.1f} kJ, '
          f'efficiency {w_cyl[-1] / w_pump[-1]:.2f}')
    assert w_cyl[-1] > 1e4                    # real work was done
    assert np.all(w_pump >= w_cyl - 100.0)    # 100 J: oil compression energy at the start (10 / 20 bar)
    assert np.all(np.diff(w_pump) >= 0.0)     # the pump never absorbs energy


# -- (5) integration: substeps against solve_ivp ---------------------------------------------------------------
def test_substeps_against_lsoda_reference(spec):
    u = (10.0, True)
    plant = Plant(spec, actuator=HydraulicActuator(spec), substeps=SUBSTEPS)
    x0 = list(plant.x)
    t_eval = np.arange(1001) * 1e-3
    ref = solve_ivp(lambda t, x: plant_rhs(t, x, u, plant.model), (0.0, 1.0), x0, method='LSODA',
                    rtol=1e-9, atol=1e-9, t_eval=t_eval)
    assert ref.status == 0
    xs = [x0]
    for _ in range(1000):
        plant.step(*u)
        xs.append(list(plant.x))
    xs = np.array(xs).T
    err_q = np.max(np.abs(xs[0] - ref.y[0]))
    err_pa = np.max(np.abs(xs[7] - ref.y[7]))
    print(f'\nsubsteps {SUBSTEPS}: max |q - q_ref| = {err_q:.2e} m, max |p_A - p_A,ref| = {err_pa / BAR:.2e} bar')
    assert err_q < 1e-6 and err_pa < 0.01 * BAR


def stall_cases(act, q_open_m):
    """Blocked crosshead, valve wide open: closing stalls in the working stroke [0, q_open] (an obstacle or
    the mold), opening stalls up to the stroke end (the cylinder's end stop)."""
    ps, pt = act.supply_pressure_pa, act.tank_pressure_pa
    for q in np.linspace(0.0, q_open_m, 9):
        yield q, [1.0, ps, pt, ps, 0.0, 0.0], 10.0, False
        yield q, [1.0, ps, ps, ps, 0.0, 1.0], 10.0, True
    for q in np.linspace(0.0, act.stroke_m, 9):
        yield q, [-1.0, pt, ps, ps, 0.0, 0.0], -10.0, False


def test_substeps_keep_rk4_stable_in_every_stall_state(spec, act):
    """The stiffest states are stalls with the valve wide open (dp ~ 0 over an edge: laminar slope). Their
    largest eigenvalue times h = 1 ms / SUBSTEPS must stay inside RK4's real-axis stability interval."""
    h = 1e-3 / SUBSTEPS
    worst = 0.0
    for q, xa, u, diff in stall_cases(act, spec.profile.open_position_m):
        f0 = np.array(act.force(q, 0.0, xa, u, diff)[1][:4])
        jac = np.zeros((4, 4))
        for i in range(4):
            d = 1e-7 if i == 0 else 10.0
            xp = list(xa)
            xp[i] -= d                      # one-sided, into the flowing side of the compensator
            jac[:, i] = (f0 - np.array(act.force(q, 0.0, xp, u, diff)[1][:4])) / d
        worst = max(worst, np.max(np.abs(np.linalg.eigvals(jac))) * h)
    print(f'\nmax |lambda| h over the stall states = {worst:.2f} (RK4 limit {RK4_REAL_AXIS_LIMIT})')
    assert worst < RK4_REAL_AXIS_LIMIT
