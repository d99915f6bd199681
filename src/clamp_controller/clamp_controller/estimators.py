"""Velocity estimation from the sampled (quantized) crosshead position (section 4.4, Appendix F).

Three methods, same interface (``reset(position_m)``, ``step(position_m) -> velocity_mps``,
``transfer_function(T) -> (b, a)`` in descending powers of z, as scipy.signal.freqz expects):

* :class:`Stork`: App. F.3 (Fig. F-6): 1st-order low pass on the position, moving-average
  difference (eq. F.9, corrected), 1st-order low pass on the velocity.
* :class:`Svf1`: first-order state variable filter, eq. F.2 discretised with forward Euler (eq. F.4).
* :class:`Svf2`: second-order state variable filter, eq. F.5 with forward Euler (eq. F.6, corrected).

Errata (derived, see the report):
* eq. F.9 prints the denominator 3 T. The sum of the three 3-sample differences of a ramp
  x_k = v k T is 3 * 3 v T = 9 v T, so the denominator must be 9 T for unit DC gain.
* eq. F.6 lacks the constant 1: (z-1)^2/T^2 + K2 (z-1)/T + K1, times T^2, is
  z^2 + (K2 T - 2) z + (1 - K2 T + K1 T^2).
"""
from __future__ import annotations

import math

import numpy as np

from clamp_controller.errors import EstimatorError

ESTIMATORS = ('stork', 'svf1', 'svf2')


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise EstimatorError(f'velocity estimator {name!r} = {value!r} must be finite and > 0')
    return value


class LowPass1:
    """1st-order low pass (= 1st-order Bessel), pole matched: y_k = a y_{k-1} + (1 - a) x_k, a = exp(-2 pi f T).

    H(z) = (1 - a) z / (z - a): unit DC gain, no extra sample delay.
    """

    def __init__(self, cutoff_hz: float, sample_time_s: float):
        self.cutoff_hz = _positive('cutoff_hz', cutoff_hz)
        self.sample_time_s = _positive('sample_time_s', sample_time_s)
        self.pole = math.exp(-2.0 * math.pi * self.cutoff_hz * self.sample_time_s)
        self._y = 0.0

    def reset(self, value: float):
        self._y = float(value)

    def step(self, x: float) -> float:
        self._y = self.pole * self._y + (1.0 - self.pole) * x
        return self._y

    @staticmethod
    def coefficients(cutoff_hz: float, sample_time_s: float):
        a = math.exp(-2.0 * math.pi * cutoff_hz * sample_time_s)
        return np.array([1.0 - a, 0.0]), np.array([1.0, -a])


class Stork:
    """App. F.3: LP(position) -> corrected eq. F.9 moving difference -> LP(velocity).

    eq. F.9 (corrected): v_k = [(x_k - x_{k-3}) + (x_{k-1} - x_{k-4}) + (x_{k-2} - x_{k-5})] / (9 T)
    """

    def __init__(self, sample_time_s: float = 1e-3, position_cutoff_hz: float = 40.0,
                 velocity_cutoff_hz: float = 40.0):
        self.sample_time_s = _positive('sample_time_s', sample_time_s)
        self._check_nyquist('position_cutoff_hz', position_cutoff_hz)
        self._check_nyquist('velocity_cutoff_hz', velocity_cutoff_hz)
        self.position_lp = LowPass1(position_cutoff_hz, sample_time_s)
        self.velocity_lp = LowPass1(velocity_cutoff_hz, sample_time_s)
        # x_k, x_{k-1}, ..., x_{k-5} (filtered positions): a list of floats, as numpy costs microseconds per
        # operation on six scalars
        self._history = [0.0] * 6
        self._position = 0.0
        self._nine_t = 9.0 * self.sample_time_s

    def _check_nyquist(self, name: str, f_hz: float):
        f_hz = _positive(name, f_hz)
        if f_hz >= 0.5 / self.sample_time_s:
            raise EstimatorError(f'velocity estimator {name!r} = {f_hz} Hz must be below the Nyquist '
                                 f'frequency {0.5 / self.sample_time_s} Hz')

    @property
    def filtered_position_m(self) -> float:
        return self._position

    def reset(self, position_m: float):
        self.position_lp.reset(position_m)
        self.velocity_lp.reset(0.0)
        self._position = float(position_m)
        self._history = [self._position] * 6

    def step(self, position_m: float) -> float:
        x = self.position_lp.step(float(position_m))
        self._position = x
        h = self._history
        h.pop()
        h.insert(0, x)
        v = ((h[0] - h[3]) + (h[1] - h[4]) + (h[2] - h[5])) / self._nine_t   # eq. F.9 (9 T)
        return self.velocity_lp.step(v)

    def transfer_function(self, sample_time_s: float | None = None):
        t = self.sample_time_s if sample_time_s is None else _positive('sample_time_s', sample_time_s)
        b1, a1 = LowPass1.coefficients(self.position_lp.cutoff_hz, t)
        b2, a2 = LowPass1.coefficients(self.velocity_lp.cutoff_hz, t)
        # (1 + z^-1 + z^-2)(1 - z^-3) / (9T) = (z^2 + z + 1)(z^3 - 1) / (9 T z^5)
        bd = np.polymul([1.0, 1.0, 1.0], [1.0, 0.0, 0.0, -1.0]) / (9.0 * t)
        ad = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        return np.polymul(np.polymul(b1, bd), b2), np.polymul(np.polymul(a1, ad), a2)


