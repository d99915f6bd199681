#!/usr/bin/env python3
"""Where the stock replica's former closed-loop misses came from (M02's position RMS, M02's and M03's speeds at
0.41 m, M03's at 0.27 m): twin or replica, with evidence. The twins are stock_closed_loop.MODEL_A / MODEL_B (the
validate fits with the changeover and supply droop refitted on the pressures, benchmarks/twin_pressure_refit.py,
where the misses were closed).

    .venv/bin/python benchmarks/stock_closed_loop_misses.py [--out reports/stock_replica/closed_loop]

For M02 and M03, each on the twin it is judged on (benchmarks/stock_closed_loop.py: split A's for M02, split B's
for M03) and on the other split's twin (fitted on that recording itself), three runs against the recording:

* ``closed``: the replica in closed loop on the twin, hold trigger margin fitted on the twin's split (the reported
  run of stock_closed_loop.py);
* ``open``: the twin driven open loop by the recorded valve command and differential (row k applied from tick
  k+1): the plant alone, at the machine's own command;
* the replica fed the recorded samples (stock.replay) is in benchmarks/stock_replica.py (0.011 V RMS worst phase).

Speeds as stock_closed_loop.py measures them (slope of a line through the ADC positions +-10 ms). Writes
misses.md (tables) and misses.png (speed over position, position error over time) to --out.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_closed_loop import (DEFAULT_OUT, FITTED_ON_A, MEASUREMENTS, MODEL_A, MODEL_B, ROOT, TARGETS,  # noqa: E402
                               lock_lead_fits, run_twin)
from stock_closed_loop_diagnosis import open_loop, plant_values, speed  # noqa: E402
from twin_high_flow_evidence import ringing  # noqa: E402

from clamp_analysis.measurement import load_measurement  # noqa: E402
from clamp_plant.build import build_plant  # noqa: E402

POINTS_M = (0.6, 0.5, 0.45, 0.43, 0.41, 0.39, 0.35, 0.3, 0.29, 0.28, 0.27, 0.26, 0.25, 0.22)


def first_below(q, x, stop):
    k = np.flatnonzero(np.asarray(q[:stop]) <= x)
    return int(k[0]) if k.size else None


def runs(rid, meas, lead):
    """{twin label: {'closed': {...}, 'open': {...}}} for a recording on both twins."""
    held_out = MODEL_B if rid in FITTED_ON_A else MODEL_A
    other = MODEL_A if held_out is MODEL_B else MODEL_B
    ph = np.asarray(meas.phase)
    stop = int(np.flatnonzero(ph == 'clamping')[0]) + 50
    out = {}
    for label, model in ((f'{held_out.parent.name} (held out)', held_out),
                         (f'{other.parent.name} (fitted on {rid})', other)):
        twin, failure, _ = run_twin(meas, model, None, {'stock_d_lock_lead_m': lead})
        ol = open_loop(meas, build_plant(plant_values(meas, model)), stop=stop)
        out[label] = {'closed': {'q': twin['position_m'], 'u': twin['valve_v'], 'phase': twin['phase']},
                      'open': {'q': ol['q']}, 'failure': failure}
    return out


def speed_table(meas, rr):
    q = meas.crosshead_position_m
    closing_end = int(np.flatnonzero(np.asarray(meas.phase) == 'clamping')[0])
    v_rec = speed(q)
    lines = ['| q [m] | recorded v [m/s] (t [ms]) | ' + ' | '.join(
        f'{kind} {label}' for label in rr for kind in ('closed', 'open')) + ' |',
        '|---' * (2 + 2 * len(rr)) + '|']
    for x in POINTS_M:
        k = first_below(q, x, closing_end)
        cells = [f'{v_rec[k]:.4f} ({k})']
        for label, r in rr.items():
            for kind in ('closed', 'open'):
                qq = r[kind]['q']
                kk = first_below(qq, x, qq.size)
                cells.append('-' if kk is None else f'{speed(qq)[kk]:.4f} ({kk - k:+d} ms)')
        lines.append(f'| {x} | ' + ' | '.join(cells) + ' |')
    return lines


def position_breakdown(meas, closed):
    """Mean-square position error of the closed loop per recorded phase, share of the total, and the RMS."""
    n = min(meas.n_samples, closed['q'].size)
    e = closed['q'][:n] - meas.crosshead_position_m[:n]
    ph = np.asarray(meas.phase)[:n]
    total = float(np.sum(e * e))
    rows = []
    for name in ('closing', 'clamping', 'hold', 'easing', 'opening'):
        m = ph == name
        rows.append((name, int(m.sum()), float(np.sqrt(np.mean(e[m] ** 2))) if m.any() else np.nan,
                     float(np.sum(e[m] ** 2)) / total))
    return rows, float(np.sqrt(np.mean(e * e)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    meas = {rid: load_measurement(MEASUREMENTS / f'{rid}.csv') for rid in ('M02', 'M03')}
    leads = lock_lead_fits(meas)
    results = {}
    for rid, m in meas.items():
        print(f'{rid}: closed and open loop on both twins ...', flush=True)
        results[rid] = runs(rid, m, leads[rid][0]['stock_d_lock_lead_m'])
    lines = ['# The former closed-loop misses of the stock replica (M02 position, M02 / M03 speeds): twin or replica',
             '', 'Twins: ' + ', '.join(f'split {s} {m.relative_to(ROOT)}' for s, m in (('A', MODEL_A), ('B', MODEL_B))),
             '',
             'Generated by `.venv/bin/python benchmarks/stock_closed_loop_misses.py`. closed: the replica in closed '
             'loop on the twin (the hold margin fitted on the held-out split); open: the twin driven by the '
             "**recorded** valve command and differential (the plant alone at the machine's command). Speed: line "
             'through the ADC positions +-10 ms (stock_closed_loop.py); in brackets the time of the crossing '
             'relative to the recording.', '']
    for rid in meas:
        lines += [f'## {rid}: speed when passing q while closing', ''] + speed_table(meas[rid], results[rid]) + ['']
    lines += ['## M02: closed-loop position error per recorded phase', '',
              '| twin | phase | rows | RMS [mm] | share of the mean square |', '|---|---|---|---|---|']
    for label, r in results['M02'].items():
        rows, total = position_breakdown(meas['M02'], r['closed'])
        for name, n, rms, share in rows:
            lines.append(f'| {label} | {name} | {n} | {rms * 1e3:.2f} | {share * 100:.0f} % |')
        lines.append(f'| {label} | all | - | {total * 1e3:.2f} (target {TARGETS["position_m"] * 1e3:.0f}) | - |')
    m2 = meas['M02']
    fast = (np.asarray(m2.phase) == 'closing') & (m2.crosshead_position_m < 1.2) & (m2.crosshead_position_m > 0.8)
    lines += ['', '## M02: the saturated fast stretch (1.2 .. 0.8 m), open loop on the recorded command', '',
              f'Recorded command at +10 V (>= 9.99 V) on {np.mean(m2.valve_command_v[fast] >= 9.99) * 100:.0f} % of '
              'the rows there.', '', '| twin | mean speed open loop / recorded |', '|---|---|']
    v_rec = speed(m2.crosshead_position_m)
    for label, r in results['M02'].items():
        qo = r['open']['q']
        vo = speed(qo)
        sel = (qo < 1.2) & (qo > 0.8)
        lines.append(f'| {label} | {np.nanmean(vo[sel]) / np.nanmean(v_rec[fast]):.4f} |')
    lines += ['', '## The oil column ringing over 0.33 .. 0.22 m of the closing (after the differential switch)', '',
              'Standard deviation of the speed about its 60 ms running mean [m/s] (twin_high_flow_evidence.ringing).',
              '', '| recording | recorded | closed, twin held out | open, twin held out | closed, twin fitted on it '
              '| open, twin fitted on it |', '|---|---|---|---|---|---|']
    for rid, rr in results.items():
        stop = int(np.flatnonzero(np.asarray(meas[rid].phase) == 'clamping')[0]) + 50
        cells = [f'{ringing(meas[rid].crosshead_position_m, stop=stop)[0]:.4f}']
        for label, r in rr.items():
            for kind in ('closed', 'open'):
                cells.append(f'{ringing(r[kind]["q"], stop=stop)[0]:.4f}')
        lines.append(f'| {rid} | ' + ' | '.join(cells) + ' |')
    lines.append('')
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'misses.md').write_text('\n'.join(lines))
    plot(args.out / 'misses.png', meas, results)
    print('\n'.join(lines))
    print(f'wrote {args.out}/misses.md, misses.png')
    return 0


def plot(path, meas, results):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    for col, (rid, lo, hi) in enumerate((('M02', 0.45, 1.5), ('M03', 0.2, 0.55))):
        ax = axes[0, col]
        q = meas[rid].crosshead_position_m
        closing = np.asarray(meas[rid].phase) == 'closing'
        ax.plot(q[closing], speed(q)[closing], 'k', lw=1.6, label='recorded')
        for (label, r), c in zip(results[rid].items(), ('C0', 'C1')):
            for kind, ls in (('closed', '-'), ('open', ':')):
                qq = r[kind]['q']
                end = int(np.flatnonzero(qq <= 0.19)[0]) if np.any(qq <= 0.19) else qq.size
                ax.plot(qq[:end], speed(qq)[:end], color=c, ls=ls, lw=1.0, label=f'{kind}, {label}')
        for x in (0.41, 0.27):
            ax.axvline(x, color='grey', lw=0.6)
        ax.set_xlim(hi, lo)
        ax.set_ylim(0.15, 1.35 if rid == 'M02' else 0.85)
        ax.set_xlabel('q [m] (closing: right to left)')
        ax.set_ylabel('|v| [m/s]')
        ax.set_title(f'{rid}: speed over position (open = twin on the recorded command)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax = axes[1, col]
        for (label, r), c in zip(results[rid].items(), ('C0', 'C1')):
            qq = r['closed']['q']
            n = min(qq.size, q.size)
            ax.plot(np.arange(n) * 1e-3, (qq[:n] - q[:n]) * 1e3, color=c, lw=0.8, label=f'closed, {label}')
        ax.axhline(10, color='r', lw=0.6, ls='--')
        ax.axhline(-10, color='r', lw=0.6, ls='--')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('q twin - q recorded [mm]')
        ax.set_title(f'{rid}: closed-loop position error (target 10 mm RMS)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
