"""Issue 13 must-show 5, small: the chain records -> fits -> tunes -> deploys on the stand-in machine of
standin_plant.py (not the twin; attached through the plant interface only).

The full run is benchmarks/standin_deploy.py (every mold, the project margins, online C2C; reports/standin/).
Here, to stay well under 90 s: closing-only recordings at 0 t / 100 % and 10 t / 60 %, `clamp validate` on them,
`clamp tune closing --margins thesis` (the margins of the cycle itself: no band-corner runs) at 0 t, then the
written params file loaded on the stand-in (closing, 0 t), judged by its safety checks and by the twin-to-machine
gap of the closing duration. Beside it: the stand-in meets the plant interface and lies beyond the Monte-Carlo
band, its seal leak acts, and its spool play (the effect outside the candidate library) acts."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import standin_plant as sp

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'benchmarks'))
import standin_deploy as sd        # noqa: E402  the benchmark's stages (one copy of the recording writer, judge)

CLAMP = str(Path(sys.executable).parent / 'clamp')


def test_the_standin_meets_the_interface_and_lies_beyond_the_monte_carlo_band(tmp_path):
    from clamp_harness.tune import HydraulicVariation, RobustBand
    from clamp_plant.interface import SteppedPlant, check_plant
    from clamp_plant.plant import Plant
    plant = sp.StandinMachine(tmp_path).plant(5000.0)
    check_plant(plant, 1e-3)
    assert isinstance(plant, SteppedPlant) and not isinstance(plant, Plant)
    d, hv, band = sp.NOMINAL, HydraulicVariation(), RobustBand()
    assert d.friction - 1.0 > band.friction_fraction
    assert d.mass - 1.0 > band.mass_fraction
    assert 1.0 - d.valve_flow > hv.valve_flow_fraction
    assert d.spool_lag - 1.0 > hv.spool_lag_fraction
    assert d.bulk_modulus - 1.0 < hv.bulk_modulus_range[0]
    # the leak acts: with the valve centred (every edge closed) oil passes B -> A through the seal and the crosshead
    # creeps towards closing; the same machine without the leak stays where it is
    q0 = plant.output.crosshead_position_m
    for _ in range(1000):
        plant.step(0.0, False)
    assert plant.leak_volume_m3 < 0.0
    assert q0 - plant.output.crosshead_position_m > 2e-4
    leak_free = sp.StandinMachine(tmp_path, sp.NONE).plant(5000.0)
    for _ in range(1000):
        leak_free.step(0.0, False)
    assert leak_free.leak_volume_m3 == 0.0
    assert abs(q0 - leak_free.output.crosshead_position_m) < 1e-6


def test_the_standins_spool_play_acts(tmp_path):
    """The spool hysteresis: above the knee (1 V) the spool trails a reversing command by the play b (3 % of the
    full opening, 0.3 V); back at 0 V it is centred (spring-centred); without the play it follows at once."""
    import dataclasses
    machine = sp.StandinMachine(tmp_path)
    plant = machine.plant(5000.0)
    b_v = sp.NOMINAL.spool_play * plant.full_opening_v
    assert b_v == pytest.approx(0.3) and sp.NOMINAL.play_knee_v == 1.0

    def hold(p, u, n=200):                     # 200 ms: 16 spool time constants (the stand-in's 12 ms)
        for _ in range(n):
            p.step(u, False)
        return p.spool_opening
    u_full = plant.full_opening_v
    x_up = hold(plant, 3.0)
    assert x_up == pytest.approx((3.0 - b_v / 2) / u_full, abs=1e-5)     # trailing the rising command by b/2
    assert hold(plant, 3.0 - 0.8 * b_v) == pytest.approx(x_up, abs=1e-5)  # reversed by less than b: no motion
    assert hold(plant, 3.0 - b_v - 0.2) == pytest.approx(x_up - 0.2 / u_full, abs=1e-5)   # beyond b: follows
    assert hold(plant, 3.0 - b_v) == pytest.approx(x_up - 0.2 / u_full, abs=1e-5)  # reversed upwards inside b
    assert hold(plant, 0.0) == pytest.approx(0.0, abs=1e-5)                # at 0 V: centred
    x_dn = hold(plant, -2.0)
    assert x_dn == pytest.approx((-2.0 + b_v / 2) / u_full, abs=1e-5)    # the same play on the other side
    assert hold(plant, -2.0 + 0.8 * b_v) == pytest.approx(x_dn, abs=1e-5)
    no_play = sp.StandinMachine(tmp_path, dataclasses.replace(sp.NOMINAL, spool_play=0.0)).plant(5000.0)
    assert hold(no_play, 3.0) == pytest.approx(3.0 / u_full, abs=1e-5)
    assert hold(no_play, 3.0 - 0.8 * b_v) == pytest.approx((3.0 - 0.8 * b_v) / u_full, abs=1e-5)


def _clamp(*args, cwd):
    return subprocess.run([CLAMP, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_small_chain_record_fit_tune_deploy_on_the_standin(tmp_path):
    from clamp_analysis.measurement import load_measurement
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions, node_values
    from clamp_harness.tune import measure
    # 1. record with the sidecar stock controller (closing: close, clamp, hold), measurement format
    conditions = (('S01', 0.0, 100.0), ('S05', 10000.0, 60.0))
    rec = sd.stage_record(tmp_path, conditions, scenario='closing')
    for rid, mold, clamp in conditions:
        meas = load_measurement(tmp_path / 'recordings' / f'{rid}.csv')        # the project's loader accepts it
        assert meas.mold_mass_kg == mold and meas.clamp_percent == clamp
        assert meas.n_samples == rec['recordings'][rid]['rows'] > 2500
        assert meas.sidecar['machine_id'] == sp.MACHINE_ID
    # 2. fit a twin with clamp validate, as a user would
    val = tmp_path / 'val'
    p = _clamp('validate', *[str(tmp_path / 'recordings' / f'{r}.csv') for r, _, _ in conditions],
               '--report', str(val), cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-1500:]
    model = json.loads((val / 'fitted_model.json').read_text())
    assert model['effects'], 'clamp validate wrote a model without effects'
    # The stand-in's spool play has no candidate (nothing in the library has memory in the command path): the fit
    # cannot be judged parameter by parameter against the truth (reports/standin: the play moves the fitted valve
    # flow and oil compliance). What the twin is worth is judged where it is used: step 4, its closing duration at
    # the deployed points against the stand-in's (the leak, now a library effect, is judged in the report).
    # 3. tune on the twin and write the params file
    out = tmp_path / 'closing.yaml'
    p = _clamp('tune', 'closing', '--actuator', 'hydraulic', '--fitted-model', str(val / 'fitted_model.json'),
               '--mold-mass', '0', '--cycles', '3', '--margins', 'thesis', '--write-params', str(out), cwd=tmp_path)
    assert p.returncode in (0, 1) and out.exists(), p.stderr[-1500:] + p.stdout[-500:]
    prov = yaml.safe_load(out.read_text())['tuning_provenance']['ros__parameters']
    assert prov['margin_definition'] == 'thesis' and prov['deployed_cycle'] >= 1
    # 4. load the written file on the stand-in: the loader's checks pass, its points are the ones run
    opts = RunOptions(params_file=str(out))
    values = node_values('closing', opts)
    assert values['controller']['actuator'] == values['plant']['actuator'] == 'hydraulic'
    for k, v in prov['decel_points_m'].items():
        assert values['reference'][k] == pytest.approx(v, abs=1e-12)
    machine = sp.StandinMachine(tmp_path / 'machine')
    result = run_in_process('closing', opts, plant=machine.plant(0.0, 100.0))
    s = measure(result, None)
    j = sd.judge(s, 100.0)
    assert result.failure is None
    assert s['limit_violations'] == []
    assert j['checks'] == {'no_violation': True, 'zones': True, 'lock': True, 'force': True, 'peak': True}, j
    assert math.isfinite(s['duration_s'])
    assert np.isfinite(j['lock_mm'])
    # the twin-to-machine gap: the fitted twin's closing duration at these points (the tuned file's nominal run)
    # within 3 % of the stand-in's (must-show 1's criterion for the replica's durations on a twin)
    twin_s = prov.get('nominal_duration_s', prov['tuned_cycle_duration_s'])
    assert abs(s['duration_s'] / twin_s - 1.0) < 0.03, (s['duration_s'], twin_s)
