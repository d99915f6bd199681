"""The hydraulic channel's pump droop (compensator band) and piston leakage candidates
(hydraulic_channel.HYDRAULIC_CANDIDATES): declared bounded, the default value is the channel without them, each
is found again from a synthetic recording made with a known value, and the fitted-model file carries it into the
plant's HydraulicParams."""
from dataclasses import replace

import numpy as np
import pytest

from clamp_analysis import hydraulic_channel as hc
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import prepare
from clamp_plant.hydraulics import HydraulicParams
from clamp_plant.model_file import hydraulic_params
from clamp_plant.spec import MachineSpec
from project_data import MEASUREMENTS

BAND = 'compensator_band_pa'
LEAK = 'leakage_conductance_m3_per_s_pa'
INJECTED = {BAND: 6.0e5, LEAK: 3.0e-11}


@pytest.fixture(scope='module')
def setup():
    spec = MachineSpec.load()
    p = prepare(load_measurement(MEASUREMENTS / 'M02.csv', spec), spec)
    return spec, p


@pytest.mark.parametrize('key,category,unit', [(BAND, 'pump_flow_limit', 'Pa'),
                                               (LEAK, 'hydraulic_compliance', 'm^3/(s Pa)')])
def test_candidate_is_declared_bounded(key, category, unit):
    (row,) = [r for r in hc.HYDRAULIC_CANDIDATES if r[2] == key]
    assert row[1] == category and row[3] == unit
    assert key in hc.PARAM_FIELDS
    lo, hi = hc.bounds_of(key)
    assert 0.0 <= lo < hi


def test_zero_leakage_is_the_channel_without_it(setup):
    spec, p = setup
    f0 = hc.replay(p, spec)[0]
    assert np.array_equal(f0, hc.replay(p, spec, HydraulicParams(**{LEAK: 0.0}))[0])
    assert np.array_equal(f0, hc.replay(p, spec, HydraulicParams(**{BAND: HydraulicParams().compensator_band_pa}))[0])


@pytest.mark.parametrize('key', [BAND, LEAK])
def test_the_value_is_found_again_from_a_recording_made_with_it(setup, key):
    """The force of M02's replay with the injected value as the 'measured' force: the channel's bounded 1-D fit
    (the search's step) returns it, and the SSE at the default is far from the minimum."""
    from scipy import optimize
    spec, p = setup
    made = replace(p, force_n=p.smooth(hc.replay(p, spec, HydraulicParams(**{key: INJECTED[key]}))[0]))
    lo, hi = hc.bounds_of(key)
    res = optimize.minimize_scalar(lambda x: hc.channel_sse([made], spec, {key: float(x)})[0], bounds=(lo, hi),
                                   method='bounded', options={'xatol': 1e-4 * (hi - lo), 'maxiter': 40})
    assert res.x == pytest.approx(INJECTED[key], rel=0.02)
    default = getattr(HydraulicParams(), key)
    assert hc.channel_sse([made], spec, {key: default})[0] > 100.0 * max(res.fun, 1.0)


def test_model_file_entries_carry_them_to_the_plant():
    result = {'effects': [{'name': 'pump_droop', 'category': 'pump_flow_limit', 'parameters': {BAND: 5e5},
                           'stderr': {BAND: 1e4}},
                          {'name': 'piston_leakage', 'category': 'hydraulic_compliance', 'parameters': {LEAK: 2e-11},
                           'stderr': {LEAK: 1e-12}}]}
    entries = hc.model_file_entries(result)
    merged = {}
    for e in entries:
        assert e['class'] is None
        merged.update(e['hydraulic_parameters'])
    hp = hydraulic_params({'hydraulic_parameters': merged})
    assert hp.compensator_band_pa == 5e5 and hp.leakage_conductance_m3_per_s_pa == 2e-11
