"""The generator, driven by M01's measured position, against M01's recorded reference velocity."""
import csv
import json

import numpy as np
import pytest

from clamp_reference.params import from_sidecar_profile
from clamp_reference.profile import ProfileGenerator, ProfileParams
from project_data import MEASUREMENTS


def _load(rec):
    with open(MEASUREMENTS / f'{rec}.csv') as fh:
        rows = list(csv.DictReader(fh))
    sidecar = json.loads((MEASUREMENTS / f'{rec}.json').read_text())
    col = {name: np.array([float(r[name]) for r in rows])
           for name in ('t_s', 'crosshead_position_m', 'reference_velocity_mps', 'differential_on')}
    col['phase'] = np.array([r['phase'] for r in rows])
    return col, sidecar


def test_m01_reference_velocity_is_reproduced(limits):
    rec, sidecar = _load('M01')
    params = ProfileParams.from_values(from_sidecar_profile(sidecar['profile']), limits)
    gen = ProfileGenerator(params, 'cycle')
    q = rec['crosshead_position_m']
    # row k holds M_k; R_k = ref(M_{k-1}, t_k) (sidecar io_timing; DESIGN tick schedule)
    refs = [gen.step(t, q[k - 1] if k > 0 else q[0]) for k, t in enumerate(rec['t_s'])]
    v = np.array([r.v_ref_mps for r in refs])
    phase = np.array([r.phase for r in refs])
    diff = np.array([r.differential_on for r in refs])
    v_meas = rec['reference_velocity_mps']
    rms = {}
    for name in ('closing', 'clamping', 'hold', 'easing', 'opening'):
        m = rec['phase'] == name
        rms[name] = float(np.sqrt(np.mean((v[m] - v_meas[m]) ** 2)))
    rms['all'] = float(np.sqrt(np.mean((v - v_meas) ** 2)))
    print('\nM01 RMS(v_ref - recorded) per recorded phase [m/s]:',
          {k: float(f'{x:.3g}') for k, x in rms.items()})
    # closing: the CSV carries 6 decimals, so a faithful generator differs by rounding only
    assert rms['closing'] < 1e-5
    assert np.max(np.abs(v - v_meas)[rec['phase'] == 'closing']) < 2e-6
    assert np.all(phase[rec['phase'] == 'closing'] == 'closing')
    assert np.all(diff == (rec['differential_on'] == 1))
    assert rms['opening'] < 1e-5
    # hold starts ~10 ms earlier than in the recording (see the report): small differences there
    assert rms['clamping'] < 0.01 and rms['hold'] < 0.01 and rms['easing'] < 0.02
    assert rms['all'] < 0.01
