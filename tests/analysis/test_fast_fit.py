"""Issue 14, must-show 5: the fast paths of the fit give the reference path's fitted values, bit for bit.

The fast paths (candidates.py, residuals.Prepared.memo, hydraulic_channel.cached_replay): a whole-series effect's
delta (Stribeck, stretch, APL clearance) and the actuator's command chain kept per exact parameters; the
pointwise effects of a fit that also holds whole-series effects evaluated at the fit samples alone; the hydraulic
replay kept per exact parameter set. The reference: every value computed at every evaluation, every effect on
the whole recording, every replay run. Compared on the shipped M01. Bit for bit, not to a tolerance: these
fits are sensitive to rounding (a regressor changed by 4e-16 relative, S(a x) for a S(x), moved a 10-parameter
fit's first step by 3e-4 and its end point to another minimum), so only the same arithmetic keeps the results.
"""
from pathlib import Path

import numpy as np
import pytest

from clamp_analysis import candidates as cm
from clamp_analysis import hydraulic_channel as hc
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import Prepared, prepare
from clamp_plant.spec import MachineSpec, default_spec_path

DATA = Path(__file__).resolve().parents[2] / 'data' / 'measurements'
REL = 1e-9


@pytest.fixture(scope='module')
def setup():
    spec = MachineSpec.load(default_spec_path())
    m = load_measurement(DATA / 'M01.csv', spec)
    return spec, m


def _prep(setup):
    spec, m = setup
    return prepare(m, spec)          # a fresh recording: no cached series from another fit


def _effects(spec):
    cands = [cm.CoulombLsp(spec), cm.StretchFrictionCandidate(spec, 'lsp'), cm.StribeckCrosshead(),
             cm.ContactOffset(), cm.MassErrorCandidate(), cm.AplClearanceCandidate(spec)]
    return [(c, np.asarray(c.x0, float)) for c in cands]


def _actuator_effects(spec):
    cands = [cm.ValveDeadbandCandidate(), cm.HydraulicComplianceCandidate(spec), cm.PumpFlowLimitCandidate(spec)]
    return [(c, np.asarray(c.x0, float)) for c in cands]


def _no_memo(monkeypatch):
    calls = []

    def compute(self, key, make):          # the reference: every value computed where it is used
        calls.append(key)
        return make()
    monkeypatch.setattr(Prepared, 'memo', compute)
    return calls


def _same(a, b):
    assert a.cost == b.cost
    for x, y in zip(a.thetas + a.stderr, b.thetas + b.stderr):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.cov, b.cov)


@pytest.mark.parametrize('channel', ['mechanics', 'actuator'])
def test_a_joint_fit_is_the_reference_fit_bit_for_bit(setup, monkeypatch, channel):
    spec, _ = setup
    eff = _effects if channel == 'mechanics' else _actuator_effects
    hits = []
    orig = Prepared.memo

    def counted(self, key, make):
        n = len(self.extra.get('memo', {}))
        out = orig(self, key, make)
        hits.append(len(self.extra['memo']) == n)        # nothing new stored: a hit
        return out
    monkeypatch.setattr(Prepared, 'memo', counted)
    fast = cm.fit([_prep(setup)], spec, channel, eff(spec))
    assert sum(hits) > 0.5 * len(hits)                   # the memo is used, and mostly hits
    calls = _no_memo(monkeypatch)
    ref = cm.fit([_prep(setup)], spec, channel, eff(spec), split_pointwise=False)
    assert len(calls) >= len(hits)                      # every memoised value recomputed where it is used
    _same(fast, ref)


