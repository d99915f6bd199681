#!/usr/bin/env python3
"""The replica of the sidecar stock controller fed the recordings' samples, judged on held-out recordings.

    .venv/bin/python benchmarks/stock_replica.py [--measurements DIR] [--out reports/stock_replica]

The replica (clamp_controller.stock) gets each recording's previous-tick ADC position and the row's reference
velocity, phase and differential command, with its parameters from the recording's sidecar
(clamp_controller.stock.sidecar_values). The two constants the sidecar's values do not reproduce
(diff_switch_scale, tau_switch) are fitted on one split and the replica is judged on the other, both ways:
split A fits on M01, M03, M05 and judges M02, M04; split B the reverse. Every other rule is the same for all
recordings (docs/stock_controller.md). The hold trigger's margin d (stock_d_lock_lead_m: hold at
q_{k-1} + t_lock_lead v_est <= q_lock + d, t_lock_lead the sidecar's) is fitted on the same split
(clamp_controller.stock.fit_lock_lead: the middle of the margins that put the hold at every fitted recording's
hold row) and judged as the row it predicts on the held-out recordings against the recorded one; the replay of the
held-out recordings uses it. Also printed: the replay with the sidecar's own switch values.

Printed and written (reports/stock_replica/): per split, per held-out recording and per phase the RMS and
largest |replica - recorded| valve command [V] against the 0.05 V RMS target; table.md, results.json and
replica_vs_recorded.png (recorded vs replica valve command of each held-out recording, and the difference).
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from clamp_analysis.measurement import load_measurement
from clamp_controller.params import ControllerParams
from clamp_controller.stock import (REPLAY_PHASES, fit_lock_lead, fit_switch_constants, phase_errors,
                                    predicted_hold_row, replay, sidecar_values)

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENTS = ROOT / 'data' / 'measurements'      # the shipped development recordings
SPLITS = {'A': (('M01', 'M03', 'M05'), ('M02', 'M04')), 'B': (('M02', 'M04'), ('M01', 'M03', 'M05'))}
TARGET_RMS_V = 0.05


def samples(meas):
    return (meas.crosshead_position_m, meas.reference_velocity_mps, meas.phase, meas.differential_on,
            meas.valve_command_v)


def _shift(predicted, recorded) -> str:
    return 'never fires' if predicted is None else f'{predicted - recorded:+d} ms'


def run(meas, values):
    params = ControllerParams(values)
    q, v, ph, diff, u = samples(meas)
    rep = np.asarray(replay(params, q, v, ph, diff))
    return rep, phase_errors(u, rep, ph)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--measurements', type=Path, default=MEASUREMENTS)
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'stock_replica')
    args = ap.parse_args(argv)
    ids = sorted({i for s in SPLITS.values() for part in s for i in part})
    meas = {i: load_measurement(args.measurements / f'{i}.csv') for i in ids}
    values = {i: sidecar_values(meas[i].sidecar) for i in ids}
    results = {'target_rms_v': TARGET_RMS_V, 'splits': {}, 'sidecar_switch_values': {}}
    traces = {}
    for split, (fit_ids, judge_ids) in SPLITS.items():
        base = ControllerParams(values[fit_ids[0]])
        fitted = fit_switch_constants(base, [samples(meas[i]) for i in fit_ids])
        print(f'split {split}: fitted on {", ".join(fit_ids)}: diff_switch_scale {fitted["stock_diff_switch_scale"]:.4f}, '
              f'tau_switch {fitted["stock_tau_switch_s"]:.4f} s (rms {fitted["rms_v"]:.4f} V over the fitted rows)')
        lead = fit_lock_lead(base, [(meas[i].crosshead_position_m, meas[i].phase) for i in fit_ids])
        print(f'  hold trigger margin d {lead["stock_d_lock_lead_m"] * 1e3:.4f} mm (fits {lead["lo_m"] * 1e3:.4f} .. '
              f'{lead["hi_m"] * 1e3:.4f} mm), t_lock_lead {base.stock_t_lock_lead_s} s (sidecar)')
        out = {'fitted_on': list(fit_ids), 'judged_on': list(judge_ids), 'fitted': fitted, 'lock_lead': lead,
               'recordings': {}, 'hold_rows': {}}
        for i in judge_ids:
            judged = {**values[i], 'stock_diff_switch_scale': fitted['stock_diff_switch_scale'],
                      'stock_tau_switch_s': fitted['stock_tau_switch_s'],
                      'stock_d_lock_lead_m': lead['stock_d_lock_lead_m']}
            rep, err = run(meas[i], judged)
            out['recordings'][i] = err
            recorded = int(np.flatnonzero(np.asarray(meas[i].phase) == 'hold')[0])
            predicted = predicted_hold_row(ControllerParams(judged), meas[i].crosshead_position_m, meas[i].phase)
            out['hold_rows'][i] = {'recorded': recorded, 'predicted': predicted}
            print(f'  {i} hold row: predicted {predicted}, recorded {recorded} ({_shift(predicted, recorded)})')
            traces[(split, i)] = rep
            for ph in REPLAY_PHASES:
                if ph in err:
                    e = err[ph]
                    ok = 'ok' if e['rms_v'] <= TARGET_RMS_V else 'MISSED'
                    print(f'  {i} {ph:9s} rms {e["rms_v"]:.4f} V  max {e["max_abs_v"]:.4f} V  '
                          f'({e["samples"]} rows) {ok}')
        results['splits'][split] = out
    print('with the sidecar\'s own diff_switch_scale 0.7 / tau_switch 0.06 s (not fitted):')
    for i in ids:
        _, err = run(meas[i], sidecar_values(meas[i].sidecar, keep_sidecar_switch=True))
        results['sidecar_switch_values'][i] = err
        print(f'  {i} ' + '  '.join(f'{ph} {err[ph]["rms_v"]:.4f}' for ph in REPLAY_PHASES if ph in err))
    worst = max(e['rms_v'] for s in results['splits'].values() for r in s['recordings'].values() for e in r.values())
    results['worst_held_out_phase_rms_v'] = worst
    print(f'worst held-out phase RMS {worst:.4f} V (target {TARGET_RMS_V} V): {"met" if worst <= TARGET_RMS_V else "NOT met"}')
    write_report(args.out, results, meas, traces)
    return 0 if worst <= TARGET_RMS_V else 1


def write_report(out: Path, results: dict, meas: dict, traces: dict):
    out.mkdir(parents=True, exist_ok=True)
    (out / 'results.json').write_text(json.dumps(results, indent=1) + '\n')
    lines = ['# Replica of the sidecar stock controller: held-out valve command error', '',
             'Generated by `.venv/bin/python benchmarks/stock_replica.py` (target: 0.05 V RMS per phase).', '']
    for split, s in results['splits'].items():
        f = s['fitted']
        lines += [f'## Split {split}: fitted on {", ".join(s["fitted_on"])}, judged on {", ".join(s["judged_on"])}', '',
                  f'Fitted: diff_switch_scale = {f["stock_diff_switch_scale"]:.4f}, tau_switch = '
                  f'{f["stock_tau_switch_s"]:.4f} s (sidecar: 0.7, 0.06 s).', '',
                  f'Hold trigger (q_{{k-1}} + t_lock_lead v_est <= q_lock + d, t_lock_lead 0.02 s from the sidecar): '
                  f'd = {s["lock_lead"]["stock_d_lock_lead_m"] * 1e3:.4f} mm (the fitted recordings allow '
                  f'{s["lock_lead"]["lo_m"] * 1e3:.4f} .. {s["lock_lead"]["hi_m"] * 1e3:.4f} mm); held out: '
                  + ', '.join(f'{i} hold row {h["predicted"]} (recorded {h["recorded"]}, '
                              f'{_shift(h["predicted"], h["recorded"])})' for i, h in s['hold_rows'].items()) + '.',
                  '',
                  '| recording | phase | rows | RMS [V] | max [V] | target |', '|---|---|---|---|---|---|']
        for i, err in s['recordings'].items():
            for ph, e in err.items():
                lines.append(f'| {i} | {ph} | {e["samples"]} | {e["rms_v"]:.4f} | {e["max_abs_v"]:.4f} | '
                             f'{"met" if e["rms_v"] <= TARGET_RMS_V else "missed"} |')
        lines.append('')
    lines += ['## With the sidecar\'s own switch values (0.7, 0.06 s), every recording', '',
              '| recording | ' + ' | '.join(REPLAY_PHASES) + ' |', '|---' * (len(REPLAY_PHASES) + 1) + '|']
    for i, err in results['sidecar_switch_values'].items():
        lines.append(f'| {i} | ' + ' | '.join(f'{err[ph]["rms_v"]:.4f}' if ph in err else '-' for ph in REPLAY_PHASES)
                     + ' |')
    lines += ['', f'Worst held-out phase RMS: {results["worst_held_out_phase_rms_v"]:.4f} V.', '']
    (out / 'table.md').write_text('\n'.join(lines))
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(traces), figsize=(4.2 * len(traces), 6), sharex='col', squeeze=False)
    for col, ((split, i), rep) in enumerate(sorted(traces.items(), key=lambda kv: kv[0][1])):
        m = meas[i]
        t = m.t_s[:rep.size]
        axes[0, col].plot(t, m.valve_command_v[:rep.size], lw=1.2, label='recorded')
        axes[0, col].plot(t, rep, lw=0.8, ls='--', label='replica')
        axes[0, col].set_title(f'{i} (held out, split {split})')
        axes[1, col].plot(t, rep - m.valve_command_v[:rep.size], lw=0.8)
        axes[1, col].set_ylim(-0.1, 0.1)
        axes[1, col].set_xlabel('t [s]')
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel('valve command [V]')
    axes[1, 0].set_ylabel('replica - recorded [V]')
    axes[0, 0].legend(loc='lower left', fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'replica_vs_recorded.png', dpi=90)
    plt.close(fig)
    print(f'wrote {out}/table.md, results.json, replica_vs_recorded.png')


if __name__ == '__main__':
    sys.exit(main())