class Svf1:
    """First-order SVF (Fig. F-1): v_k = K (x_k - xh_k), xh_{k+1} = xh_k + T v_k.

    H(z) = K (z - 1) / (z - (1 - K T))   (eq. F.4, forward Euler of eq. F.2), K = 2 pi f (eq. F.1).
    Stable iff |1 - K T| < 1, i.e. K T < 2.
    """

    def __init__(self, sample_time_s: float = 1e-3, cutoff_hz: float = 25.0):
        self.sample_time_s = _positive('sample_time_s', sample_time_s)
        self.cutoff_hz = _positive('svf_hz', cutoff_hz)
        self.gain = 2.0 * math.pi * self.cutoff_hz   # eq. F.1
        kt = self.gain * self.sample_time_s
        if kt >= 2.0:
            raise EstimatorError(
                f"velocity estimator 'svf_hz' = {cutoff_hz} Hz: forward-Euler SVF1 is unstable for "
                f'K T = {kt:.3f} >= 2 (pole 1 - K T = {1 - kt:.3f} outside the unit circle); '
                f'need svf_hz < {1.0 / (math.pi * self.sample_time_s):.1f} Hz at T = {self.sample_time_s} s')
        self._xh = 0.0

    def reset(self, position_m: float):
        self._xh = float(position_m)

    def step(self, position_m: float) -> float:
        v = self.gain * (float(position_m) - self._xh)
        self._xh += self.sample_time_s * v
        return v

    def transfer_function(self, sample_time_s: float | None = None):
        t = self.sample_time_s if sample_time_s is None else _positive('sample_time_s', sample_time_s)
        k = self.gain
        return np.array([k, -k]), np.array([1.0, -(1.0 - k * t)])   # eq. F.4

    def poles(self, sample_time_s: float | None = None):
        return np.roots(self.transfer_function(sample_time_s)[1])