def test_the_cached_replay_is_the_replay(setup):
    spec, _ = setup
    p = _prep(setup)
    theta = {'spool_time_constant_s': 0.012, 'compensator_band_pa': 5.0e5}
    first = hc.recording_residuals(p, spec, theta)
    again = hc.recording_residuals(p, spec, dict(theta))      # a hit
    params, kw = hc._kwargs(theta)
    f, pa, pb = hc.replay(p, spec, params, **kw)
    m = p.mask
    direct = ((p.force_n - p.smooth(f))[m], ((p.p_a_pa - pa) / hc.PRESSURE_UNIT_PA)[m],
              ((p.p_b_pa - pb) / hc.PRESSURE_UNIT_PA)[m])
    for a, b, c in zip(first, again, direct):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, c)
    other = hc.recording_residuals(p, spec, {**theta, 'compensator_band_pa': 6.0e5})   # not a stale hit
    assert np.max(np.abs(other[1] - first[1])) > 0.0


def test_clamp_validate_of_one_recording_is_the_reference_run(setup, monkeypatch):
    """The whole loop (selection, simplification, pruning, joint refit, hydraulic search and refit) on M01 with
    M02 held out: the same effects, fitted values, intervals and residuals as with every value recomputed."""
    import json
    from functools import partial

    from clamp_analysis.validate import run_validation
    spec, _ = setup
    keys = ('effects_added', 'fitted_effects', 'joint', 'final', 'holdout', 'channels', 'hydraulic_effects')

    def run():
        s = run_validation([DATA / 'M01.csv'], [DATA / 'M02.csv'], log=lambda m: None, spec=spec)
        return json.dumps({k: s.get(k) for k in keys}, sort_keys=True, default=str)
    fast = run()
    replays = []

    def replay_every_time(p, spec_, theta):
        replays.append(1)
        params, kw = hc._kwargs(theta)
        return hc.replay(p, spec_, params, **kw)
    _no_memo(monkeypatch)
    monkeypatch.setattr(cm, 'fit', partial(cm.fit, split_pointwise=False))
    monkeypatch.setattr(hc, 'cached_replay', replay_every_time)
    ref = run()
    assert replays                      # the reference run did replay through the patched path
    assert '"effects_added": [{' in fast
    assert fast == ref


def test_the_lowpass_is_scipys_sosfilt_bit_for_bit():
    from scipy import signal

    from clamp_analysis import conditioning as cd
    rng = np.random.default_rng(3)
    sos, zi = cd._butter_sos(12.6, 1000.0, 4)
    for n in (50, 6539):
        x = np.cumsum(rng.normal(size=n))
        ref = signal.sosfilt(sos, x, zi=zi * x[0])[0]
        np.testing.assert_array_equal(cd._sosfilt_1d(sos, x, zi * x[0]), ref)
        np.testing.assert_array_equal(cd._sosfilt_1d(sos, x[::-1], zi * x[-1]),
                                      signal.sosfilt(sos, x[::-1], zi=zi * x[-1])[0])
    assert cd._SOSFILT is not None          # the fast routine is the one in use


def test_the_hydraulic_search_without_the_losers_selects_and_fits_the_same(setup, monkeypatch):
    """drop_loss: a candidate that lost on the held-out recording by more than 5 % is not tried again; here
    (the differential changeover, the spool lag and two that lose on M01 / M02) the selected effects and their
    fitted values are those of trying every candidate every round, with fewer replays."""
    spec, _ = setup
    rows = [r for r in hc.HYDRAULIC_CANDIDATES
            if r[0] in ('differential_changeover', 'spool_lag', 'command_delay', 'piston_leakage')]
    counts = {}
    orig = hc.replay

    def counted(*a, **k):
        counts[key] = counts.get(key, 0) + 1
        return orig(*a, **k)
    monkeypatch.setattr(hc, 'replay', counted)
    out = {}
    for key, drop in (('all', None), ('drop', 0.05)):
        out[key] = hc.search([_prep(setup)], [prepare(load_measurement(DATA / 'M02.csv', spec), spec)], spec,
                             log=lambda s: None, max_effects=3, candidates=rows, drop_loss=drop)
    assert out['drop']['not_retried']                        # something was dropped ...
    assert counts['drop'] < counts['all']                    # ... and replays were saved
    assert [e['name'] for e in out['drop']['effects']] == [e['name'] for e in out['all']['effects']]
    assert out['drop']['theta'] == out['all']['theta']
    assert out['drop']['final'] == out['all']['final']
