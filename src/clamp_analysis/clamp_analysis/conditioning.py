"""Signal conditioning (section 3.1 of the thesis, done offline and zero-phase).

- `lowpass_zero_phase`: Butterworth low-pass applied forwards and backwards (sosfiltfilt): no delay.
- `savgol_derivatives`: velocity and acceleration of a sampled position by Savitzky-Golay (zero-phase).
- `consistent_derivatives`: the low-passed signal S x and the central differences of S x, S one zero-phase
  Butterworth low-pass: the derivatives of the filtered signal are the filtered derivatives (S commutes with
  d/dt), so a force smoothed by the same S and the inverse dynamics of the filtered motion see one filter
  (the residual's equation-error analysis; Savitzky-Golay's smoothing and 2nd-derivative filters differ).
- `svf_derivatives`: the state-variable filter (2nd-order, critically damped, eq. F.6 structure) run
  forwards and backwards so that the phase lag cancels.
- `estimate_delay`: the delay of y behind x by cross-correlation, with parabolic sub-sample refinement.
  The thesis shifted the measured force by 25-30 ms to line it up with the model (section 3.1).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy import ndimage, signal

from .errors import AnalysisError


def lowpass_zero_phase(x, cutoff_hz: float, fs_hz: float, order: int = 4) -> np.ndarray:
    if not 0.0 < cutoff_hz < 0.5 * fs_hz:
        raise AnalysisError(f'cutoff_hz must be in (0, {0.5 * fs_hz}) Hz, got {cutoff_hz}')
    sos = signal.butter(order, cutoff_hz, fs=fs_hz, output='sos')
    x = np.asarray(x, dtype=float)
    if x.size <= 3 * (2 * len(sos) + 1):
        return x.copy()
    return signal.sosfiltfilt(sos, x)


def _odd_window(window_s: float, fs_hz: float, order: int) -> int:
    w = int(round(window_s * fs_hz)) | 1
    return max(w, order + 2 + ((order + 2) % 2 == 0))


def savgol_smooth(x, fs_hz: float, window_s: float = 0.031, order: int = 3, mode: str = 'interp'):
    """The smoothed x of `savgol_derivatives` alone (the same filter; a third of its cost). `mode` is
    scipy's edge handling: it changes only the first and last window/2 samples ('nearest' skips the edge
    polynomial fits, for signals whose edges are masked)."""
    x = np.asarray(x, dtype=float)
    w = _odd_window(window_s, fs_hz, order)
    if w >= x.size:
        raise AnalysisError(f'savgol window {w} samples is longer than the signal ({x.size})')
    if mode == 'nearest':          # what savgol_filter does, with the coefficients computed once
        return ndimage.convolve1d(x, _savgol_coeffs(w, order), mode='nearest')
    return signal.savgol_filter(x, w, order, mode=mode)


@functools.lru_cache(maxsize=16)
def _savgol_coeffs(window: int, order: int):
    return signal.savgol_coeffs(window, order)


def savgol_equivalent_cutoff_hz(window_s: float, fs_hz: float, order: int = 3) -> float:
    """-3 dB frequency of the Savitzky-Golay smoothing filter of `window_s` (Schafer 2011, eq. 11:
    f_c ~ (order + 1) / (3.2 N - 4.6) fs / 2, N the window in samples): a low-pass of comparable bandwidth."""
    n = _odd_window(window_s, fs_hz, order)
    return (order + 1.0) / (3.2 * n - 4.6) * 0.5 * fs_hz


@functools.lru_cache(maxsize=16)
def _butter_sos(cutoff_hz: float, fs_hz: float, order: int):
    """(sos, zi): the sections and their steady-state initial conditions (sosfilt_zi), computed once: the model
    forces of a fit go through this low-pass tens of thousands of times, and scipy's sosfiltfilt recomputes zi
    on every call (40 % of its cost)."""
    sos = signal.butter(order, cutoff_hz, fs=fs_hz, output='sos')
    return sos, signal.sosfilt_zi(sos)


def consistent_lowpass(x, fs_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """S x: the zero-phase Butterworth low-pass of `consistent_derivatives` (odd extension at the ends: a
    recording that starts and ends at rest continues smoothly; the fit mask leaves the edges out)."""
    if not 0.0 < cutoff_hz < 0.5 * fs_hz:
        raise AnalysisError(f'cutoff_hz must be in (0, {0.5 * fs_hz}) Hz, got {cutoff_hz}')
    x = np.asarray(x, dtype=float)
    pad = min(x.size - 1, int(3.0 * fs_hz / cutoff_hz))
    sos, zi = _butter_sos(float(cutoff_hz), float(fs_hz), order)
    # scipy.signal.sosfiltfilt(sos, x, padtype='odd', padlen=pad), with zi from the cache
    if pad > 0:
        ext = np.concatenate([2.0 * x[0] - x[pad:0:-1], x, 2.0 * x[-1] - x[-2:-pad - 2:-1]])
    else:
        ext = x
    y = _sosfilt_1d(sos, ext, zi * ext[0])
    y = _sosfilt_1d(sos, y[::-1], zi * y[-1])
    y = y[::-1]
    return y[pad:y.size - pad] if pad > 0 else y


def _sosfilt_1d(sos, x, zi):
    """scipy.signal.sosfilt(sos, x, zi=zi)[0] of a 1-D float series: the same compiled routine on the same
    arrays (a C-ordered copy of x, one of zi, filtered in place), without sosfilt's axis and dtype handling,
    which cost 60 % of a 6500-sample call and is called ~50 000 times by `clamp validate`. Bit-for-bit
    scipy's (tests/analysis/test_fast_fit.py); scipy.signal.sosfilt itself where its private routine is missing."""
    if _SOSFILT is None:
        return signal.sosfilt(sos, x, zi=zi)[0]
    y = np.array(x, dtype=float, order='C').reshape(1, -1)
    z = np.array(zi, dtype=float, order='C').reshape(1, -1, 2)
    _SOSFILT(np.asarray(sos, dtype=float), y, z)
    return y[0]


