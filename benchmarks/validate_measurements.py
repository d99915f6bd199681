"""Run the validation loop on ../shared/measurements for two fit/holdout splits; write reports/validation/.

Per split: clamp_analysis.validate.run_validation (mechanics channel + the thesis-actuator channel), then
the hydraulic actuator channel (clamp_analysis.hydraulic_channel.search: the plant's HydraulicActuator
replayed on the measured motion and valve command, hydraulic parameters selected on the held-out error);
its effects are appended to the split's fitted_model.json (actuator 'hydraulic') and summary.json.

    .venv/bin/python benchmarks/validate_measurements.py [--data DIR] [--out reports/validation]
"""
import argparse
import json
import sys
from pathlib import Path

from clamp_analysis import hydraulic_channel
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import prepare
from clamp_analysis.validate import run_validation
from clamp_plant.model_file import save_fitted_model
from clamp_plant.spec import MachineSpec, default_spec_path


def hydraulic_stage(fit, hold, report_dir, log):
    """Hydraulic actuator channel for one split; appends to the split's fitted model and summary."""
    spec = MachineSpec.load()
    prep = lambda p: prepare(load_measurement(p, spec), spec)
    res = hydraulic_channel.search([prep(p) for p in fit], [prep(p) for p in hold], spec, log=log)
    model = json.loads((report_dir / 'fitted_model.json').read_text())
    effects = model['effects'] + hydraulic_channel.model_file_entries(res)
    prov = dict(model['provenance'])
    prov['hydraulic_channel'] = 'clamp_analysis.hydraulic_channel.search (benchmarks/validate_measurements.py)'
    save_fitted_model(report_dir / 'fitted_model.json', default_spec_path(), effects, prov)
    summ = json.loads((report_dir / 'summary.json').read_text())
    summ['channels']['actuator_hydraulic'] = {
        'unit': 'N', 'before': res['baseline']['fit_rms_n'], 'after': res['final']['fit_rms_n'],
        'holdout_before': res['baseline']['holdout_rms_n'], 'holdout_after': res['final']['holdout_rms_n'],
        'note': 'before = untuned HydraulicActuator replay; the thesis-actuator channel is channels.actuator'}
    summ['hydraulic_effects'] = res['effects']
    (report_dir / 'summary.json').write_text(json.dumps(summ, indent=2))
    return res

SPLITS = {'A': (['M01', 'M03', 'M05'], ['M02', 'M04']), 'B': (['M02', 'M04'], ['M01', 'M03', 'M05'])}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--data', default='/work/shared/measurements')
    ap.add_argument('--out', default='reports/validation')
    a = ap.parse_args(argv)
    out = {}
    for name, (fit, hold) in SPLITS.items():
        d = Path(a.data)
        cmd = f'benchmarks/validate_measurements.py split {name}: fit {fit} holdout {hold}'
        s = run_validation([d / f'{r}.csv' for r in fit], [d / f'{r}.csv' for r in hold],
                           report_dir=Path(a.out) / f'split_{name}', command=cmd)
        hyd = hydraulic_stage([d / f'{r}.csv' for r in fit], [d / f'{r}.csv' for r in hold],
                              Path(a.out) / f'split_{name}', lambda m: print(m, file=sys.stderr, flush=True))
        h = s['holdout']
        out[name] = {'fit': fit, 'holdout': hold, 'holdout_mechanics_rms_before_n': h['rms_force_residual_before_n'],
                     'holdout_mechanics_rms_after_n': h['rms_force_residual_after_n'],
                     'reduction_percent': 100.0 * (1 - h['rms_force_residual_after_n'] / h['rms_force_residual_before_n']),
                     'holdout_channels': s['holdout_channels'],
                     'hydraulic_actuator_channel': {'fit': [hyd['baseline']['fit_rms_n'], hyd['final']['fit_rms_n']],
                                                    'holdout': [hyd['baseline']['holdout_rms_n'],
                                                                hyd['final']['holdout_rms_n']],
                                                    'effects': [{k: e[k] for k in ('name', 'category', 'parameters',
                                                                                    'ci95')} for e in hyd['effects']]},
                     'effects': [{k: e.get(k) for k in ('name', 'category', 'channel', 'parameters', 'ci95')}
                                 for e in s['effects_added']]}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / 'summary.json').write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    sys.exit(main())