class Svf2:
    """Second-order SVF (Fig. F-3), forward Euler of dx1 = x2, dx2 = K1 (x - x1) - K2 x2:

        v_k = x2_k ;  x1_{k+1} = x1_k + T x2_k ;  x2_{k+1} = x2_k + T (K1 (x_k - x1_k) - K2 x2_k)

    H(z) = K1 T (z - 1) / (z^2 + (K2 T - 2) z + (1 - K2 T + K1 T^2))   (eq. F.6 corrected),
    K1 = w^2, K2 = 2 zeta w (eq. F.7), w = 2 pi f.
    """

    def __init__(self, sample_time_s: float = 1e-3, cutoff_hz: float = 50.0, damping: float = 0.7):
        self.sample_time_s = _positive('sample_time_s', sample_time_s)
        self.cutoff_hz = _positive('svf_hz', cutoff_hz)
        self.damping = _positive('svf_damping', damping)
        w = 2.0 * math.pi * self.cutoff_hz
        self.k1 = w * w                       # eq. F.7
        self.k2 = 2.0 * self.damping * w      # eq. F.7
        radius = float(np.max(np.abs(self.poles())))
        if radius >= 1.0:
            raise EstimatorError(
                f"velocity estimator 'svf_hz' = {cutoff_hz} Hz, 'svf_damping' = {damping}: forward-Euler "
                f'SVF2 is unstable at T = {self.sample_time_s} s (pole radius {radius:.4f} >= 1); '
                f'lower svf_hz or the damping')
        self._x1 = 0.0
        self._x2 = 0.0

    def reset(self, position_m: float):
        self._x1 = float(position_m)
        self._x2 = 0.0

    def step(self, position_m: float) -> float:
        t = self.sample_time_s
        v = self._x2
        x1 = self._x1
        self._x1 = x1 + t * v
        self._x2 = v + t * (self.k1 * (float(position_m) - x1) - self.k2 * v)
        return v

    def transfer_function(self, sample_time_s: float | None = None):
        t = self.sample_time_s if sample_time_s is None else _positive('sample_time_s', sample_time_s)
        b = np.array([0.0, self.k1 * t, -self.k1 * t])
        a = np.array([1.0, self.k2 * t - 2.0, 1.0 - self.k2 * t + self.k1 * t * t])   # eq. F.6 corrected
        return b, a

    def poles(self, sample_time_s: float | None = None):
        return np.roots(self.transfer_function(sample_time_s)[1])


def make_estimator(kind: str, sample_time_s: float, stork_position_hz: float = 40.0,
                   stork_velocity_hz: float = 40.0, svf_hz: float = 50.0, svf_damping: float = 0.7):
    """Factory for the ``estimator`` parameter: 'stork' | 'svf1' | 'svf2'."""
    if kind == 'stork':
        return Stork(sample_time_s, stork_position_hz, stork_velocity_hz)
    if kind == 'svf1':
        return Svf1(sample_time_s, svf_hz)
    if kind == 'svf2':
        return Svf2(sample_time_s, svf_hz, svf_damping)
    raise EstimatorError(f"velocity estimator 'estimator' = {kind!r} must be one of {ESTIMATORS}")


# ---- continuous references and the comparison of App. F.4 -------------------------------------

def continuous_svf1(s, k: float):
    """eq. F.2: H(s) = K s / (s + K)."""
    return k * s / (s + k)


def continuous_svf2(s, k1: float, k2: float):
    """eq. F.5: H(s) = K1 s / (s^2 + K2 s + K1)."""
    return k1 * s / (s * s + k2 * s + k1)


def bode_table(freqs_hz, sample_time_s: float = 2e-3, svf1_hz: float = 25.0, svf2_hz: float = 50.0,
               svf2_damping: float = 0.7, stork_position_hz: float = 40.0,
               stork_velocity_hz: float = 40.0) -> dict:
    """Magnitude [dB] and phase [deg] of the three discrete estimators and the continuous F.2 / F.5.

    Defaults are those of App. F.4 / Fig. F-7 (500 Hz sampling, SVF1 25 Hz, SVF2 50 Hz zeta 0.7);
    the Stork cutoffs default to the stock controller's 40 Hz. Returns
    ``{'freq_hz': array, '<method>': {'mag_db': array, 'phase_deg': array}}`` for
    methods stork, svf1, svf2, svf1_continuous, svf2_continuous.
    """
    from scipy.signal import freqz

    f = np.asarray(freqs_hz, dtype=float)
    w = 2.0 * np.pi * f
    methods = {
        'stork': Stork(sample_time_s, stork_position_hz, stork_velocity_hz),
        'svf1': Svf1(sample_time_s, svf1_hz),
        'svf2': Svf2(sample_time_s, svf2_hz, svf2_damping),
    }
    out = {'freq_hz': f}
    for name, est in methods.items():
        b, a = est.transfer_function(sample_time_s)
        _, h = freqz(b, a, worN=w * sample_time_s)
        out[name] = _mag_phase(h)
    s = 1j * w
    out['svf1_continuous'] = _mag_phase(continuous_svf1(s, methods['svf1'].gain))
    out['svf2_continuous'] = _mag_phase(continuous_svf2(s, methods['svf2'].k1, methods['svf2'].k2))
    return out


def _mag_phase(h):
    h = np.asarray(h)
    return {'mag_db': 20.0 * np.log10(np.abs(h)), 'phase_deg': np.degrees(np.unwrap(np.angle(h)))}
