"""Wall time of `clamp validate` on five 6.5 s development recordings, per stage (issue 14, must-show 5).

Runs clamp_analysis.validate.run_validation (what `clamp validate` runs) on M01, M03, M05 (fit) with M02, M04
held out, `--repeat` times, and prints the wall time of every stage of the loop (the `[stage]` progress lines
of the run; `timing` of its summary, wall and CPU) with the load average before and after: the machine is shared, a figure
without the load says little. Writes reports/validation_speed/speed.json (staged, with `complete`).

    nice .venv/bin/python benchmarks/validate_speed.py [--data DIR] [--out reports/validation_speed] [--repeat 1]
"""
import argparse
import os
import sys
import time
from pathlib import Path

from clamp_analysis.validate import run_validation
from clamp_harness.outputs import write_json

FIT, HOLD = ['M01', 'M03', 'M05'], ['M02', 'M04']


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--data', default=str(Path(__file__).resolve().parents[1] / 'data' / 'measurements'))
    ap.add_argument('--out', default='reports/validation_speed')
    ap.add_argument('--repeat', type=int, default=1)
    a = ap.parse_args(argv)
    d = Path(a.data)
    runs = []
    complete = False
    try:
        for i in range(a.repeat):
            load0 = os.getloadavg()
            t0 = time.perf_counter()
            cpu0 = time.process_time()
            s = run_validation([d / f'{r}.csv' for r in FIT], [d / f'{r}.csv' for r in HOLD],
                               command='benchmarks/validate_speed.py')
            wall = time.perf_counter() - t0
            cpu = time.process_time() - cpu0
            load1 = os.getloadavg()
            runs.append({'wall_s': wall, 'cpu_s': cpu, 'stages_s': s['timing']['stages_s'],
                         'stages_cpu_s': s['timing'].get('stages_cpu_s'),
                         'loadavg_before': load0, 'loadavg_after': load1,
                         'holdout_mechanics_n': s['holdout']['rms_force_residual_after_n'],
                         'holdout_actuator_n': s['channels']['actuator'].get('holdout_after')})
            print(f'run {i + 1}: {wall:.1f} s wall, {cpu:.1f} s CPU; load average {load0[0]:.2f} before, '
                  f'{load1[0]:.2f} after', flush=True)
            cpu_st = s['timing'].get('stages_cpu_s', {})
            for k, v in s['timing']['stages_s'].items():
                print(f'  {k:45s} {v:7.2f} s wall, {cpu_st.get(k, float("nan")):7.2f} s CPU')
        complete = True
    except KeyboardInterrupt:
        print('interrupted: writing the runs finished so far', file=sys.stderr)
    out = {'fit': FIT, 'holdout': HOLD, 'samples_per_recording': 6539, 'cores': os.cpu_count(),
           'target_s': 60.0, 'runs': runs}
    path = write_json(Path(a.out) / 'speed.json', out, complete, force=True)
    print(f'written {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
