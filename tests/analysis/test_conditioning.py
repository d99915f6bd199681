import numpy as np
import pytest

from clamp_analysis.conditioning import estimate_delay, lowpass_zero_phase, savgol_derivatives, shift, svf_derivatives


def test_delay_by_cross_correlation():
    rng = np.random.default_rng(1)
    x = lowpass_zero_phase(rng.standard_normal(5000), 30.0, 1000.0)
    y = shift(x, 27.0) + 0.01 * rng.standard_normal(5000)       # 27 ms, as the thesis' 25-30 ms force shift
    assert estimate_delay(x, y, 1000.0) == pytest.approx(0.027, abs=5e-4)


def test_zero_phase_and_derivatives():
    t = np.arange(4000) * 1e-3
    q = 0.3 * np.sin(2 * np.pi * 1.5 * t)
    qn = np.round(q / 4.8828125e-4) * 4.8828125e-4                # 12-bit over 2 m
    for xf, v, a in (savgol_derivatives(qn, 1000.0, 0.051), svf_derivatives(qn, 1000.0, 25.0)):
        s = slice(300, -300)
        w = 2 * np.pi * 1.5
        assert np.max(np.abs(v[s] - 0.3 * w * np.cos(w * t[s]))) < 0.02 * 0.3 * w
        assert np.max(np.abs(a[s] + 0.3 * w * w * np.sin(w * t[s]))) < 0.1 * 0.3 * w * w
    y = lowpass_zero_phase(q, 20.0, 1000.0)
    assert estimate_delay(q, y, 1000.0) == pytest.approx(0.0, abs=5e-4)
