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


def test_consistent_derivatives_see_the_filter_of_the_force():
    """A force F = m q'' low-passed by S and m times the acceleration of S q agree (S commutes with d/dt);
    Savitzky-Golay's smoothing of F and its 2nd-derivative filter of q do not (the bias of a fitted mass that
    the recovery study saw). The motion: a cycloidal ramp as the synthetic machines' strokes, in closed form."""
    from clamp_analysis.conditioning import (consistent_derivatives, consistent_lowpass, savgol_equivalent_cutoff_hz,
                                             savgol_smooth)
    fs, m = 1000.0, 10000.0
    t = np.arange(2000) / fs
    ta, vf = 0.3, 0.8
    s = np.clip((t - 0.5) / ta, 0.0, 1.0)
    q = vf * ta * (s * s / 2 + (np.cos(2 * np.pi * s) - 1) / (4 * np.pi ** 2)) + vf * np.maximum(t - 0.5 - ta, 0.0)
    acc = np.where((t > 0.5) & (t < 0.5 + ta), vf / ta * (1 - np.cos(2 * np.pi * s)), 0.0)   # q'' in closed form
    f = m * acc
    fc = savgol_equivalent_cutoff_hz(0.101, fs)
    _, _, a = consistent_derivatives(q, fs, fc)
    inner = slice(300, -300)
    peak = np.max(np.abs(f))
    mismatch_consistent = np.max(np.abs(consistent_lowpass(f, fs, fc) - m * a)[inner])
    _, _, a_sg = savgol_derivatives(q, fs, 0.101)
    mismatch_sg = np.max(np.abs(savgol_smooth(f, fs, 0.101) - m * a_sg)[inner])
    assert mismatch_consistent < 0.002 * peak, mismatch_consistent / peak
    assert mismatch_sg > 10 * mismatch_consistent, (mismatch_sg, mismatch_consistent)
    assert 6.0 < fc < 6.6                            # a 101 ms cubic window: ~6.3 Hz


def test_consistent_lowpass_is_scipys_zero_phase_butterworth():
    """The cached-zi low-pass is scipy.signal.sosfiltfilt (odd padding) to the last bit."""
    from scipy import signal

    from clamp_analysis.conditioning import consistent_lowpass
    rng = np.random.default_rng(4)
    for n, fc in ((6500, 12.6), (2000, 9.8), (120, 40.0)):
        x = rng.standard_normal(n).cumsum()
        sos = signal.butter(4, fc, fs=1000.0, output='sos')
        ref = signal.sosfiltfilt(sos, x, padtype='odd', padlen=min(n - 1, int(3.0 * 1000.0 / fc)))
        np.testing.assert_allclose(consistent_lowpass(x, 1000.0, fc), ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
