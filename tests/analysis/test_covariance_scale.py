"""candidates.covariance with parameters in units of very different size (the hydraulic joint refit: a spool time
constant in s beside a compensator band in Pa): with their scales given, the standard errors follow the change of
units (theta' = c theta -> se' = c se) instead of one being taken for undetermined (se = inf) or cut by the
pseudo-inverse."""
import numpy as np

from clamp_analysis.candidates import covariance


def test_standard_errors_follow_a_change_of_units_when_scaled():
    rng = np.random.default_rng(7)
    J = rng.normal(size=(400, 2))                  # a well-conditioned fit in units of size 1
    r = rng.normal(size=400)
    _, se = covariance(J, r)
    assert np.all(np.isfinite(se)) and np.all(se > 0)
    c = np.array([1e-2, 1e6])                      # the second parameter now in units a million times smaller
    Jc = J / c                                     # d r / d theta' = (d r / d theta) / c
    _, se_unscaled = covariance(Jc, r)
    assert np.isinf(se_unscaled[0]) or np.isinf(se_unscaled[1]) or not np.allclose(se_unscaled, c * se)
    _, se_scaled = covariance(Jc, r, scale=c)
    assert np.allclose(se_scaled, c * se, rtol=1e-9)


def test_a_zero_column_stays_undetermined_with_scales():
    rng = np.random.default_rng(8)
    J = np.column_stack([rng.normal(size=200), np.zeros(200)])
    _, se = covariance(J, rng.normal(size=200), scale=[0.1, 1e6])
    assert np.isfinite(se[0]) and np.isinf(se[1])
