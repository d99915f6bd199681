"""Run the validation loop on ../shared/measurements for two fit/holdout splits; write reports/validation/.

Per split: clamp_analysis.validate.run_validation, what `clamp validate` runs (mechanics channel, the
thesis-actuator channel, then the hydraulic actuator channel: the plant's HydraulicActuator replayed on the
measured motion and valve command, its parameters selected on the held-out error).

    .venv/bin/python benchmarks/validate_measurements.py [--data DIR] [--out reports/validation]
"""
import argparse
import json
import sys
from pathlib import Path

from clamp_analysis.validate import run_validation


SPLITS = {'A': (['M01', 'M03', 'M05'], ['M02', 'M04']), 'B': (['M02', 'M04'], ['M01', 'M03', 'M05'])}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--data', default=str(Path(__file__).resolve().parents[1] / 'data' / 'measurements'))
    ap.add_argument('--out', default='reports/validation')
    a = ap.parse_args(argv)
    out = {}
    for name, (fit, hold) in SPLITS.items():
        d = Path(a.data)
        cmd = f'benchmarks/validate_measurements.py split {name}: fit {fit} holdout {hold}'
        s = run_validation([d / f'{r}.csv' for r in fit], [d / f'{r}.csv' for r in hold],
                           report_dir=Path(a.out) / f'split_{name}', command=cmd)
        h = s['holdout']
        out[name] = {'fit': fit, 'holdout': hold, 'holdout_mechanics_rms_before_n': h['rms_force_residual_before_n'],
                     'holdout_mechanics_rms_after_n': h['rms_force_residual_after_n'],
                     'reduction_percent': 100.0 * (1 - h['rms_force_residual_after_n'] / h['rms_force_residual_before_n']),
                     'holdout_channels': s['holdout_channels'],
                     'actuator_channel': s['channels']['actuator'],
                     'hydraulic_effects': [{k: e.get(k) for k in ('name', 'category', 'parameters', 'ci95')}
                                           for e in s.get('hydraulic_effects', [])],
                     'effects': [{k: e.get(k) for k in ('name', 'category', 'channel', 'parameters', 'ci95')}
                                 for e in s['effects_added']]}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / 'summary.json').write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    sys.exit(main())
