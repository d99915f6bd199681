#!/usr/bin/env python3
"""Cycle anatomy on the fitted twin (issue 13, must-shows 4 / 5): where the flow-valve chain loses or wins time
against the sidecar stock controller, phase by phase.

    nice .venv/bin/python benchmarks/cycle_anatomy.py [--fitted-model reports/validation_current/split_A/fitted_model.json]
        [--molds 0 5000 10000 15000] [--tuned reports/hydraulic_tune] [--out reports/cycle_anatomy]

One nominal run (no variation) of scenario ``cycle`` per configuration and mold, on the twin (plant = the fitted
model; the flow-valve controller's feed-forward = the same file):

* ``stock``: the sidecar stock controller replica with M01's sidecar gains and profile (benchmarks/standin_deploy.py
  stock_overrides: the stand-in's "stock" and the twin's own stock cycle);
* ``fv_sidecar``: the flow-valve controller with the sidecar profile (the profile block of M01 as it is);
* ``fv_hyd``: the flow-valve controller with the hydraulic profile (scenarios.HYDRAULIC_PROFILE: v_fast 1.1,
  t_dec1 0.35, q_dec1 0.85, v_clamp 0.42, the lock declared at d_pos_lock 3 mm with the lock law going on in the hold
  to d_lock_law_end 0.5 mm, the final opening positioning at k_open_pos 20 1/s, t_ease 0.3 s), the stock deceleration
  points: the baseline of must-show 4;
* ``fv_hyd_c2c3``: as fv_hyd with the hydraulic profile before fvc5 (:data:`PROFILE_C2C3`: v_clamp 0.4, the hold from
  0.5 mm, the linear final opening law, t_ease 0.35 s);
* ``fv_tuned``: as fv_hyd with the deceleration points C2C reached (``--tuned``: the closing and opening pieces of
  benchmarks/hydraulic_c2c.py, runs/c2c_{closing,opening}_<mold>t.json, their deployed points), if they exist;
* ``fv_tuned_c2c3``: the same points with the profile before fvc5.

Phases (durations in s, on the reference's phase and the TRUE position): closing split at the mold-protection zone
start (0.41 m) and the die-kiss zone start (0.27 m): fast stroke, mold-protection zone, die-kiss approach; clamping
(contact to the lock: the force build-up); hold; easing; opening split at 1.35 m (the stock q_open_dec) and at the
final positioning (q_open - d_pos_open): fast stroke, deceleration / low speed, final positioning.
Writes OUT/anatomy.json (complete flag), OUT/anatomy.md, OUT/anatomy.png; prints the table.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))
DEFAULT_MODEL = ROOT / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'
#: the hydraulic profile's clamping, hold and opening end before fvc5 (on top of scenarios.HYDRAULIC_PROFILE)
PROFILE_C2C3 = {'v_clamp': 0.4, 'd_pos_lock': 0.0005, 'd_lock_law_end': 0.0, 'k_open_pos': 0.0, 't_ease': 0.35}
PHASES = ('closing fast', 'closing mp zone', 'closing dk approach', 'clamping', 'hold', 'easing', 'opening fast',
          'opening decel', 'opening final pos')
PROFILE_KEYS = ('v_fast', 't_dec1', 'v_clamp', 'd_pos_lock', 'd_lock_law_end', 'k_lock', 'k_open_pos', 't_ease')
CONFIGS = ('stock', 'fv_sidecar', 'fv_hyd_c2c3', 'fv_hyd', 'fv_tuned_c2c3', 'fv_tuned')


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def overrides(config: str, mold_kg: float, tuned: Path | None) -> dict | None:
    from standin_deploy import _sidecar, stock_overrides
    from clamp_reference.params import from_sidecar_profile
    if config == 'stock':
        return stock_overrides()
    if config == 'fv_sidecar':
        return {'reference': from_sidecar_profile(_sidecar()['profile'])}
    if config == 'fv_hyd_c2c3':
        return {'reference': dict(PROFILE_C2C3)}
    if config == 'fv_hyd':
        return {}
    points = dict(PROFILE_C2C3) if config == 'fv_tuned_c2c3' else {}
    for sc in ('closing', 'opening'):
        path = (tuned or Path('/nonexistent')) / 'runs' / f'c2c_{sc}_{mold_kg / 1000:.0f}t.json'
        try:
            doc = json.loads(path.read_text())
            points.update(doc['provenance']['decel_points_m'])
        except (OSError, ValueError, KeyError):
            return None
    return {'reference': {'dec1_overlap': 1.0, **points}}


def anatomy(result, duration_s: float) -> dict:
    """Time per phase inside the cycle's duration window (summary.py: from the closing command, the first tick with
    v_ref != 0, until the crosshead is within 2 mm of the open position): the phases add up to duration_s."""
    from clamp_harness.summary import run_trace
    tr = run_trace(result)
    ref = result.values['reference']
    final = ref['q_open'] - ref['d_pos_open']
    dt = 1e-3
    k0 = int(np.argmax(tr.v_ref_mps != 0.0))
    window = (np.arange(tr.n) >= k0) & (np.arange(tr.n) < k0 + int(round(duration_s / dt)))
    ph, q = np.where(window, tr.phase, 'outside'), tr.q_m
    cl, op = ph == 'closing', ph == 'opening'
    return {'closing fast': dt * np.sum(cl & (q > 0.41)), 'closing mp zone': dt * np.sum(cl & (q <= 0.41) & (q > 0.27)),
            'closing dk approach': dt * np.sum(cl & (q <= 0.27)), 'clamping': dt * np.sum(ph == 'clamping'),
            'hold': dt * np.sum(ph == 'hold'), 'easing': dt * np.sum(ph == 'easing'),
            'opening fast': dt * np.sum(op & (q < 1.35)), 'opening decel': dt * np.sum(op & (q >= 1.35) & (q < final)),
            'opening final pos': dt * np.sum(op & (q >= final))}


def run(config: str, mold_kg: float, model: Path, tuned: Path | None) -> dict | None:
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    ov = overrides(config, mold_kg, tuned)
    if ov is None:
        return None
    t0 = time.perf_counter()
    result = run_in_process('cycle', RunOptions(actuator='hydraulic', fitted_model=str(model), mold_mass_kg=mold_kg,
                                                overrides=ov, max_duration_s=12.0))
    s = measure(result, None)
    from clamp_harness.tracking import tracking_report
    t = tracking_report(result)
    ws = t.get('worst_stretch') or {}
    ref = result.values['reference']
    return {'worst_stretch_rms_mps': t['worst_band_rms_mps'], 'worst_stretch_phase': ws.get('phase', ''),
            'config': config, 'mold_kg': mold_kg, 'duration_s': s['duration_s'],
            'phases_s': {k: float(v) for k, v in anatomy(result, s['duration_s']).items()},
            'violations': len(s['limit_violations']), 'violation_kinds': sorted({v.get('kind', '?') for v in
                                                                                 s['limit_violations']}),
            'margins_m': s['margins_m'], 'lock_position_m': s.get('lock_position_m', math.nan),
            'clamp_force_settled_n': s.get('clamp_force_settled_n', math.nan),
            'points_m': {k: ref[k] for k in ('q_dec1', 'q_dec2', 'q_open_dec')},
            'profile': {k: ref[k] for k in PROFILE_KEYS},
            'wall_s': time.perf_counter() - t0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fitted-model', type=Path, default=DEFAULT_MODEL)
    ap.add_argument('--molds', type=float, nargs='+', default=[0.0, 5000.0, 10000.0, 15000.0])
    ap.add_argument('--tuned', type=Path, default=ROOT / 'reports' / 'hydraulic_tune',
                    help='folder of a benchmarks/hydraulic_c2c.py run (its runs/c2c_*.json: the tuned points)')
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'cycle_anatomy')
    ap.add_argument('--render', action='store_true', help='redraw OUT/anatomy.md and .png from OUT/anatomy.json (no run)')
    a = ap.parse_args(argv)
    if a.render:
        return render(a)
    if not a.fitted_model.is_file():
        print(f'--fitted-model {a.fitted_model}: no such file', file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    rows, complete = [], True
    try:
        for mold in a.molds:
            for config in CONFIGS:
                r = run(config, mold, a.fitted_model.resolve(), a.tuned)
                if r is None:
                    log(f'{config} {mold / 1000:g} t: no tuned points under {a.tuned}; skipped')
                    continue
                rows.append(r)
                log(f'{config} {mold / 1000:g} t: {r["duration_s"]:.4f} s, violations {r["violations"]}, '
                    f'{r["wall_s"]:.1f} s wall')
    except KeyboardInterrupt:
        complete = False
        log('interrupted: writing what is finished')
    write(a, rows, complete, load0, os.getloadavg())
    return 0 if complete else 1


def render(a) -> int:
    """OUT/anatomy.md and .png again from OUT/anatomy.json (the run's command, model, rows and load kept)."""
    try:
        doc = json.loads((a.out / 'anatomy.json').read_text())
    except (OSError, ValueError) as exc:
        print(f'--render: cannot read {a.out / "anatomy.json"} ({exc})', file=sys.stderr)
        return 2
    words = doc['command'].split()
    given = words[words.index('--tuned') + 1] if '--tuned' in words[:-1] else str(ROOT / 'reports' / 'hydraulic_tune')
    a.fitted_model, a.tuned = Path(doc['fitted_model']), doc.get('tuned') or given
    a.molds = sorted({r['mold_kg'] for r in doc['rows']})
    write_md(a, doc['rows'], bool(doc.get('complete')), doc['load_average_before'], doc['load_average_after'],
             doc['command'])
    return 0


def write(a, rows, complete, load0, load1) -> None:
    from clamp_harness.outputs import write_json
    cmd = 'nice .venv/bin/python benchmarks/cycle_anatomy.py ' + ' '.join(sys.argv[1:])
    write_json(a.out / 'anatomy.json', {'command': cmd, 'fitted_model': str(a.fitted_model), 'tuned': str(a.tuned),
                                        'rows': rows, 'load_average_before': load0, 'load_average_after': load1},
               complete, force=True, what='cycle anatomy')
    write_md(a, rows, complete, load0, load1, cmd)


def _shown(path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def write_md(a, rows, complete, load0, load1, cmd) -> None:
    md = [f'# Cycle anatomy on the twin ({_shown(a.fitted_model)}), scenario cycle, nominal',
          '', f'`{cmd}`' + ('' if complete else ' (INCOMPLETE: interrupted)'), '',
          f'Tuned points (fv_tuned, fv_tuned_c2c3): {_shown(a.tuned)}/runs/c2c_{{closing,opening}}_<mold>t.json.', '',
          f'Load average before {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}, after {load1[0]:.1f} / '
          f'{load1[1]:.1f} / {load1[2]:.1f} (shared 2-core host; durations are simulated time, not wall).', '',
          'Durations in s; the last columns: the cycle against the stock controller\'s cycle at the same mold '
          '(+ = faster than stock).', '',
          '| mold t | configuration | ' + ' | '.join(PHASES) + ' | cycle s | vs stock % | violations | margins mp / dk / '
          'open mm | lock mm | worst 5-30 Hz stretch mm/s | points q_dec1 / q_dec2 / q_open_dec m |',
          '|' + '---|' * (len(PHASES) + 9)]
    for mold in a.molds:
        stock = next((r for r in rows if r['mold_kg'] == mold and r['config'] == 'stock'), None)
        for r in (r for r in rows if r['mold_kg'] == mold):
            vs = 100.0 * (stock['duration_s'] - r['duration_s']) / stock['duration_s'] if stock else math.nan
            mg = ' / '.join(f'{1e3 * r["margins_m"].get(k, math.nan):.1f}' for k in ('mold_protection', 'die_kiss',
                                                                                      'opening'))
            pts = ' / '.join(f'{r["points_m"][k]:.3f}' for k in ('q_dec1', 'q_dec2', 'q_open_dec'))
            md.append(f'| {mold / 1000:g} | {r["config"]} | ' + ' | '.join(f'{r["phases_s"][p]:.3f}' for p in PHASES)
                      + f' | {r["duration_s"]:.4f} | {vs:+.2f} | {r["violations"]} | {mg} | '
                      f'{1e3 * r["lock_position_m"]:.3f} | {1e3 * r["worst_stretch_rms_mps"]:.2f} '
                      f'({r["worst_stretch_phase"]}) | {pts} |')
    md += ['', f'Profiles ({", ".join(PROFILE_KEYS)}): '
           + '; '.join(f'{c}: ' + ', '.join(f'{v:g}' for v in r['profile'].values())
                       for c, r in {r['config']: r for r in rows}.items())]
    (a.out / 'anatomy.md').write_text('\n'.join(md) + '\n')
    print('\n'.join(md))
    plot(a, rows)


def plot(a, rows) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    molds = [m for m in a.molds if any(r['mold_kg'] == m for r in rows)]
    fig, axes = plt.subplots(len(molds), 1, figsize=(11, 1.9 * len(CONFIGS) * len(molds) / 2.2 + 0.6), squeeze=False)
    colours = plt.cm.tab10(np.arange(len(PHASES)))
    for ax, mold in zip(axes[:, 0], molds):
        mine = [r for r in rows if r['mold_kg'] == mold]
        for i, r in enumerate(mine):
            left = 0.0
            for j, p in enumerate(PHASES):
                w = r['phases_s'][p]
                ax.barh(i, w, left=left, color=colours[j], label=p if i == 0 else None)
                left += w
            ax.text(left + 0.03, i, f'{r["duration_s"]:.3f} s', va='center', fontsize=8)
        ax.set_yticks(range(len(mine)), [r['config'] for r in mine])
        ax.invert_yaxis()
        ax.set_title(f'mold {mold / 1000:g} t: cycle phases on the twin', fontsize=10)
        ax.set_xlim(0, 7.4)
    axes[-1, 0].set_xlabel('time [s]')
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, ncol=5, fontsize=8, loc='upper center')
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(a.out / 'anatomy.png', dpi=100)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
