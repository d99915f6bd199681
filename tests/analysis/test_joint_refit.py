"""Issue 14, step 2: the joint refit reports the parameters' covariance and correlation and names the pairs
that trade off. Synthetic recording with two effects of the LSP at once (dry and viscous friction, true
values set by construction); the correlation is checked against the linear least squares and its HAC sandwich
covariance done by hand."""
import math

import numpy as np
import pytest

import sim_helpers as h
from clamp_analysis import candidates as cm
from clamp_analysis.residuals import prepare
from clamp_analysis.validate import CHI2_2DOF_95, joint_report

F_C, C_V = 20000.0, 40000.0
MU_TRUE = F_C / ((h.SPEC.bodies.lsp.mass_kg + 0.0) * h.SPEC.friction.g_mps2)


@pytest.fixture(scope='module')
def two_frictions():
    m = h.make_measurement('corr', ({'class': 'CoulombFriction', 'parameters': {'body': 'lsp', 'force_n': F_C}},
                                    {'class': 'ViscousFriction',
                                     'parameters': {'body': 'lsp', 'coefficient_ns_per_m': C_V}}), 0.0, 0.8)
    p = prepare(m, h.SPEC, 0.101)
    cands = [cm.CoulombLsp(h.SPEC), cm.ViscousLsp()]
    res = cm.fit([p], h.SPEC, 'mechanics', [(c, np.asarray(c.x0, float)) for c in cands])
    return p, cands, res


def test_joint_fit_recovers_both_and_its_covariance_is_the_linear_one(two_frictions):
    p, cands, res = two_frictions
    assert res.thetas[0][0] == pytest.approx(MU_TRUE, rel=0.10)
    assert res.thetas[1][0] == pytest.approx(C_V, rel=0.10)
    # the same (linear) least squares by hand on the fit's samples: delta is linear in theta
    sel = np.flatnonzero(p.mask)[::5]
    X = np.column_stack([c.delta(p, [1.0])[sel] for c in cands])
    y = (p.force_n - p.force_model_n)[sel]
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    assert res.thetas[0][0] == pytest.approx(beta[0], rel=1e-3)
    assert res.thetas[1][0] == pytest.approx(beta[1], rel=1e-3)
    inv = np.linalg.inv(X.T @ X)
    r_naive = inv[0, 1] / math.sqrt(inv[0, 0] * inv[1, 1])
    # the covariance is the HAC sandwich inv (sum_l w_l Gamma_l) inv of the scores g_t = x_t r_t (Bartlett
    # weights, the bandwidth the fit used): by hand, lag by lag, on the same samples
    r = y - X @ beta
    g = X * r[:, None]
    L = cm.hac_bandwidth(g, [g.shape[0]])
    meat = sum((1.0 - abs(l) / (L + 1.0)) * (g[max(0, -l):g.shape[0] - max(0, l)].T @ g[max(0, l):g.shape[0] - max(0, -l)])
               for l in range(-L, L + 1))
    sand = inv @ meat @ inv
    r_hand = sand[0, 1] / math.sqrt(sand[0, 0] * sand[1, 1])
    cov = res.cov
    r_fit = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
    assert r_fit == pytest.approx(r_hand, abs=1e-3)
    assert abs(r_naive) > 0.8 and abs(r_hand) > 0.8   # dry and viscous friction of one body trade off on a cruise


def test_the_trade_off_pair_is_named_with_its_joint_interval(two_frictions):
    p, cands, res = two_frictions
    names = [(c.name, n, u) for c in cands for n, u in zip(c.param_names, c.units)]
    vals = np.concatenate(res.thetas)
    rep = joint_report([('mechanics', None, names, vals, res.cov)])
    R = np.array(rep['correlation'])
    assert np.allclose(R, R.T) and np.allclose(np.diag(R), 1.0)
    (pair,) = rep['trade_offs']
    a, b = 'coulomb_lsp.friction_coefficient', 'viscous_lsp.coefficient_ns_per_m'
    assert {pair['a'], pair['b']} == {a, b}
    se = np.sqrt(np.diag(res.cov))
    lo, hi = pair['joint_ci95'][a]
    assert hi - lo == pytest.approx(2.0 * math.sqrt(CHI2_2DOF_95) * se[0], rel=1e-9)
    assert lo < MU_TRUE < hi
    lo, hi = pair['joint_ci95'][b]
    assert lo < C_V < hi
    # a second, independent block (another channel) adds no correlation across blocks
    rep2 = joint_report([('mechanics', None, names, vals, res.cov),
                         ('actuator', 'hydraulic', [('pump_flow', 'pump_max_flow_m3s', 'm^3/s')], [0.01],
                          np.array([[1e-8]]))])
    assert np.array(rep2['correlation'])[0, 2] == 0.0
