"""Velocity estimators of App. F: DC gain, poles, consistency of step() with the transfer function, Fig. F-7."""
import math

import numpy as np
import pytest
from scipy.signal import freqz, lfilter

from clamp_controller.errors import EstimatorError
from clamp_controller.estimators import Stork, Svf1, Svf2, bode_table, make_estimator

T = 1e-3


def _all(t=T):
    return [Stork(t, 40.0, 40.0), Svf1(t, 25.0), Svf2(t, 50.0, 0.7)]


@pytest.mark.parametrize('est', _all(), ids=['stork', 'svf1', 'svf2'])
def test_ramp_gives_its_slope_in_steady_state(est):
    v = -0.83
    q0 = 1.2
    est.reset(q0)
    out = [est.step(q0 + v * k * T) for k in range(1, 1501)]
    assert out[-1] == pytest.approx(v, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize('est', _all(), ids=['stork', 'svf1', 'svf2'])
def test_reset_gives_standstill_without_start_up_transient(est):
    est.reset(0.73)
    out = np.array([est.step(0.73) for _ in range(200)])
    assert np.max(np.abs(out)) < 1e-12


@pytest.mark.parametrize('est', _all(), ids=['stork', 'svf1', 'svf2'])
def test_step_equals_its_transfer_function(est):
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0.0, 1e-3, 400))
    est.reset(0.0)
    y = np.array([est.step(xi) for xi in x])
    b, a = est.transfer_function(T)
    assert np.allclose(y, lfilter(b, a, x), rtol=1e-9, atol=1e-9)


def test_stork_uses_nine_sample_times():
    # without the low passes the corrected eq. F.9 is exact on a ramp after 6 samples
    est = Stork(T, 399.0, 399.0)   # nearly transparent low passes
    b, a = est.transfer_function(T)
    dc = np.polyval(np.polydiv(b, [1.0, -1.0])[0], 1.0) / np.polyval(a, 1.0)
    assert dc * T == pytest.approx(1.0, rel=1e-12)     # H(z) = (z-1) G(z), G(1) = 1/T


def test_svf1_pole_and_stability_limit():
    est = Svf1(T, 25.0)
    k = 2 * math.pi * 25.0
    assert est.poles()[0] == pytest.approx(1 - k * T)
    with pytest.raises(EstimatorError, match='svf_hz'):
        Svf1(T, 330.0)          # K T = 2.07 >= 2


def test_svf2_poles_are_forward_euler_images_of_the_continuous_poles():
    w = 2 * math.pi * 50.0
    zeta = 0.7
    s_poles = np.roots([1.0, 2 * zeta * w, w * w])
    est = Svf2(T, 50.0, zeta)
    assert np.allclose(np.sort_complex(est.poles()), np.sort_complex(1 + s_poles * T))
    assert np.all(np.abs(est.poles()) < 1)
    with pytest.raises(EstimatorError, match='unstable'):
        Svf2(T, 300.0, 0.7)


def test_factory_rejects_unknown_kind():
    with pytest.raises(EstimatorError, match="'estimator'"):
        make_estimator('kalman', T)


def test_fig_f7_discrete_svfs_equal_continuous_filters_with_forward_euler_substitution():
    ts = 1 / 500.0
    f = np.array([0.1, 1.0, 5.0, 25.0, 50.0, 120.0, 240.0])
    z = np.exp(1j * 2 * np.pi * f * ts)
    s = (z - 1) / ts
    k = 2 * np.pi * 25.0
    k1, k2 = (2 * np.pi * 50.0) ** 2, 2 * np.pi * 50.0 * 2 * 0.7
    ref1 = k * s / (s + k)                  # eq. F.2 with s = (z-1)/T
    ref2 = k1 * s / (s ** 2 + k2 * s + k1)  # eq. F.5 with s = (z-1)/T
    for est, ref in ((Svf1(ts, 25.0), ref1), (Svf2(ts, 50.0, 0.7), ref2)):
        b, a = est.transfer_function(ts)
        _, h = freqz(b, a, worN=2 * np.pi * f * ts)
        assert np.allclose(h, ref, rtol=1e-10)


def test_fig_f7_stork_phase_leaves_90_deg_first():
    f = np.logspace(-2, np.log10(240.0), 4000)
    tab = bode_table(f, 1 / 500.0)
    for threshold in (89.0, 85.0, 80.0):
        first = {m: f[np.argmax(tab[m]['phase_deg'] < threshold)] for m in ('stork', 'svf1', 'svf2')}
        assert first['stork'] < first['svf1'] and first['stork'] < first['svf2'], first
    # the second-order SVF rolls off above its cutoff, SVF1 keeps its high gain
    hi = np.argmin(np.abs(f - 200.0))
    assert tab['svf2']['mag_db'][hi] < tab['svf1']['mag_db'][hi]


def test_bode_table_low_frequency_is_a_differentiator():
    tab = bode_table([0.05], 1 / 500.0)
    for m in ('stork', 'svf1', 'svf2', 'svf1_continuous', 'svf2_continuous'):
        assert tab[m]['mag_db'][0] == pytest.approx(20 * np.log10(2 * np.pi * 0.05), abs=0.02)
        assert tab[m]['phase_deg'][0] == pytest.approx(90.0, abs=1.0)