try:
    from scipy.signal._sosfilt import _sosfilt as _SOSFILT
except ImportError:                    # another scipy layout: the public function
    _SOSFILT = None


def consistent_derivatives(x, fs_hz: float, cutoff_hz: float, order: int = 4):
    """(S x, d(S x)/dt, d2(S x)/dt2): central differences of the low-passed signal. S commutes with the
    derivatives, so these are S v and S a up to the central differences' error (relative (w dt)^2 / 12 at the
    angular frequency w: 3e-4 at 10 Hz, 1 kHz); a force smoothed by the same S matches them sample by sample."""
    xs = consistent_lowpass(x, fs_hz, cutoff_hz, order)
    dt = 1.0 / fs_hz
    v = np.gradient(xs, dt)
    a = np.empty_like(xs)
    a[1:-1] = (xs[2:] - 2.0 * xs[1:-1] + xs[:-2]) / (dt * dt)
    a[0], a[-1] = a[1], a[-2]
    return xs, v, a


def savgol_derivatives(x, fs_hz: float, window_s: float = 0.031, order: int = 3):
    """(smoothed x, dx/dt, d2x/dt2) by Savitzky-Golay over `window_s`."""
    if order < 2:
        raise AnalysisError(f'savgol order must be >= 2 for an acceleration, got {order}')
    x = np.asarray(x, dtype=float)
    w = _odd_window(window_s, fs_hz, order)
    if w >= x.size:
        raise AnalysisError(f'savgol window {w} samples is longer than the signal ({x.size})')
    dt = 1.0 / fs_hz
    xs = savgol_smooth(x, fs_hz, window_s, order)
    v = signal.savgol_filter(x, w, order, deriv=1, delta=dt)
    a = signal.savgol_filter(x, w, order, deriv=2, delta=dt)
    return xs, v, a


def svf_derivatives(x, fs_hz: float, omega_hz: float = 30.0):
    """(x_f, v, a) by a critically damped 2nd-order state-variable filter, forward-backward (zero phase).

    SVF: x_f'' = w^2 (x - x_f) - 2 w x_f' (discretised exactly by zero-order hold). Running it
    forwards then backwards squares the magnitude and cancels the phase; derivatives are taken from the
    forward pass states of the backward-filtered signal (their signs are then consistent).
    """
    if omega_hz <= 0.0 or omega_hz >= 0.5 * fs_hz:
        raise AnalysisError(f'omega_hz must be in (0, {0.5 * fs_hz}), got {omega_hz}')
    w = 2.0 * math.pi * omega_hz
    a_c = np.array([[0.0, 1.0], [-w * w, -2.0 * w]])
    b_c = np.array([[0.0], [w * w]])
    dt = 1.0 / fs_hz
    sysd = signal.cont2discrete((a_c, b_c, np.eye(2), np.zeros((2, 1))), dt, method='zoh')
    ad, bd = sysd[0], sysd[1][:, 0]
    x = np.asarray(x, dtype=float)

    def run(sig):
        s = np.array([sig[0], 0.0])
        out = np.empty((sig.size, 2))
        for k, xk in enumerate(sig):
            out[k] = s
            s = ad @ s + bd * xk
        return out

    back = run(x[::-1])[::-1, 0]            # backward pass (position only)
    fwd = run(back)
    xf = fwd[:, 0]
    v = fwd[:, 1]
    # the acceleration from the ODE (w^2 (u - x_f) - 2 w v) is a difference of large terms that is sensitive
    # to the half-sample ZOH offset; the central difference of the (smooth) velocity is zero-phase and exact
    acc = np.gradient(v, dt)
    return xf, v, acc


def estimate_delay(x, y, fs_hz: float, max_lag_s: float = 0.1) -> float:
    """Delay [s] of y behind x (> 0: y lags x) maximising the normalised cross-correlation."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    y = np.asarray(y, dtype=float) - np.mean(y)
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    max_lag = int(round(max_lag_s * fs_hz))
    if max_lag < 1 or max_lag >= n:
        raise AnalysisError(f'max_lag_s {max_lag_s} gives {max_lag} samples for a signal of {n}')
    c = signal.correlate(y, x, mode='full', method='fft')
    lags = signal.correlation_lags(n, n, mode='full')
    sel = np.abs(lags) <= max_lag
    c, lags = c[sel], lags[sel]
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2.0 * c[i] + c[i + 1]
        if den != 0.0:
            frac = 0.5 * (c[i - 1] - c[i + 1]) / den
    return (lags[i] + frac) / fs_hz


def shift(x, delay_samples: float) -> np.ndarray:
    """x delayed by `delay_samples` (may be fractional; linear interpolation, edges held)."""
    x = np.asarray(x, dtype=float)
    k = np.arange(x.size, dtype=float)
    return np.interp(k - delay_samples, k, x)
