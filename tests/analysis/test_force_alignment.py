"""A force-only recording whose force row k is the force over [t_{k-1}, t_k] (Measurement.force_is_period_mean, our
plant's thesis actuator) is balanced against the motion at t_k - dt / 2 (residuals.prepare): half a sample apart,
a fitted mass error came out ~1 % low on a noise-free machine with nothing else (reports/validation_recovery/
mass_bias.md)."""
from dataclasses import replace

import numpy as np
import pytest

import sim_helpers as h
from clamp_analysis.residuals import prepare

DM_LSP_KG = 5000.0


def fitted_lsp_kg(recs, aligned):
    A, b = [], []
    for m in recs:
        p = prepare(replace(m, force_is_period_mean=aligned), h.SPEC, 0.065)
        j, dj = p.comps['j'], p.comps['dj_per_m']
        g = np.column_stack([p.a_mps2, j * j * p.a_mps2 + j * dj * p.v_mps ** 2])
        A.append(g[p.mask])
        b.append((p.force_n - p.force_model_n)[p.mask])
    th, *_ = np.linalg.lstsq(np.vstack(A), -np.concatenate(b), rcond=None)   # model force - (th . g)
    return float(th[1])


@pytest.fixture(scope='module')
def noise_free():
    saved = h.quantise
    h.quantise = lambda x, lo, hi, bits=12: np.asarray(x, dtype=float)
    try:
        eff = [{'class': 'MassError', 'parameters': {'crosshead_kg': 0.0, 'lsp_kg': DM_LSP_KG}}]
        return [h.make_measurement(f'mass{i}', eff, mold, v) for i, (mold, v) in enumerate(h.CONDITIONS[:3])]
    finally:
        h.quantise = saved


def test_synthetic_recordings_declare_the_period_mean_force(noise_free):
    assert all(m.force_is_period_mean for m in noise_free)


def test_aligned_mass_error_is_right_on_a_noise_free_machine(noise_free):
    assert fitted_lsp_kg(noise_free, aligned=True) == pytest.approx(DM_LSP_KG, rel=0.003)


def test_half_a_sample_apart_the_mass_error_comes_out_low(noise_free):
    """The bias the alignment removes (the case it is for): >= 0.5 % low without it."""
    assert fitted_lsp_kg(noise_free, aligned=False) < 0.995 * DM_LSP_KG
