"""candidates.covariance on regressions whose residuals are correlated in time (the equation-error residual of
a recording: smoothing and slow misfit make it an AR process, and the regressors are slow too): the HAC
(Newey-West) sandwich's 95 % intervals cover a known truth about 95 % of the time, where the naive
s^2 (J^T J)^-1 covers far less (per parameter, 300 draws). The truth is drawn by the test, never taken from the code."""
import numpy as np

from clamp_analysis.candidates import covariance, hac_bandwidth


def ar1(rng, n, rho, size=1):
    e = rng.normal(size=(n, size))
    x = np.empty_like(e)
    x[0] = e[0] / np.sqrt(1.0 - rho * rho)
    for t in range(1, n):
        x[t] = rho * x[t - 1] + e[t]
    return x


def coverage(rho, n_rep=300, segments=(400, 300, 500), seed=11):
    rng = np.random.default_rng(seed)
    beta = np.array([2.0, -1.0])
    n = sum(segments)
    hits_hac = hits_naive = 0.0
    for _ in range(n_rep):
        # per segment (recording): slow regressors and an AR(1) residual; nothing is correlated across segments
        X = np.concatenate([ar1(rng, m, 0.95, 2) for m in segments])
        e = np.concatenate([ar1(rng, m, rho)[:, 0] for m in segments])
        y = X @ beta + e
        b, *_ = np.linalg.lstsq(X, y, rcond=None)
        r = y - X @ b
        J = -X                                   # d r / d beta, as least_squares reports it
        _, se = covariance(J, r, segments=segments)
        hits_hac += np.mean(np.abs(b - beta) <= 1.96 * se)
        s2 = r @ r / (n - 2)
        se0 = np.sqrt(np.diag(np.linalg.inv(X.T @ X)) * s2)
        hits_naive += np.mean(np.abs(b - beta) <= 1.96 * se0)
    return hits_hac / n_rep, hits_naive / n_rep


def test_hac_intervals_cover_the_truth_under_ar1_residuals():
    hac, naive = coverage(rho=0.9)
    assert naive < 0.6, naive                     # the naive interval is far too narrow here
    assert 0.85 <= hac <= 0.99, hac               # each parameter's 95 % interval


def test_white_residuals_keep_the_nominal_coverage():
    hac, naive = coverage(rho=0.0, n_rep=200, seed=12)
    assert 0.88 <= hac <= 0.99, hac
    assert 0.88 <= naive <= 0.99, naive


def test_bandwidth_grows_with_persistence_and_stays_in_the_segment():
    rng = np.random.default_rng(3)
    segs = [300, 200]
    low = hac_bandwidth(ar1(rng, 500, 0.1, 2), segs)
    high = hac_bandwidth(ar1(rng, 500, 0.97, 2), segs)
    assert low < high <= max(segs) - 1
