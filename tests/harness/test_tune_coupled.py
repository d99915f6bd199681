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
    jac = coupled_jacobian(h, NAMES, RULE)
    m = np.array([h[n][-1][1] for n in NAMES])
    d = np.array([POINTS[n][1] * moves[n] for n in NAMES])
    assert m[0] + jac[0] @ d == pytest.approx(TARGET['q_dec1'], abs=1e-6)   # the retreat reaches the target


def test_the_lp_step_is_the_latest_in_the_trust_region_that_keeps_every_predicted_margin():
    from clamp_harness.tune import lp_step
    jac = np.array([[-1.0, -0.5], [-0.25, -1.5]])
    m, goal, sigma = np.array([0.190, 0.090]), np.array([0.030, 0.020]), np.array([0.0015, 0.0015])
    # near the goals, a large trust region: the vertex where both predicted margins meet their goals (J d = g - m)
    m_near = np.array([0.045, 0.035])
    d, info = lp_step(m_near, jac, goal, sigma, 1.0, RULE, weights=[1.0, 5.0])
    assert d == pytest.approx(np.linalg.solve(jac, goal - m_near), abs=1e-9)
    assert np.all(info['slack_m'] <= 1e-12)
    # far above, a 60 mm trust region: q_dec1 to the box; q_dec2 (5 x the time per metre) as far as the die-kiss
    # zone's PESSIMISTIC prediction (slopes x 1.5, less 2 sigma) keeps the 6 mm guard (tighter here than the goal)
    d, info = lp_step(m, jac, goal, sigma, 0.06, RULE, weights=[1.0, 5.0])
    u, floor = 1.0 + RULE.slope_uncertainty, RULE.k_sigma * 0.0015 + RULE.guard_m
    assert d[0] == pytest.approx(0.06)
    assert d[1] == pytest.approx(((0.090 - floor) / u - 0.25 * 0.06) / 1.5)
    assert d[1] < (0.090 - 0.020 - 0.25 * 0.06) / 1.5      # the nominal goal alone would allow more
    assert np.all(m + jac @ d >= goal - 1e-9)
    # a trade only for a point whose own zone is at its goal: here q_dec1 (mp at its goal) moves away so that q_dec2
    # can go later; q_dec2 (die-kiss 40 mm above its goal) may not be moved away to let q_dec1 go later
    d, _ = lp_step(np.array([0.030, 0.060]), jac, goal, sigma, 0.2, RULE, weights=[1.0, 5.0],
                   may_retreat=[True, False])
    assert d[0] < -1e-3 and d[1] > 1e-3
    d, _ = lp_step(np.array([0.030, 0.060]), jac, goal, sigma, 0.2, RULE, weights=[5.0, 1.0],
                   may_retreat=[True, False])
    assert d == pytest.approx([0.0, 0.0], abs=1e-12)
    d, _ = lp_step(np.array([0.030, 0.060]), jac, goal, sigma, 0.2, RULE, weights=[5.0, 1.0])
    assert d[0] > 1e-3 and d[1] < -1e-3                    # (the unrestricted programme would trade it)


def test_a_step_predicted_below_the_guard_is_shortened():
    # learned: q_dec1 barely moves the mp margin, q_dec2 moves both; mp at its target, die-kiss far above it: the
    # nominal prediction alone would let q_dec2 go 60 mm later; the pessimistic one (slope x 1.5) must keep the guard
    h = _history([(0.85, 0.50), (0.84, 0.50), (0.84, 0.49)], m0=(0.042, 0.210))
    m = np.array([h[n][-1][1] for n in NAMES])
    assert m == pytest.approx([0.030, 0.200])
    jac = coupled_jacobian(h, NAMES, RULE)
    assert jac == pytest.approx(J_TRUE)
    from clamp_harness.tune import lp_step
    goal = np.array([0.0, 0.0])          # goals below the guard: only the pessimistic constraint binds
    d, _ = lp_step(m, jac, goal, np.full(2, RULE.sigma_floor_m), RULE.max_step_m, RULE)
    terms = jac * d[None, :]
    u = 1.0 + RULE.slope_uncertainty
    pess = m + np.where(terms < 0, terms * u, terms / u).sum(axis=1) - RULE.k_sigma * RULE.sigma_floor_m
    assert np.all(pess >= RULE.guard_m - 1e-9)
    assert pess.min() == pytest.approx(RULE.guard_m, abs=1e-9)   # as late as the guard allows, not less


# ------------------------------------------------------------- the whole tuner on a synthetic margin model
class _Synthetic:
    """tune.tune on a margin model with a known optimum (run_in_process / measure replaced): margins linear in the
    displacements towards the zones, the band corners lower them by ``corner_m``, and optionally a JUMP: the
    mold-protection margin drops by ``jump_m`` once q_dec1 < ``jump_at_m`` (the surge after the differential switch
    crossing the zone limit). A margin below 0 is a violation."""

    def __init__(self, jump_at_m=None, jump_m=0.0, corner_m=0.004):
        self.jac = np.array([[-0.9, -0.4], [-0.2, -1.2]])
        self.m0 = np.array([0.190, 0.092])
        self.jump_at_m, self.jump_m, self.corner_m = jump_at_m, jump_m, corner_m
        self.runs = []

    def margins(self, q1, q2, corner=False):
        d = np.array([0.85 - q1, 0.50 - q2])
        m = self.m0 + self.jac @ d - (self.corner_m if corner else 0.0)
        if self.jump_at_m is not None and q1 < self.jump_at_m:
            m[0] -= self.jump_m
        return m

    def run_in_process(self, scenario, run_opts, plant=None):
        ref = run_opts.overrides['reference']
        corner = bool(run_opts.overrides.get('plant', {}).get('lsp_mass_scale', 1.0) != 1.0)
        return ref['q_dec1'], ref['q_dec2'], corner

    def measure(self, result, end_position_m, open_limit_mps=None, definition=None):
        q1, q2, corner = result
        m = self.margins(q1, q2, corner)
        self.runs.append((q1, q2, corner, m))
        viol = [{'kind': 'zone'}] if np.any(m < 0.0) else []
        return {'duration_s': 3.0 - 0.65 * (0.85 - q1) - 2.9 * (0.5 - q2), 'limit_violations': viol,
                'margins_m': {'mold_protection': float(m[0]), 'die_kiss': float(m[1])}}

    def tune(self, monkeypatch, cycles=10):
        import clamp_harness.tune as tune_mod
        monkeypatch.setattr(tune_mod, 'run_in_process', self.run_in_process)
        monkeypatch.setattr(tune_mod, 'measure', self.measure)
        from clamp_harness.scenarios import RunOptions
        return tune_mod.tune('closing', RunOptions(), cycles, log=lambda m: None, variation=tune_mod.NO_VARIATION,
                             band=tune_mod.RobustBand(gain_fraction=0.0), start_points={'q_dec1': 0.85, 'q_dec2': 0.50})


