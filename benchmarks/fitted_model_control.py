"""Must-show 4 of issue 5: FF from the thesis model vs FF from the fitted model, the fitted model as the machine.

The plant is built from the fitted-model file (`plant.fitted_model`: the mechanics effects found by
`clamp validate`, with the weight-proportional LSP friction rescaled to the mold mass, the frame stiffness
and contact parameters applied to the clamp contact). The controller runs once with the thesis reduced
model (eq. 4.3) as feed-forward and once with `controller.ff_model_file` = the same fitted model
(clamp_plant.model_file.FittedFeedforwardModel; dry friction leaves eq. 4.3's structure, so both runs use
ff_lookup=false: the FF model is evaluated every tick, identical for the thesis model to its lookup).

    .venv/bin/python benchmarks/fitted_model_control.py [--model reports/validation/split_A/fitted_model.json]
        [--molds 0 10000] [--actuator thesis|hydraulic|both] [--json]

Prints one row per (actuator, mold, FF): closing duration, RMS / max velocity error, limit violations.
"""
import argparse
import json
import math
import sys

from clamp_harness.loop import run_in_process
from clamp_harness.scenarios import RunOptions
from clamp_harness.summary import run_summary


PID_OFF = {'velocity_crossover_rad_s': 0.0, **{f'{seg}_{k}': 0.0 for seg in ('closing', 'mold_protection')
                                                 for k in ('kp', 'tau_i_s')}}


def closing_run(model_path, ff: str, mold_mass_kg: float = 0.0, actuator: str = 'thesis',
                max_duration_s: float = 8.0, pid: bool = True) -> dict:
    """One closing run with the fitted model as the machine; ff = 'thesis' or 'fitted'.

    pid=False switches the velocity PID off in the closing segments (FF alone drives the stroke to
    die-kiss): the tracking error is then the FF model's own, without the PID's reaction to the lagging
    velocity estimate."""
    ctrl = {'ff_lookup': False, **({} if pid else PID_OFF)}
    if ff == 'fitted':
        ctrl['ff_model_file'] = str(model_path)
    opts = RunOptions(mold_mass_kg=mold_mass_kg, actuator=actuator, max_duration_s=max_duration_s,
                      overrides={'plant': {'fitted_model': str(model_path)}, 'controller': ctrl})
    s = run_summary(run_in_process('closing', opts))
    return {'actuator': actuator, 'mold_mass_kg': mold_mass_kg, 'ff': ff, 'pid': 'on' if pid else 'off',
            'duration_s': s.get('duration_s'), 'rms_velocity_error_mps': s.get('rms_velocity_error_mps'),
            'max_velocity_error_mps': s.get('max_velocity_error_mps'),
            'limit_violations': len(s.get('limit_violations') or []), 'failure': s.get('failure')}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--model', default='reports/validation/split_A/fitted_model.json')
    ap.add_argument('--molds', type=float, nargs='*', default=[0.0, 10000.0])
    ap.add_argument('--actuator', choices=('thesis', 'hydraulic', 'both'), default='both')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    acts = ('thesis', 'hydraulic') if a.actuator == 'both' else (a.actuator,)
    rows = [closing_run(a.model, ff, m, act, pid=pid) for act in acts for pid in (True, False) for m in a.molds
            for ff in ('thesis', 'fitted') if pid or act == 'thesis']
    if a.json:
        print(json.dumps({'model': a.model, 'rows': rows}, indent=1))
        return 0
    print(f'fitted model: {a.model}  (closing scenario, plant = fitted model)')
    print(f'{"actuator":9s} {"PID":4s} {"mold kg":>8s} {"FF":7s} {"duration s":>10s} {"RMS v err m/s":>14s} '
          f'{"max v err":>10s} {"viol":>5s}  failure')
    for r in rows:
        d = r['duration_s']
        print(f'{r["actuator"]:9s} {r["pid"]:4s} {r["mold_mass_kg"]:8.0f} {r["ff"]:7s} '
              f'{(d if d is not None and math.isfinite(d) else float("nan")):10.3f} '
              f'{r["rms_velocity_error_mps"]:14.4f} {r["max_velocity_error_mps"]:10.4f} {r["limit_violations"]:5d}  '
              f'{r["failure"] or ""}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
