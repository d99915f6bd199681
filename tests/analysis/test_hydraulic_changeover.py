"""The hydraulic channel's differential changeover candidate (hydraulic_channel.HYDRAULIC_CANDIDATES): bounded at
0 (the instantaneous switch), found again from a recording made with a known time constant, and carried by the
fitted-model file into the plant's HydraulicParams."""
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

KEY = 'differential_changeover_time_constant_s'
TAU_TRUE = 0.05


@pytest.fixture(scope='module')
def setup():
    spec = MachineSpec.load()
    p = prepare(load_measurement(MEASUREMENTS / 'M02.csv', spec), spec)
    return spec, p


def test_candidate_is_declared_bounded_at_zero():
    (row,) = [r for r in hc.HYDRAULIC_CANDIDATES if r[2] == KEY]
    assert row[1] == 'differential_circuit_gain' and row[3] == 's' and row[4][0] == 0.0
    assert KEY in hc.PARAM_FIELDS
    assert hc.bounds_of(KEY)[0] == 0.0


def test_zero_time_constant_is_the_channel_without_it(setup):
    spec, p = setup
    f0 = hc.replay(p, spec)[0]
    f1 = hc.replay(p, spec, HydraulicParams(**{KEY: 0.0}))[0]
    assert np.array_equal(f0, f1)


def test_the_time_constant_is_found_again_from_a_recording_made_with_it(setup):
    """The force of M02's replay with tau = 50 ms as the 'measured' force: the channel's bounded 1-D fit (the
    search's step) returns 50 ms, and the SSE at the instantaneous switch is not the minimum."""
    from scipy import optimize
    spec, p = setup
    made = replace(p, force_n=p.smooth(hc.replay(p, spec, HydraulicParams(**{KEY: TAU_TRUE}))[0]))
    lo, hi = hc.bounds_of(KEY)
    res = optimize.minimize_scalar(lambda x: hc.channel_sse([made], spec, {KEY: float(x)})[0], bounds=(lo, hi),
                                   method='bounded', options={'xatol': 1e-4, 'maxiter': 30})
    assert res.x == pytest.approx(TAU_TRUE, rel=0.02)
    assert hc.channel_sse([made], spec, {KEY: 0.0})[0] > 100.0 * max(res.fun, 1.0)


def test_model_file_entry_carries_it_to_the_plant():
    result = {'effects': [{'name': 'differential_changeover', 'category': 'differential_circuit_gain',
                           'parameters': {KEY: 0.055}, 'stderr': {KEY: 0.002}}]}
    (entry,) = hc.model_file_entries(result)
    assert entry['hydraulic_parameters'] == {KEY: 0.055} and entry['class'] is None
    assert getattr(hydraulic_params({"hydraulic_parameters": entry["hydraulic_parameters"]}), KEY) == 0.055
