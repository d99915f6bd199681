"""A residual several times the recordings' own quantisation floor is reported as unexplained even when the 20 Hz
whiteness test passes it (issue 14, must-show 1: effects outside the library reported, with where and when).

The burst: a 4.6 Hz, 12.4 kN force ripple during 0.5 s of the closing stroke (the recovery study's outside-library
machine 203, benchmarks/recovery_study.py): decimated to 20 Hz its autocorrelation is ~0 at the odd lags, 2 of 20
lags leave the 99 % band, within the 10 % the whiteness test allows."""
from pathlib import Path

import numpy as np
import pytest

import sim_helpers as h
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import prepare, requantised, rms, sensor_steps
from clamp_analysis.validate import ValidationSettings, run_validation

SETTINGS = ValidationSettings(savgol_window_s=0.065, hydraulic_channel=False)
AMP_N, F_HZ, T0_S = 12400.0, 4.61, 0.784


def burst(t):
    on = (t >= T0_S) & (t < T0_S + 0.5)
    return np.where(on, AMP_N * np.sin(2.0 * np.pi * F_HZ * (t - T0_S)), 0.0)


def recordings(extra):
    speeds = np.random.default_rng(5203).uniform(0.9, 1.1, len(h.CONDITIONS))
    return [h.make_measurement(f'burst{i}', (), mold, v * s, extra_force=extra)
            for i, ((mold, v), s) in enumerate(zip(h.CONDITIONS, speeds))]


@pytest.fixture(scope='module')
def with_burst():
    return recordings(burst)


def test_burst_is_white_to_the_whiteness_test_alone(with_burst):
    """Without the floor rule the burst goes unreported: the case the rule is for."""
    s = run_validation(with_burst[:-1], with_burst[-1:], log=lambda m: None,
                       settings=ValidationSettings(savgol_window_s=0.065, hydraulic_channel=False,
                                                   unexplained_floor_ratio=None))
    assert [e for e in s['effects_added'] if e['channel'] == 'mechanics'] == []
    assert s['channels']['mechanics']['white_after'] is True


def test_burst_is_reported_unexplained_with_its_time(with_burst):
    s = run_validation(with_burst[:-1], with_burst[-1:], log=lambda m: None, settings=SETTINGS)
    named = [e for e in s['effects_added'] if e['category'] != 'unexplained']
    assert named == []                                             # nothing misattributed
    mech = [e for e in s['effects_added'] if e['name'] == 'unexplained_mechanics']
    assert len(mech) == 1
    p = mech[0]['parameters']
    t0, t1 = p['dominant_time_s']
    assert t0 < T0_S + 0.5 and t1 > T0_S                           # when: overlapping the burst
    assert 'quantisation floor' in p['why']
    floor = s['channels']['mechanics']['quantisation_floor_n']
    assert s['channels']['mechanics']['after'] >= SETTINGS.unexplained_floor_ratio * floor


def test_no_effect_recordings_stay_below_the_floor_rule():
    """The same runs without the burst or any effect: the residual is the quantisation's, below 2x its floor, and
    nothing is reported."""
    recs = recordings(None)
    s = run_validation(recs[:-1], recs[-1:], log=lambda m: None, settings=SETTINGS)
    assert s['effects_added'] == []
    m = s['channels']['mechanics']
    assert m['after'] < SETTINGS.unexplained_floor_ratio * m['quantisation_floor_n']


def test_sensor_steps_from_the_sidecar_and_from_the_data():
    m = load_measurement(Path(__file__).resolve().parents[2] / 'data' / 'measurements' / 'M01.csv')
    st = sensor_steps(m)
    assert st['position_m'] == pytest.approx(2.0 / 4096)           # sidecar: 12-bit ADC over 0..2 m
    assert st['p_a_pa'] == pytest.approx(250e5 / 4096) and st['p_b_pa'] == pytest.approx(250e5 / 4096)
    syn = recordings(None)[0]                                      # no sidecar: read off the quantised data
    st = sensor_steps(syn)
    assert st['position_m'] == pytest.approx(2.0 / 4096)
    assert st['force_n'] == pytest.approx(4.0e6 / 4096)


def test_requantised_adds_at_most_half_a_step():
    syn = recordings(None)[0]
    r = requantised(syn, seed=3)
    d = np.abs(r.crosshead_position_m - syn.crosshead_position_m)
    assert 0.0 < d.max() <= 0.5 * 2.0 / 4096 + 1e-12
    assert rms(d) == pytest.approx(2.0 / 4096 / np.sqrt(12.0), rel=0.05)     # uniform over +-step / 2
    p0, p1 = prepare(syn, h.SPEC, 0.065), prepare(r, h.SPEC, 0.065)
    assert rms((p1.force_n - p0.force_n)[p0.mask]) > 0.0
