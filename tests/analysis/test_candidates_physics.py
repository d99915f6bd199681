"""Issue 14, step 1: the candidate library is bounded to physics and acts where the physics acts.

Synthetic recordings (tests/analysis/sim_helpers: the plant with an injected effect, closed loop, quantised)
whose true effect parameters are set by construction; the fit must name the body's coordinate, locate the
stretch and recover the force, and no fitted value may leave its physical range."""
import numpy as np
import pytest

import sim_helpers as h
from clamp_analysis import candidates as cm
from clamp_analysis.residuals import prepare
from clamp_analysis.validate import ValidationSettings, run_validation
from clamp_plant import effects as fx
from clamp_plant.kinematics import Kinematics

SETTINGS = ValidationSettings(savgol_window_s=0.101, hydraulic_channel=False)
KIN = Kinematics(h.SPEC.geometry)
# a rough patch of the LSP guide, located on the LSP's own coordinate between the LSP positions the
# crosshead reaches at q = 0.5 m and 0.8 m (inside the synthetic closing stroke 1.62 -> 0.40 m; there the
# lever j = dx_lsp/dq doubles, which is what tells the LSP's coordinate from the crosshead's: where j is
# nearly constant over a stretch the two are one-to-one and equally good, see `alternatives`)
X_FROM, X_TO = KIN.lsp_position(0.5), KIN.lsp_position(0.8)
F_PATCH = 30000.0
PATCH = ({'class': 'StretchFriction', 'parameters': {'coordinate': 'lsp', 'force_n': F_PATCH,
                                                      'x_from_m': X_FROM, 'x_to_m': X_TO}},)


def _recs(effects, tag):
    recs = [h.make_measurement(f'{tag}{i}', effects, m, v) for i, (m, v) in enumerate(h.CONDITIONS)]
    return recs[:-1], recs[-1:]


@pytest.fixture(scope='module')
def patch_summary():
    fit, hold = _recs(PATCH, 'patch')
    return run_validation(fit, hold, log=lambda m: None, settings=SETTINGS)


def test_stretch_friction_is_located_on_the_lsp(patch_summary):
    named = [e for e in patch_summary['effects_added'] if e['category'] != 'unexplained']
    assert named and named[0]['category'] == 'position_dependent_friction', named
    p = named[0]['parameters']
    assert p['coordinate'] == 'lsp'
    assert p['x_from_m'] == pytest.approx(X_FROM, abs=0.01)      # 1 cm on a 0.2 m stretch
    assert p['x_to_m'] == pytest.approx(X_TO, abs=0.01)
    assert p['force_n'] == pytest.approx(F_PATCH, rel=0.10)
    assert named[0]['channel'] == 'mechanics'
    ho = patch_summary['holdout']
    assert ho['rms_force_residual_after_n'] <= 0.4 * ho['rms_force_residual_before_n']


def test_stretch_friction_model_file_effect_is_the_plant_one(patch_summary):
    e = next(e for e in patch_summary['fitted_effects'] if e['category'] == 'position_dependent_friction')
    eff = fx.effect_from_dict(e)
    assert isinstance(eff, fx.StretchFriction) and eff.coordinate == 'lsp'
    assert eff.force_n == pytest.approx(F_PATCH, rel=0.10)


def test_friction_fit_stays_non_negative():
    """The data ask for less friction than the thesis model has (the plant's viscous friction reduced by a
    negative extra coefficient): the unbounded optimum is negative; the bounded fit stops at 0."""
    m = h.make_measurement('neg', ({'class': 'ViscousFriction',
                                    'parameters': {'body': 'crosshead', 'coefficient_ns_per_m': -2.0e5}},), 0.0, 0.8)
    p = prepare(m, h.SPEC, 0.101)
    c = cm.ViscousCrosshead()
    # unbounded linear least squares on the same residual: negative by construction of the data
    g = c.delta(p, [1.0])[p.mask]
    r = (p.force_n - p.force_model_n)[p.mask]
    assert float(g @ r / (g @ g)) < -1.0e5
    res = cm.fit([p], h.SPEC, 'mechanics', [(c, np.asarray(c.x0, float))])
    assert res.thetas[0][0] == pytest.approx(0.0, abs=1.0)


def test_every_candidate_is_bounded_to_its_physical_range():
    lib = cm.library(h.SPEC)
    names = {c.name for c in lib}
    assert {'stretch_friction_lsp', 'stretch_friction_crosshead', 'apl_clearance'} <= names
    assert 'position_friction' not in names                    # the signed 5-knot grid is gone
    for c in lib:
        lo = dict(zip(c.param_names, c.lower))
        for k, v in lo.items():
            if 'friction' in c.category and k not in ('x_from_m', 'x_to_m', 'stribeck_velocity_mps'):
                assert v >= 0.0, (c.name, k)
            if k in ('offset_m', 'clearance_m'):
                assert v >= 0.0, (c.name, k)
        if c.name == 'mass_error':
            assert lo['crosshead_kg'] > -h.SPEC.bodies.crosshead.mass_kg
            assert lo['lsp_kg'] > -h.SPEC.bodies.lsp.mass_kg


def test_apl_clearance_shift_follows_the_apl_as_a_body():
    """The APL candidate's body: pulled forward by a constant force F it moves x = F t^2 / (2 m) from the rear
    stop until it meets the front stop at the clearance, where it stays; pushed back it stays on the rear stop
    (a clearance never goes negative). The force is set by construction, not taken from a recording."""
    m = h.make_measurement('apl', (), 0.0, 0.8)
    p = prepare(m, h.SPEC, 0.101)
    c = cm.AplClearanceCandidate(h.SPEC)
    n = p.q_m.size
    f_pull = 2.0e4
    p.extra['apl_force_n'] = np.full(n, -f_pull)                 # F_APL < 0: pulls the APL forward
    clearance = 0.003
    x = c.shift(p, clearance)
    t = (np.arange(n) + 1) / p.fs_hz
    free = f_pull / c.m_apl * t ** 2 / 2.0
    before = free < 0.8 * clearance
    assert np.allclose(x[before], free[before], rtol=0.03, atol=2e-5)
    assert np.all(x <= clearance + 1e-12) and x[-1] == pytest.approx(clearance)
    p.extra['apl_force_n'] = np.full(n, f_pull)                   # pushed back onto the rear stop
    assert np.all(c.shift(p, clearance) == 0.0)
    assert c.to_effect(np.array([clearance]), 0.0, h.SPEC)['class'] == 'AplClearance'
    fx.effect_from_dict(c.to_effect(np.array([clearance]), 0.0, h.SPEC))    # the plant accepts it
