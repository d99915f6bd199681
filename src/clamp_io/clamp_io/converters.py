"""A/D and D/A converters of the I/O rack (thesis section 2.6.2, Fig. 2-18).

ADC (Fig. 2-18b): limiter -> sampler -> quantizer. DAC (Fig. 2-18a): limiter -> quantizer ->
reconstruction (zero-order hold over one period). Both are uniform mid-tread quantizers with
rounding to the nearest level over ``[low, high]`` with ``2**bits`` codes:

    lsb = (high - low) / 2**bits,   code = clip(floor((x - low) / lsb + 1/2), 0, 2**bits - 1),
    value = low + code * lsb.

This is the offset-binary form of the thesis' integer range ``-2**(n-1) .. 2**(n-1)-1``
(signed code = code - 2**(n-1)); for a bipolar range 0 V is a level (code 2**(n-1)). It
reproduces the recorded measurements exactly (position step 2/4096 m over 0..2 m, pressure
step 250/4096 bar, valve step 20/4096 V). The quantization error is at most lsb/2 on
``[low, high - lsb/2]``; the topmost half LSB (and everything above, by the limiter) maps to
the top level ``high - lsb`` (error at most lsb at x = high).
"""
from __future__ import annotations

import math

import numpy as np

from clamp_io.errors import ConverterConfigError, NonFiniteValueError

MIN_BITS = 1
MAX_BITS = 24
DEFAULT_BITS = 12
STANDARD_BITS = (12, 16, 20)   # the resolutions studied in thesis section 4 (Figs. 4-7, 4-8)


def check_finite(name: str, value) -> float:
    """Return ``float(value)``; raise NonFiniteValueError naming the signal if NaN/inf/not a number."""
    if type(value) is float and math.isfinite(value):      # the 1 kHz path: already a finite float
        return value
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise NonFiniteValueError(name, value) from None
    if not math.isfinite(x):
        raise NonFiniteValueError(name, x)
    return x


class _UniformQuantizer:
    """Limiter + rounding quantizer shared by Adc and Dac."""

    def __init__(self, bits: int, low: float, high: float, name: str):
        if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not MIN_BITS <= bits <= MAX_BITS:
            raise ConverterConfigError(f'{name}: bits must be an integer in [{MIN_BITS}, {MAX_BITS}], got {bits!r}')
        low = check_finite(f'{name}.low', low)
        high = check_finite(f'{name}.high', high)
        if not high > low:
            raise ConverterConfigError(f'{name}: high must be > low, got low={low!r}, high={high!r}')
        self.name = name
        self.bits = int(bits)
        self.low = low
        self.high = high
        self.levels = 2 ** self.bits
        self.lsb = (high - low) / self.levels

    @property
    def max_value(self) -> float:
        """The top level, ``high - lsb``."""
        return self.low + (self.levels - 1) * self.lsb

    def limit(self, x):
        """The limiter: clip to [low, high]."""
        return np.clip(x, self.low, self.high) if isinstance(x, np.ndarray) else min(max(x, self.low), self.high)

    def code(self, x) -> int | np.ndarray:
        """Integer code in [0, 2**bits - 1] of a finite value (scalar -> int, array -> int64 array)."""
        if isinstance(x, np.ndarray):
            arr = np.asarray(x, dtype=float)
            if not np.all(np.isfinite(arr)):
                bad = arr[~np.isfinite(arr)].flat[0]
                raise NonFiniteValueError(self.name, float(bad))
            c = np.floor((self.limit(arr) - self.low) / self.lsb + 0.5)
            return np.clip(c, 0, self.levels - 1).astype(np.int64)
        x = check_finite(self.name, x)
        c = math.floor((self.limit(x) - self.low) / self.lsb + 0.5)
        return min(max(c, 0), self.levels - 1)

    def value(self, code):
        """Analog level of a code (inverse of :meth:`code` on the levels)."""
        return self.low + code * self.lsb

    def quantize(self, x):
        """Limit and quantize a finite value (or array) to the nearest level."""
        if type(x) is float:
            # the 1 kHz path: limit(), code() and value() of a float written out (the same operations)
            v = x
            if not v - v == 0.0:                                  # math.isfinite(v): inf - inf, nan - nan are nan
                raise NonFiniteValueError(self.name, x)
            low, high, top = self.low, self.high, self.levels - 1
            v = low if low > v else v                             # limiter: min(max(v, low), high)
            v = high if high < v else v
            c = int((v - low) / self.lsb + 0.5)                   # math.floor: the argument is >= 0.5
            c = 0 if 0 > c else c                                 # code clipped to [0, 2**bits - 1]
            return low + (top if top < c else c) * self.lsb
        code = self.code(x)
        return self.value(code.astype(float)) if isinstance(code, np.ndarray) else float(self.value(code))

    def __repr__(self):
        return f'{type(self).__name__}(bits={self.bits}, low={self.low!r}, high={self.high!r}, name={self.name!r})'


class Adc(_UniformQuantizer):
    """A/D converter, Fig. 2-18b: limiter, sampler (the rack's tick), quantizer.

    ``Adc(12, 0.0, 2.0)`` is the crosshead position channel (lsb = 2/4096 m).
    """

    def __init__(self, bits: int = DEFAULT_BITS, low: float = 0.0, high: float = 1.0, name: str = 'adc'):
        super().__init__(bits, low, high, name)

    def sample(self, samples, k: int):
        """The sampler: the quantized value of sample ``k`` of a sequence of analog values."""
        return self.quantize(samples[k])


class Dac(_UniformQuantizer):
    """D/A converter, Fig. 2-18a: limiter, quantizer, zero-order-hold reconstruction.

    ``Dac(12, -10.0, 10.0)`` is the valve output (lsb = 20/4096 V, 0 V exact).
    """

    def __init__(self, bits: int = DEFAULT_BITS, low: float = -10.0, high: float = 10.0, name: str = 'dac'):
        super().__init__(bits, low, high, name)

    def reconstruct(self, samples, period_s: float, t_s):
        """Zero-order hold: the analog output at time(s) ``t_s`` of the quantized ``samples`` (sample k on [kT, (k+1)T)).

        Before t = 0 the first sample is returned; after the last period the last sample is held.
        """
        if not period_s > 0:
            raise ConverterConfigError(f'{self.name}: period_s must be > 0, got {period_s!r}')
        levels = np.asarray(self.quantize(np.asarray(samples, dtype=float)), dtype=float)
        if levels.size == 0:
            raise ConverterConfigError(f'{self.name}: reconstruct needs at least one sample')
        # small relative guard so that t = k*T lands in period k despite binary rounding
        idx = np.floor(np.asarray(t_s, dtype=float) / period_s + 1e-9).astype(np.int64)
        out = levels[np.clip(idx, 0, levels.size - 1)]
        return float(out) if out.ndim == 0 else out
