"""Erratum (section 4.5, docs/errata.md): the SVF's delay is 2 zeta / omega, so "1 Hz -> 25 ms" is
misprinted (1 Hz gives 223 ms; 25 ms is about 10 Hz, the bandwidth of Fig 4-6). Checked on the project's
estimator, not on the formula: a constant acceleration a gives a position a t^2 / 2, and the estimate then
trails the true velocity a t by a fixed time lag."""
import math

import pytest

from clamp_controller.estimators import Svf2
from clamp_controller.loop_analysis import ramp_lag_s

T_S = 1e-3
ZETA = 0.7


def lag_s(cutoff_hz: float, duration_s: float) -> float:
    return ramp_lag_s(Svf2(T_S, cutoff_hz, ZETA), duration_s)


@pytest.mark.parametrize('cutoff_hz, duration_s', [(100.0, 2.0), (10.0, 3.0), (1.0, 20.0)])
def test_svf2_delay_is_two_zeta_over_omega(cutoff_hz, duration_s):
    expected = 2.0 * ZETA / (2.0 * math.pi * cutoff_hz)
    assert lag_s(cutoff_hz, duration_s) == pytest.approx(expected, abs=T_S)   # forward Euler: within one period


def test_the_printed_one_hertz_delay_is_off_by_a_decade():
    assert lag_s(1.0, 20.0) > 0.2            # not "about 25 ms"
    assert lag_s(10.0, 3.0) == pytest.approx(0.025, abs=0.004)   # 25 ms belongs to ~10 Hz
