"""An imported measurement drives the plant node: `clamp import` then `clamp play --into plant` (issue 3).

The measurement bag carries the measured machine's settings as the plant's parameters, so the replayed valve
command drives a plant set up like the measured machine (hydraulic actuator, mold mass, clamp setting, start
position). Open loop, the model's motion follows the measurement at first and drifts later (a closed-loop
command replayed into a model that lacks the machine's undeclared effects), so only the first part is held to
the measurement here.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from clamp_harness import bags
from clamp_harness.measurement_bag import import_measurement
from clamp_harness.play import play
from project_data import MEASUREMENTS

N_ROWS = 800                   # 0.8 s of closing: the open-loop replay stays inside the assembled range


def _first_rows(tmp_path: Path, recording: str, n: int) -> Path:
    """The first n rows of a measurement, with its sidecar's sample count and duration to match."""
    lines = (MEASUREMENTS / f'{recording}.csv').read_text().splitlines()
    csv = tmp_path / f'{recording}_head.csv'
    csv.write_text('\n'.join(lines[:n + 1]) + '\n')
    sidecar = json.loads((MEASUREMENTS / f'{recording}.json').read_text())
    sidecar.update(file=csv.name, n_samples=n, duration_s=(n - 1) / sidecar['sample_rate_hz'])
    csv.with_suffix('.json').write_text(json.dumps(sidecar))
    return csv


def test_measured_valve_command_drives_a_plant_set_up_like_the_measured_machine(tmp_path, quiet_log):
    csv = _first_rows(tmp_path, 'M01', N_ROWS)
    measured = tmp_path / 'measured'
    import_measurement(csv, measured)
    values = bags.run_config(measured)['run']['values']['plant']
    q_measured = bags.topic_table(measured, ['/plant/analog'])['/plant/analog']['columns']['crosshead_position_m']
    assert values == {'actuator': 'hydraulic', 'mold_mass_kg': 0.0, 'clamp_percent': 100.0,
                      'initial_position_m': float(q_measured[0])}

    out = play(measured, ['/io/valve'], tmp_path / 'replayed', 'plant', log=quiet_log)
    assert out['ticks'] == N_ROWS
    assert out['counts']['/plant/analog'] == N_ROWS + 1 and out['counts']['/io/valve'] == N_ROWS
    replayed = bags.topic_table(tmp_path / 'replayed', ['/plant/analog'])['/plant/analog']
    ticks = np.asarray(replayed['ticks'])
    q_replayed = np.asarray(replayed['columns']['crosshead_position_m'])
    by_tick = dict(zip(ticks.astype(int), q_replayed))
    q_model = np.array([by_tick[k] for k in range(N_ROWS)])
    error = np.abs(q_model - np.asarray(q_measured[:N_ROWS]))
    assert error[:250].max() < 5e-3, error[:250].max()           # the first quarter second: within 5 mm
    assert q_model[-1] < q_model[0] - 0.3                          # and it closes as the machine did


FITTED = Path(__file__).resolve().parents[2] / 'reports' / 'validation' / 'split_B' / 'fitted_model.json'   # M02 M04


def test_a_fitted_model_replays_a_held_out_measurement_closer_than_the_thesis_model(tmp_path, quiet_log):
    """`clamp play --fitted-model`: the plant node runs the model `clamp validate` fitted on M02 and M04; driven
    by M03's measured valve command for 2 s, it stays much closer to M03's motion than the thesis model."""
    n = 2000
    measured = tmp_path / 'measured'
    import_measurement(_first_rows(tmp_path, 'M03', n), measured)
    q_measured = np.asarray(
        bags.topic_table(measured, ['/plant/analog'])['/plant/analog']['columns']['crosshead_position_m'])
    rms = {}
    for label, model in (('thesis', None), ('fitted', FITTED)):
        out = play(measured, ['/io/valve'], tmp_path / label, 'plant', log=quiet_log, fitted_model=model)
        assert out['ticks'] == n
        table = bags.topic_table(tmp_path / label, ['/plant/analog'])['/plant/analog']
        by_tick = dict(zip(np.asarray(table['ticks']).astype(int), table['columns']['crosshead_position_m']))
        error = np.array([by_tick[k] for k in range(n)]) - q_measured[:n]
        rms[label] = float(np.sqrt(np.mean(error ** 2)))
    assert bags.run_config(tmp_path / 'fitted')['run']['fitted_model'] == str(FITTED)
    assert rms['fitted'] < 0.3 * rms['thesis'], rms
    assert rms['fitted'] < 0.01, rms

