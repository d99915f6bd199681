"""The coupled C2C step of several points (clamp_harness.tune.coupled_moves): on the hydraulic plant the
differential goes off where the deceleration to v_dk starts (q_dec2) and the speed surge after it sets the
mold-protection margin, so moving q_dec2 changes the other zone's margin too."""
import numpy as np
import pytest

from clamp_harness.tune import POINTS, StepRule, coupled_jacobian, coupled_moves

RULE = StepRule()
NAMES = ['q_dec1', 'q_dec2']
TARGET = {'q_dec1': 0.030, 'q_dec2': 0.020}
# a plant whose mold-protection margin depends on q_dec2 only: dm_mp/dd2 = -1, dm_dk/dd2 = -1, q_dec1 does nothing
J_TRUE = np.array([[-0.2, -1.0], [0.0, -1.0]])


def _history(points_seq, m0=(0.060, 0.080), p0=(0.85, 0.50)):
    h = {n: [] for n in NAMES}
    for p in points_seq:
        d = np.array([POINTS[n][1] * (p[i] - p0[i]) for i, n in enumerate(NAMES)])
        m = np.array(m0) + J_TRUE @ d
        for i, n in enumerate(NAMES):
            h[n].append((p[i], float(m[i])))
    return h


def test_jacobian_meets_the_secant_of_the_last_move_and_stays_monotone():
    h = _history([(0.85, 0.50), (0.84, 0.50), (0.84, 0.48)])
    jac = coupled_jacobian(h, NAMES, RULE)
    dd = np.array([0.0, 0.02])                              # the last move: q_dec2 20 mm later
    dm = np.array([h[n][-1][1] - h[n][-2][1] for n in NAMES])
    assert jac @ dd == pytest.approx(dm, abs=1e-9)
    assert jac[0, 1] == pytest.approx(-1.0)               # learned: q_dec2 moves the mold-protection margin
    assert np.all(jac <= 0.0) and np.all(np.diag(jac) <= -RULE.min_slope)


def test_a_zone_below_its_target_moves_no_point_towards_its_zone():
    h = _history([(0.85, 0.50), (0.84, 0.50), (0.84, 0.46)])   # mp margin now 20 mm < 30 - 2
    assert h['q_dec1'][-1][1] < TARGET['q_dec1'] - 0.002
    moves = coupled_moves(h, NAMES, TARGET, RULE)
    for n in NAMES:
        assert POINTS[n][1] * moves[n] <= 1e-12           # no displacement towards a zone
    assert moves['q_dec2'] > 0.005                         # q_dec2 earlier (up): the learned way to the mp target


def test_a_step_predicted_below_the_guard_is_shortened():
    # learned: q_dec1 barely moves the mp margin, q_dec2 moves both; mp at its target, die-kiss far above it
    h = _history([(0.85, 0.50), (0.84, 0.50), (0.84, 0.49)], m0=(0.042, 0.210))
    m = np.array([h[n][-1][1] for n in NAMES])
    assert m == pytest.approx([0.030, 0.200])
    moves = coupled_moves(h, NAMES, TARGET, RULE)
    d = np.array([POINTS[n][1] * moves[n] for n in NAMES])
    jac = coupled_jacobian(h, NAMES, RULE)
    assert jac == pytest.approx(J_TRUE)
    terms = jac * d[None, :]
    u = 1.0 + RULE.slope_uncertainty
    pess = m + np.where(terms < 0, terms * u, terms / u).sum(axis=1) \
        - RULE.k_sigma * RULE.sigma_floor_m
    assert np.all(pess >= RULE.guard_m - 1e-12)
    assert d[1] > 0.0 and d[1] < RULE.max_step_m           # moved later, but less than the 60 mm it wanted


def test_valve_flow_band_corners_need_a_fitted_twin():
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import RobustBand, TuneError, _corner_check
    band = RobustBand(gain_fraction=0.0, valve_flow_fraction=0.10)
    corners = band.corners()
    assert len(corners) == 8 and {c['valve_flow_scale'] for c in corners} == {0.9, 1.1}
    with pytest.raises(TuneError, match='needs a fitted twin'):
        _corner_check('closing', RunOptions(actuator='hydraulic'), {'q_dec1': 0.85, 'q_dec2': 0.5}, band, None, None,
                      NAMES)


def test_varied_model_file_scales_the_twins_hydraulics(tmp_path):
    from pathlib import Path
    from clamp_harness.tune import varied_model_file
    from clamp_plant.build import load_machine
    model = Path(__file__).resolve().parents[2] / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'
    base = {'machine_spec': '', 'mold_mass_kg': 0.0, 'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'}
    spec0, _, meta0 = load_machine({**base, 'fitted_model': str(model)})
    out = varied_model_file(model, {'valve_flow': 0.9, 'spool_lag': 1.3, 'pump_flow': 1.05, 'bulk_modulus': 0.7},
                            tmp_path / 'v.json')
    spec1, _, meta1 = load_machine({**base, 'fitted_model': str(out)})
    for edge, q in spec0.hydraulics.valve_nominal_flow_m3s.items():
        assert spec1.hydraulics.valve_nominal_flow_m3s[edge] == pytest.approx(0.9 * q)
    assert spec1.hydraulics.pump_max_flow_m3s == pytest.approx(1.05 * spec0.hydraulics.pump_max_flow_m3s)
    assert meta1['hydraulic_parameters']['spool_time_constant_s'] == pytest.approx(
        1.3 * meta0['hydraulic_parameters']['spool_time_constant_s'])
    from clamp_plant.hydraulics import HydraulicParams      # split A does not fit the bulk modulus: the default
    assert meta1['hydraulic_parameters']['bulk_modulus_pa'] == pytest.approx(0.7 * HydraulicParams().bulk_modulus_pa)
