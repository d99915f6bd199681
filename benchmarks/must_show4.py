"""Issue 14, must-show 4: every held-out recording of both splits replayed open loop through the fitted plant and
the thesis plant; position RMS error and chamber pressure (p_A, p_B) RMS error, thesis vs fitted.

For each split S (reports/validation_current/split_S: its fitted_model.json and the held-out recordings its
summary.json names) and each held-out recording, the recording's valve command as the valve saw it (V_k = U_{k-d},
the sidecar's output delay d, the differential command likewise: clamp_analysis.measurement.measurement_topics,
the /io/valve of `clamp import`) drives the plant alone, tick by tick, from the measured start position, with the
recording's mold mass and clamp setting (clamp_harness.measurement_bag.measured_plant_values). Three plants:

* thesis: the thesis model, mechanics and the thesis's force-source actuator (F = gain * valve, Fig 2-15 /
  Table 2-2; clamp_plant.actuators.ThesisActuator). It has no chamber pressures, so it gives the
  position only;
* untuned hydraulic: the thesis mechanics with the project's HydraulicActuator at its defaults (the pressure
  reference of the thesis side: the thesis's actuator has no chambers);
* fitted: the split's fitted-model file (`clamp validate`), on the hydraulic actuator with its fitted parameters.

This is the same plant the plant node runs under `clamp play --into plant` (build_plant of the node's parameters,
one `Plant.step(V_k, differential_k)` per tick; benchmarks/measurement_replay.py is that ROS route); in process here
so that the 5 x 3 replays take seconds. A plant that leaves its range (clamp_plant.errors.PlantError) stops there; its
figures are over the ticks it ran, and over the ticks every plant ran (the common span) so that they compare.

    .venv/bin/python benchmarks/must_show4.py [--reports reports/validation_current] [--out DIR]

Writes must_show4.json (with `complete`), must_show4.md and must_show4.png into --out (default --reports).
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from clamp_analysis.measurement import load_measurement
from clamp_harness.measurement_bag import measured_plant_values
from clamp_harness.outputs import write_json
from clamp_plant.build import build_plant
from clamp_plant.errors import PlantError

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENTS = ROOT / 'data' / 'measurements'        # the shipped development recordings
FIRST_S = 1.0
PLANTS = ('thesis', 'untuned hydraulic', 'fitted')
BAR = 1e5


def valve_inputs(meas):
    """(V_k, differential_k) as the valve saw them: the command of row k - d (d = the sidecar's output delay)."""
    d = max(int(meas.output_delay_periods), 0)
    u = np.asarray(meas.valve_command_v, dtype=float)
    dif = np.asarray(meas.differential_on, dtype=float)
    if d:
        u = np.concatenate([np.zeros(d), u[:-d]])
        dif = np.concatenate([np.zeros(d), dif[:-d]])
    return u, dif > 0.5


def plant_values(meas, plant: str, model: Path) -> dict:
    v = measured_plant_values(meas)
    v['actuator'] = 'thesis' if plant == 'thesis' else 'hydraulic'
    if plant == 'fitted':
        v['fitted_model'] = str(model)
    return v


def replay(meas, values) -> dict:
    """Outputs y(t_k) of the plant driven by the recorded valve, k = 0 .. the last tick it ran."""
    plant = build_plant(values)
    u, dif = valve_inputs(meas)
    n = u.size
    q, pa, pb = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    o = plant.output
    q[0], pa[0], pb[0] = o.crosshead_position_m, o.p_a_pa, o.p_b_pa
    stopped = None
    ran = 1
    for k in range(n - 1):
        try:
            o = plant.step(float(u[k]), bool(dif[k]))
        except PlantError as exc:
            stopped = f'tick {k}: {str(exc).splitlines()[0]}'
            break
        q[k + 1], pa[k + 1], pb[k + 1] = o.crosshead_position_m, o.p_a_pa, o.p_b_pa
        ran = k + 2
    return {'ticks': ran, 'stopped': stopped, 'q': q[:ran], 'pa': pa[:ran], 'pb': pb[:ran],
            'hydraulic': values['actuator'] == 'hydraulic'}


def rms(x):
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else None


def figures(meas, r, span: int, span_p: int) -> dict:
    """RMS errors against the measurement over the ticks the replay ran, the common span (position: the ticks all
    plants ran; pressures: the ticks both hydraulic plants ran) and the first second."""
    n = r['ticks']
    q_m = np.asarray(meas.crosshead_position_m)
    out = {'ticks': n, 'of': int(meas.n_samples), 'stopped': r['stopped']}
    first = min(n, int(FIRST_S * meas.sample_rate_hz))
    for tag, m, mp in (('', n, n), ('_common', span, span_p), ('_first_s', first, first)):
        out[f'q_rms_mm{tag}'] = rms((r['q'][:m] - q_m[:m]) * 1e3)
        if r['hydraulic']:
            out[f'p_a_rms_bar{tag}'] = rms((r['pa'][:mp] - meas.p_a_pa[:mp]) / BAR)
            out[f'p_b_rms_bar{tag}'] = rms((r['pb'][:mp] - meas.p_b_pa[:mp]) / BAR)
    out['q_max_mm'] = float(np.max(np.abs(r['q'] - q_m[:n])) * 1e3)
    return out


def fmt(x, nd=1):
    return '-' if x is None else f'{x:.{nd}f}'


def write_markdown(path, data):
    L = ['# Issue 14 must-show 4: open-loop replay of every held-out recording, thesis vs fitted', '',
         f"Generated by `{data['command']}` on {data['date']} ({'complete' if data['complete'] else 'INCOMPLETE'}; "
         f"load average {', '.join(f'{x:.1f}' for x in data['load_average'])} at the start, 2-core host; "
         f"{data['wall_s']:.0f} s). Fitted models: `{data['reports']}/split_S/fitted_model.json` (split A fitted on "
         'M01, M03, M05, holds out M02, M04; split B fitted on M02, M04, holds out M01, M03, M05).', '',
         'The recorded valve command as the valve saw it (V_k = U_{k-1}, the differential command likewise) drives '
         'the plant alone, open loop, from the measured start position, with the recording\'s mold mass and clamp '
         'setting (the plant `clamp play --into plant` runs, in process). **thesis**: the thesis model with its '
         'force-source actuator. It has no chamber pressures, so **the pressure reference of the thesis side is the '
         'untuned hydraulic model** (the thesis mechanics with the HydraulicActuator at its defaults), listed '
         'beside it. **fitted**: the split\'s fitted-model file on the hydraulic actuator. A plant that leaves its '
         'range stops there; "all ticks" is over the ticks that plant ran, "common" over the ticks all three ran '
         '(position) or both hydraulic plants ran (pressures): the figures that compare; "1st s" over the first '
         'second.', '',
         '## Position |q_model - q_measured| RMS [mm]', '',
         '| split | recording | plant | ticks run | all ticks | common | 1st s | max |', '|---|---|---|---|---|---|---|---|']
    for row in data['rows']:
        for pl in PLANTS:
            f = row['plants'][pl]
            run = f"{f['ticks']} of {f['of']}" + (f" (stopped: {f['stopped']})" if f['stopped'] else '')
            L.append(f"| {row['split']} | {row['recording']} | {pl} | {run} | {fmt(f['q_rms_mm'])} | "
                     f"{fmt(f['q_rms_mm_common'])} | {fmt(f['q_rms_mm_first_s'])} | {fmt(f['q_max_mm'])} |")
    L += ['', '## Chamber pressures, RMS error [bar], p_A / p_B', '',
          'thesis: none (force-source actuator); untuned hydraulic is the thesis side\'s pressure reference.', '',
          '| split | recording | plant | all ticks | common | 1st s |', '|---|---|---|---|---|---|']
    for row in data['rows']:
        for pl in PLANTS[1:]:
            f = row['plants'][pl]
            pair = lambda t: f"{fmt(f['p_a_rms_bar' + t], 2)} / {fmt(f['p_b_rms_bar' + t], 2)}"
            L.append(f"| {row['split']} | {row['recording']} | {pl} | {pair('')} | {pair('_common')} | "
                     f"{pair('_first_s')} |")
    s = data['summary']
    L += ['', '## Over all held-out recordings of both splits (pooled RMS)', '',
          '| plant | position [mm]: all ticks | common | p_A [bar]: all ticks | common | p_B [bar]: all ticks | common |',
          '|---|---|---|---|---|---|---|']
    for pl in PLANTS:
        g = lambda k, nd: fmt(s[pl].get(k), nd)
        L.append(f"| {pl} | {g('q_rms_mm', 1)} | {g('q_rms_mm_common', 1)} | {g('p_a_rms_bar', 2)} | "
                 f"{g('p_a_rms_bar_common', 2)} | {g('p_b_rms_bar', 2)} | {g('p_b_rms_bar_common', 2)} |")
    L += ['', '![replay](must_show4.png)', '']
    Path(path).write_text('\n'.join(L))


def plot(path, data, series):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = data['rows']
    fig, axes = plt.subplots(len(rows), 3, figsize=(14, 2.6 * len(rows)), squeeze=False)
    styles = {'thesis': ('C3', '--'), 'untuned hydraulic': ('C1', ':'), 'fitted': ('C0', '-')}
    for i, row in enumerate(rows):
        key = (row['split'], row['recording'])
        meas, reps = series[key]
        t = np.arange(meas.n_samples) / meas.sample_rate_hz
        axq, axa, axb = axes[i]
        axq.plot(t, meas.crosshead_position_m, 'k', lw=1.2, label='measured')
        axa.plot(t, meas.p_a_pa / BAR, 'k', lw=1.0, label='measured')
        axb.plot(t, meas.p_b_pa / BAR, 'k', lw=1.0, label='measured')
        for pl in PLANTS:
            r, f = reps[pl], row['plants'][pl]
            c, ls = styles[pl]
            tt = t[:r['ticks']]
            axq.plot(tt, r['q'], color=c, ls=ls, lw=1.0, label=f"{pl} ({fmt(f['q_rms_mm'])} mm)")
            if r['hydraulic']:
                axa.plot(tt, r['pa'] / BAR, color=c, ls=ls, lw=0.9, label=f"{pl} ({fmt(f['p_a_rms_bar'], 2)} bar)")
                axb.plot(tt, r['pb'] / BAR, color=c, ls=ls, lw=0.9, label=f"{pl} ({fmt(f['p_b_rms_bar'], 2)} bar)")
        axq.set_ylabel(f"{row['recording']} (split {row['split']})\nq [m]")
        axa.set_ylabel('p_A [bar]')
        axb.set_ylabel('p_B [bar]')
        for ax in (axq, axa, axb):
            ax.legend(fontsize=6, loc='best')
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t [s]')
    fig.suptitle('Open-loop replay of the held-out recordings: measured, thesis (no chambers), untuned hydraulic, fitted')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--reports', type=Path, default=Path('reports/validation_current'))
    ap.add_argument('--out', type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out or a.reports
    t0 = time.perf_counter()
    load = os.getloadavg()
    splits = []
    for name in ('A', 'B'):
        d = a.reports / f'split_{name}'
        try:
            s = json.loads((d / 'summary.json').read_text())
        except (OSError, json.JSONDecodeError) as exc:
            print(f'must_show4: error: {d / "summary.json"}: {exc}', file=sys.stderr)
            return 2
        model = (d / 'fitted_model.json').resolve()
        if not model.is_file():
            print(f'must_show4: error: {model} missing', file=sys.stderr)
            return 2
        splits.append((name, model, s['holdout_recordings']))
    argv_s = ' '.join(argv if argv is not None else sys.argv[1:])
    data = {'command': ('.venv/bin/python benchmarks/must_show4.py ' + argv_s).strip(),
            'date': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'load_average': list(load),
            'reports': str(a.reports), 'rows': [], 'complete': False}
    series = {}
    complete = False
    try:
        for name, model, held in splits:
            for rec in held:
                meas = load_measurement(MEASUREMENTS / f'{rec}.csv')
                reps = {}
                for pl in PLANTS:
                    print(f'must_show4: split {name} {rec} {pl} ...', file=sys.stderr, flush=True)
                    reps[pl] = replay(meas, plant_values(meas, pl, model))
                span = min(r['ticks'] for r in reps.values())
                span_p = min(r['ticks'] for r in reps.values() if r['hydraulic'])
                row = {'split': name, 'recording': rec, 'model': str(model), 'common_ticks': span,
                       'common_ticks_pressures': span_p,
                       'plants': {pl: figures(meas, r, span, span_p) for pl, r in reps.items()}}
                data['rows'].append(row)
                series[(name, rec)] = (meas, reps)
                print(f"split {name} {rec}: " + '; '.join(
                    f"{pl} q {fmt(f['q_rms_mm'])} mm ({f['ticks']} ticks)"
                    + (f", p_A/p_B {fmt(f['p_a_rms_bar'], 2)}/{fmt(f['p_b_rms_bar'], 2)} bar" if 'p_a_rms_bar' in f else '')
                    for pl, f in row['plants'].items()), flush=True)
        complete = True
    except KeyboardInterrupt:
        print('must_show4: interrupted, writing the recordings finished', file=sys.stderr)
    summary = {}                      # pooled over the held-out recordings of both splits
    for pl in PLANTS:
        summary[pl] = {}
        for tag in ('', '_common'):
            e = {'q': [], 'pa': [], 'pb': []}
            for row in data['rows']:
                meas, reps = series[(row['split'], row['recording'])]
                r = reps[pl]
                m = r['ticks'] if not tag else row['common_ticks']
                mp = r['ticks'] if not tag else row['common_ticks_pressures']
                e['q'].append((r['q'][:m] - meas.crosshead_position_m[:m]) * 1e3)
                if r['hydraulic']:
                    e['pa'].append((r['pa'][:mp] - meas.p_a_pa[:mp]) / BAR)
                    e['pb'].append((r['pb'][:mp] - meas.p_b_pa[:mp]) / BAR)
            summary[pl][f'q_rms_mm{tag}'] = rms(np.concatenate(e['q'])) if e['q'] else None
            if e['pa']:
                summary[pl][f'p_a_rms_bar{tag}'] = rms(np.concatenate(e['pa']))
                summary[pl][f'p_b_rms_bar{tag}'] = rms(np.concatenate(e['pb']))
    data.update(summary=summary, complete=complete, wall_s=time.perf_counter() - t0)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / 'must_show4.json', data, complete, force=True)
    write_markdown(out / 'must_show4.md', data)
    if data['rows']:
        plot(out / 'must_show4.png', data, series)
    print(json.dumps(summary, indent=1))
    return 0 if complete else 1


if __name__ == '__main__':
    sys.exit(main())