def test_the_tuner_reaches_the_known_optimum_of_a_smooth_margin_model(monkeypatch):
    syn = _Synthetic()
    summary = syn.tune(monkeypatch)
    # the optimum: both robust margins (corner = nominal - 4 mm) at their targets
    goal = np.array([0.030, 0.020]) + syn.corner_m
    d_opt = np.linalg.solve(syn.jac, goal - syn.m0)
    q_opt = np.array([0.85, 0.50]) - d_opt
    last = summary['cycles'][-1]
    assert summary['converged'] and summary['converged_cycle'] <= 8
    assert [last['decel_points_m']['q_dec1'], last['decel_points_m']['q_dec2']] == pytest.approx(q_opt, abs=0.004)
    assert summary['violations'] == 0 and not any(np.any(m < 0.0) for *_, m in syn.runs)


def test_the_tuner_backs_off_a_jump_and_never_violates(monkeypatch):
    # the jump makes everything below q_dec1 0.78 infeasible for the mold-protection target (the lower branch is
    # 150 mm lower); the best setting is just above 0.78 with q_dec2 at the die-kiss target there
    syn = _Synthetic(jump_at_m=0.78, jump_m=0.150)
    summary = syn.tune(monkeypatch, cycles=10)
    assert summary['violations'] == 0
    assert not any(np.any(m < 0.0) for q1, q2, corner, m in syn.runs if not corner)   # no machine cycle violated
    from clamp_harness.tune import deployable_cycle
    row = deployable_cycle(summary)
    assert row is not None
    q1, q2 = row['decel_points_m']['q_dec1'], row['decel_points_m']['q_dec2']
    assert 0.78 <= q1 <= 0.78 + 0.015                       # at the jump's edge (within 15 mm)
    d2_opt = (0.092 - 0.2 * (0.85 - 0.78) - 0.020 - syn.corner_m) / 1.2      # die-kiss robust margin at its target
    assert q2 == pytest.approx(0.50 - d2_opt, abs=0.005)
    # the machine ran at most one cycle in the lower branch (the band corners on the twin judge a candidate first)
    assert sum(1 for r in summary['cycles'] if r['decel_points_m']['q_dec1'] < 0.78) <= 1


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


def test_the_cycle_scenario_steps_all_three_points_with_no_coupling_across_the_motions():
    from clamp_harness.tune import CoupledLP, time_weights
    from clamp_reference.params import profile_values
    from clamp_reference.profile import ProfileParams
    names = ['q_dec1', 'q_dec2', 'q_open_dec']
    p = ProfileParams.from_values(profile_values({}))
    ref = {k: getattr(p, k) for k in ('v_fast', 'v_mp', 'v_dk', 'v_open', 'v_open_low')}
    w = time_weights(ref, names)
    assert w == pytest.approx([1 / ref['v_mp'] - 1 / ref['v_fast'], 1 / ref['v_dk'] - 1 / ref['v_mp'],
                               1 / ref['v_open_low'] - 1 / ref['v_open']])
    h = {'q_dec1': [(0.85, 0.190)], 'q_dec2': [(0.50, 0.090)], 'q_open_dec': [(1.35, 0.075)]}
    target = {'q_dec1': 0.030, 'q_dec2': 0.020, 'q_open_dec': 0.020}
    jac = coupled_jacobian(h, names, RULE)
    assert jac[2, :2] == pytest.approx([0.0, 0.0]) and jac[:2, 2] == pytest.approx([0.0, 0.0])
    lp = CoupledLP(names, target, RULE, w)
    moves = lp.step(h)
    assert moves['q_dec1'] < 0.0 and moves['q_dec2'] < 0.0 and moves['q_open_dec'] > 0.0   # all towards their zones
    for n in names:
        assert abs(moves[n]) <= RULE.max_step_m + 1e-12


def test_a_zone_failing_through_another_point_shrinks_that_points_trust_region():
    from clamp_harness.tune import CoupledLP
    lp = CoupledLP(NAMES, TARGET, RULE, [1.0, 4.4])
    lp._d = np.array([0.060, 0.0005])          # q_dec1 +60 mm, q_dec2 +0.5 mm; the die-kiss corner failed
    lp.shrink(['die_kiss'])
    assert lp.radius_m == pytest.approx([0.030, 0.030])
    lp = CoupledLP(NAMES, TARGET, RULE, [1.0, 4.4])
    lp._d = np.array([0.060, 0.010])           # the mold-protection zone failed, its own point moved most
    lp.shrink(['mold_protection'])
    assert lp.radius_m == pytest.approx([0.030, 0.060])
