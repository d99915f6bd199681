"""ADC/DAC quantization (thesis 2.6.2): error bounds, saturation, codes, ZOH."""
import math

import numpy as np
import pytest

from clamp_io.converters import Adc, Dac, check_finite
from clamp_io.errors import ConverterConfigError, IoError, NonFiniteValueError


@pytest.mark.parametrize('bits', [12, 16, 20])
@pytest.mark.parametrize('low, high', [(0.0, 2.0), (0.0, 250e5), (-10.0, 10.0)])
def test_quantization_error_at_most_half_lsb_inside_range(bits, low, high):
    adc = Adc(bits, low, high)
    lsb = (high - low) / 2 ** bits
    assert adc.lsb == pytest.approx(lsb, rel=1e-15)
    rng = np.random.default_rng(1234 + bits)
    x = rng.uniform(low, high - lsb / 2, size=20000)
    err = np.abs(adc.quantize(x) - x)
    assert err.max() <= lsb / 2 * (1 + 1e-9)
    # rounding (not truncation): the error is spread over the whole +-lsb/2, mean ~ 0
    assert err.max() > 0.45 * lsb
    assert abs(np.mean(adc.quantize(x) - x)) < 0.02 * lsb
    # scalar path agrees with the array path
    for xi in x[:50]:
        assert adc.quantize(float(xi)) == pytest.approx(float(adc.quantize(np.array([xi]))[0]), abs=0)


@pytest.mark.parametrize('bits', [12, 16, 20])
def test_saturation_at_the_limits(bits):
    adc = Adc(bits, 0.0, 2.0)
    top = 2.0 - 2.0 / 2 ** bits
    assert adc.code(-5.0) == 0 and adc.quantize(-5.0) == 0.0
    assert adc.code(0.0) == 0
    assert adc.code(2.0) == 2 ** bits - 1 and adc.quantize(2.0) == pytest.approx(top, abs=1e-15)
    assert adc.code(1e9) == 2 ** bits - 1
    codes = adc.code(np.linspace(-1, 3, 1001))
    assert codes.min() == 0 and codes.max() == 2 ** bits - 1
    # the top half lsb maps to the top level, error <= 1 lsb at x = high
    assert abs(adc.quantize(2.0) - 2.0) <= adc.lsb * (1 + 1e-12)


def test_levels_match_recorded_steps():
    # sidecar M01.json: 12-bit over 0..2 m -> step 2/4096 m; valve 12-bit +-10 V -> 20/4096 V
    assert Adc(12, 0.0, 2.0).lsb == 0.00048828125
    assert Dac(12, -10.0, 10.0).lsb == 0.0048828125
    adc = Adc(12, 0.0, 2.0)
    assert adc.quantize(1.62) == pytest.approx(3318 * 2 / 4096)   # 1.62 / (2/4096) = 3317.76 -> 3318
    assert adc.quantize(1.6201171875) == 1.6201171875              # a level maps to itself


def test_dac_zero_exact_and_limits():
    for bits in (1, 12, 16, 20, 24):
        dac = Dac(bits, -10.0, 10.0)
        assert dac.quantize(0.0) == 0.0
        assert dac.code(0.0) == 2 ** (bits - 1)   # thesis: signed code 0 = offset code 2**(n-1)
    dac = Dac(12, -10.0, 10.0)
    assert dac.quantize(-10.0) == -10.0
    assert dac.quantize(10.0) == pytest.approx(10.0 - 20 / 4096)
    assert dac.quantize(25.0) == dac.quantize(10.0)


def test_dac_zero_order_hold_reconstruction():
    dac = Dac(12, -10.0, 10.0)
    samples = [0.0, 1.0, -3.0]
    t = np.array([0.0, 0.0005, 0.000999, 0.001, 0.0019, 0.002, 0.0105])
    out = dac.reconstruct(samples, 0.001, t)
    q = [dac.quantize(s) for s in samples]
    assert list(out) == [q[0], q[0], q[0], q[1], q[1], q[2], q[2]]


@pytest.mark.parametrize('bits', [0, 25, -1, 12.0, True, '12'])
def test_bad_bits_rejected(bits):
    with pytest.raises(ConverterConfigError, match='bits'):
        Adc(bits, 0.0, 1.0)


def test_bad_range_rejected():
    with pytest.raises(ConverterConfigError, match='high must be > low'):
        Dac(12, 1.0, 1.0)
    with pytest.raises(NonFiniteValueError, match='low'):
        Adc(12, float('nan'), 1.0)


def test_non_finite_values_named():
    adc = Adc(12, 0.0, 2.0, name='crosshead_position_m')
    for bad in (float('nan'), float('inf'), -float('inf')):
        with pytest.raises(NonFiniteValueError, match='crosshead_position_m') as info:
            adc.quantize(bad)
        assert isinstance(info.value, IoError) and isinstance(info.value, ValueError)
    with pytest.raises(NonFiniteValueError, match='crosshead_position_m'):
        adc.quantize(np.array([0.1, math.nan]))
    with pytest.raises(NonFiniteValueError, match='valve_v'):
        check_finite('valve_v', 'abc')
    assert check_finite('x', np.float64(1.5)) == 1.5
