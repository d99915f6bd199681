#!/usr/bin/env python3
"""`clamp validate`'s hydraulic channel fitted on the chamber pressures: both splits against the pressure refit
benchmark (twin_pressure_refit.py) and the force-fitted files, the held-out pressure RMS, the wall time per stage,
and (optionally) the closed loop of must-show 1 (issue 13) on the new twins.

    # 1. the two validate runs, into a scratch folder (not reports/validation: other work reads those files)
    .venv/bin/python benchmarks/validate_pressure_report.py --run --runs /tmp/valpress
    # 2. the closed loop on the scratch twins (stock_closed_loop.py --model-a/--model-b)
    nice .venv/bin/python benchmarks/stock_closed_loop.py --model-a /tmp/valpress/split_A/fitted_model.json \
        --model-b /tmp/valpress/split_B/fitted_model.json --out /tmp/valpress/closed_loop
    # 3. the report (reads 1 and 2; copies the closed-loop report beside it)
    .venv/bin/python benchmarks/validate_pressure_report.py --runs /tmp/valpress \
        --closed-loop /tmp/valpress/closed_loop --out reports/validation_pressure

With --run, each split is run as `nice clamp validate FIT... --holdout HELD... --report RUNS/split_S` (a
subprocess; its stderr to RUNS/split_S.log), the wall time and the load average (os.getloadavg) before and after
written to RUNS/split_S.run.json. Without --run the runs in RUNS are read (RUNS/split_S.run.json when present;
otherwise the wall time is validate's own `timing.total_s` and the load is not known).
Writes OUT/report.md and OUT/report.json (report.json last: present = complete), OUT/pressure_rms.png and a copy
of each run's fitted_model.json and summary.json in OUT/split_S/.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MEAS = ROOT / 'data' / 'measurements'
SPLITS = {'A': (('M01', 'M03', 'M05'), ('M02', 'M04')), 'B': (('M02', 'M04'), ('M01', 'M03', 'M05'))}
FORCE_FIT = ROOT / 'reports' / 'validation'                           # validate's committed files (force fit)
REFIT = ROOT / 'reports' / 'stock_replica' / 'pressure_twin'          # twin_pressure_refit.py
DEFAULT_OUT = ROOT / 'reports' / 'validation_pressure'
KEYS = ('differential_changeover_time_constant_s', 'compensator_band_pa', 'spool_time_constant_s',
        'bulk_modulus_pa', 'extra_delay_s', 'flow_scale', 'pump_max_flow_m3s', 'deadband_v',
        'leakage_conductance_m3_per_s_pa')
WALL_TARGET_S = 60.0          # issue 14 must-show 5, five recordings


def run_split(runs: Path, s: str):
    fit, held = SPLITS[s]
    out = runs / f'split_{s}'
    cmd = ['nice', str(ROOT / '.venv' / 'bin' / 'clamp'), 'validate', *[str(MEAS / f'{r}.csv') for r in fit],
           '--holdout', *[str(MEAS / f'{r}.csv') for r in held], '--report', str(out)]
    runs.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    t0 = time.monotonic()
    c0 = os.times()
    with open(runs / f'split_{s}.log', 'w') as log:
        rc = subprocess.call(cmd, stdout=subprocess.DEVNULL, stderr=log, cwd=ROOT)
    c1 = os.times()
    info = {'command': ' '.join(cmd[1:]), 'rc': rc, 'wall_s': time.monotonic() - t0, 'load_before': load0,
            'load_after': os.getloadavg(), 'cpus': os.cpu_count(),
            'cpu_s': (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)}
    (runs / f'split_{s}.run.json').write_text(json.dumps(info, indent=1) + '\n')
    print(f'split {s}: rc {rc}, {info["wall_s"]:.0f} s wall, load {load0[0]:.1f} -> {info["load_after"][0]:.1f}',
          file=sys.stderr)
    return info


def time_log(path: Path):
    """A run made by hand as `/usr/bin/time -v nice clamp validate ... 2> LOG; uptime >> LOG`: the command, wall and
    CPU time from time's lines, the load average of the uptime line after it (None when not such a log)."""
    import re
    if not path.exists():
        return None
    txt = path.read_text()
    m = {k: re.search(p, txt) for k, p in (('cmd', r'Command being timed: "(.*)"'), ('user', r'User time \(seconds\): ([\d.]+)'),
                                          ('sys', r'System time \(seconds\): ([\d.]+)'),
                                          ('wall', r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)'),
                                          ('rc', r'Exit status: (\d+)'),
                                          ('load', r'load average: ([\d.]+), ([\d.]+), ([\d.]+)'))}
    if not all(m.values()):
        return None
    wall = 0.0
    for part in m['wall'].group(1).split(':'):
        wall = wall * 60.0 + float(part)
    return {'command': m['cmd'].group(1).removeprefix('nice ').replace('.venv/bin/clamp', 'clamp'), 'rc': int(m['rc'].group(1)),
            'wall_s': wall, 'cpu_s': float(m['user'].group(1)) + float(m['sys'].group(1)), 'load_before': None,
            'load_after': [float(x) for x in m['load'].groups()], 'cpus': os.cpu_count()}


def write_hybrid(runs: Path, s: str) -> Path:
    """RUNS/hybrid_S/fitted_model.json: the committed force-fit file of split S (reports/validation/split_S: its
    mechanics and thesis-actuator effects) with its hydraulic effects replaced by those of RUNS/split_S (the
    pressure fit). A DIAGNOSTIC twin: it separates what the hydraulic refit changes in closed loop from what the
    mechanics of the new run (another branch's candidates) change."""
    import hashlib
    base_p = FORCE_FIT / f'split_{s}' / 'fitted_model.json'
    new_p = runs / f'split_{s}' / 'fitted_model.json'
    base, new = json.loads(base_p.read_text()), json.loads(new_p.read_text())
    doc = dict(base)
    doc['effects'] = ([e for e in base['effects'] if e.get('actuator') != 'hydraulic']
                      + [e for e in new['effects'] if e.get('actuator') == 'hydraulic'])
    prov = dict(base['provenance'])
    prov.update({'command': 'benchmarks/validate_pressure_report.py --hybrid: DIAGNOSTIC, the mechanics of '
                            f'{base_p.relative_to(ROOT)}, the hydraulic effects of {new_p}',
                 'derived_from': {'mechanics': {'path': str(base_p.relative_to(ROOT)),
                                                'sha256': hashlib.sha256(base_p.read_bytes()).hexdigest()},
                                  'hydraulic': {'path': str(new_p), 'sha256': hashlib.sha256(new_p.read_bytes()).hexdigest()}},
                 'complete': True, 'interrupted': False})
    doc['provenance'] = prov
    out = runs / f'hybrid_{s}' / 'fitted_model.json'
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix('.tmp')
    tmp.write_text(json.dumps(doc, indent=1) + '\n')
    tmp.replace(out)
    print(f'wrote {out}', file=sys.stderr)
    return out


def hydraulic_theta(model_file: Path) -> dict:
    """The hydraulic parameters a fitted-model file sets (hydraulic_parameters, spec changes, delay, deadband)."""
    doc = json.loads(model_file.read_text())
    th = {}
    for e in doc['effects']:
        if e.get('actuator') != 'hydraulic':
            continue
        fp = e.get('fitted_parameters') or {}
        th.update({k: v for k, v in fp.items() if k in KEYS})
    return th


def fmt(x):
    return '-' if x is None else f'{x:.4g}'


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--runs', type=Path, default=Path('/tmp/valpress'))
    ap.add_argument('--run', action='store_true', help='run clamp validate on both splits into RUNS first')
    ap.add_argument('--closed-loop', type=Path, default=None, help='stock_closed_loop.py --out folder to include')
    ap.add_argument('--closed-loop-hybrid', type=Path, default=None,
                    help='stock_closed_loop.py --out folder run on the --hybrid twins (DIAGNOSTIC) to include')
    ap.add_argument('--closed-loop-force', type=Path, default=None,
                    help='stock_closed_loop.py --out folder run on reports/validation/split_A|B (the force fit) to '
                         'include, for comparison')
    ap.add_argument('--hybrid', action='store_true', help='write RUNS/hybrid_S/fitted_model.json (DIAGNOSTIC '
                    'twins: the committed mechanics with the new hydraulic effects) and stop')
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    if args.hybrid:
        for s in SPLITS:
            write_hybrid(args.runs, s)
        return 0
    if args.runs.resolve() == FORCE_FIT.resolve():
        ap.error('--runs must not be reports/validation (other work reads the committed files)')
    if args.run:
        for s in SPLITS:
            run_split(args.runs, s)
    res = {'splits': {}}
    for s, (fit, held) in SPLITS.items():
        d = args.runs / f'split_{s}'
        summ_p = d / 'summary.json'
        if not summ_p.exists():
            print(f'{summ_p} missing: run with --run first', file=sys.stderr)
            return 2
        summ = json.loads(summ_p.read_text())
        run_p = args.runs / f'split_{s}.run.json'
        run = json.loads(run_p.read_text()) if run_p.exists() else time_log(args.runs / f'split_{s}.log')
        force_summ = json.loads((FORCE_FIT / f'split_{s}' / 'summary.json').read_text())
        refit = json.loads((REFIT / 'refit.json').read_text())['splits'][s]
        hp = summ['hydraulic_pressures']
        fhp = force_summ['hydraulic_pressures']
        per_rec = {}
        for rid in held:
            per_rec[rid] = {
                'untuned': [hp['untuned'][rid]['p_a_rms_pa'] / 1e5, hp['untuned'][rid]['p_b_rms_pa'] / 1e5],
                'validate_force': [fhp['fitted'][rid]['p_a_rms_pa'] / 1e5, fhp['fitted'][rid]['p_b_rms_pa'] / 1e5],
                'validate_pressures': [hp['fitted'][rid]['p_a_rms_pa'] / 1e5, hp['fitted'][rid]['p_b_rms_pa'] / 1e5],
                'twin_pressure_refit': refit['rms']['after'][rid][:2]}
        agg = {}
        for lab in ('untuned', 'validate_force', 'validate_pressures', 'twin_pressure_refit'):
            a = np.array([per_rec[r][lab] for r in held])        # equal-length recordings: mean of squares
            agg[lab] = {'p_a_bar': float(np.sqrt(np.mean(a[:, 0] ** 2))), 'p_b_bar': float(np.sqrt(np.mean(a[:, 1] ** 2)))}
        hyd_stages = {k: v for k, v in summ['timing']['stages_s'].items() if k.startswith('hydraulic')}
        res['splits'][s] = {
            'fit': list(fit), 'held_out': list(held), 'criterion': hp.get('criterion'),
            'theta': {'validate_force': hydraulic_theta(FORCE_FIT / f'split_{s}' / 'fitted_model.json'),
                      'validate_pressures': hydraulic_theta(d / 'fitted_model.json'),
                      'twin_pressure_refit': hydraulic_theta(REFIT / f'split_{s}' / 'fitted_model.json')},
            'stderr': {k: v for e in summ['effects_added'] if e.get('actuator_model') == 'hydraulic'
                       for k, v in (e.get('stderr') or {}).items()},
            'effects_added_hydraulic': [{k: e.get(k) for k in ('name', 'channel', 'actuator_model', 'criterion',
                                                               'joint_refit_criterion', 'parameters', 'ci95')}
                                        for e in summ['effects_added'] if e.get('actuator_model') == 'hydraulic'],
            'heldout_pressure_rms_bar': per_rec, 'heldout_pressure_rms_bar_all': agg,
            'heldout_force_rms_n': {'untuned': summ['hydraulic_untuned']['holdout_rms_n'],
                                    'validate_pressures': summ['channels']['actuator'].get('holdout_after'),
                                    'validate_force': force_summ['channels']['actuator'].get('holdout_after')},
            'trade_offs': [t for t in summ['joint']['trade_offs'] if 'hydraulic' in ''.join(summ['joint']['channels'])
                           and any(x in t['a'] + t['b'] for x in ('changeover', 'droop', 'spool', 'oil', 'valve_flow'))],
            'timing': summ['timing'], 'hydraulic_stages_s': hyd_stages, 'run': run,
            'complete': summ.get('complete')}
    for key, src in (('closed_loop', args.closed_loop), ('closed_loop_hybrid', args.closed_loop_hybrid),
                     ('closed_loop_force', args.closed_loop_force)):
        if src is None:
            continue
        cl = json.loads((src / 'closed_loop.json').read_text())
        res[key] = cl
        dst = args.out / key
        dst.mkdir(parents=True, exist_ok=True)
        for f in ('closed_loop.md', 'closed_loop.png'):
            shutil.copyfile(src / f, dst / f)
        (dst / 'closed_loop.json').write_text(json.dumps(cl, indent=1) + '\n')
    args.out.mkdir(parents=True, exist_ok=True)
    for s in SPLITS:                 # the twins judged on, beside the report (the scratch folder does not last)
        dst = args.out / f'split_{s}'
        dst.mkdir(parents=True, exist_ok=True)
        for f in ('fitted_model.json', 'summary.json'):
            shutil.copyfile(args.runs / f'split_{s}' / f, dst / f)
    plot(args.out / 'pressure_rms.png', res)
    write_md(args.out / 'report.md', res, args)
    tmp = args.out / 'report.json.tmp'
    tmp.write_text(json.dumps(res, indent=1) + '\n')
    tmp.replace(args.out / 'report.json')
    print(f'wrote {args.out}/report.md, pressure_rms.png, report.json', file=sys.stderr)
    return 0


def write_md(path: Path, res: dict, args):
    L = ['# `clamp validate`: the hydraulic channel fitted on the chamber pressures', '',
         'Generated by `.venv/bin/python benchmarks/validate_pressure_report.py --runs ' + str(args.runs)
         + (f' --closed-loop {args.closed_loop}' if args.closed_loop else '')
         + (f' --closed-loop-hybrid {args.closed_loop_hybrid}' if args.closed_loop_hybrid else '')
         + (f' --closed-loop-force {args.closed_loop_force}' if args.closed_loop_force else '')
         + '` from two `clamp validate` runs '
         '(commands below; scratch folders, reports/validation is untouched). Columns: **validate (force)** = '
         'reports/validation/split_S (the committed run, search + joint refit on the force F = p_A A_A - p_B A_B); '
         '**validate (pressures)** = this branch (search + joint refit on p_A and p_B); **twin_pressure_refit** = '
         'reports/stock_replica/pressure_twin/split_S (the force-fitted file with only the changeover and the droop '
         'refitted on the pressures). validate (force) is the `recovery` branch\'s regeneration of reports/validation '
         '(the same conditioning and mechanics as this branch: the criterion is the only difference); '
         'twin_pressure_refit was computed on the earlier conditioning (main 479fd6e), which changes the prepared '
         'velocity the replay is driven by. criterion_compare.md has the four search x refit combinations on this '
         'code.',
         '']
    R = args.runs
    L += ['Commands, in order (the host shared with other jobs; load averages per run below):', '', '```',
          f'.venv/bin/python benchmarks/validate_pressure_report.py --run --runs {R} --out {R}/report',
          f'.venv/bin/python benchmarks/validate_pressure_report.py --runs {R} --hybrid',
          f'nice .venv/bin/python benchmarks/stock_closed_loop.py --model-a {R}/split_A/fitted_model.json '
          f'--model-b {R}/split_B/fitted_model.json --out {R}/closed_loop',
          f'nice .venv/bin/python benchmarks/stock_closed_loop.py --model-a {R}/hybrid_A/fitted_model.json '
          f'--model-b {R}/hybrid_B/fitted_model.json --out {R}/closed_loop_hybrid',
          'nice .venv/bin/python benchmarks/stock_closed_loop.py --model-a reports/validation/split_A/fitted_model.json '
          f'--model-b reports/validation/split_B/fitted_model.json --out {R}/closed_loop_forcefit',
          f'.venv/bin/python benchmarks/validate_pressure_report.py --runs {R} --closed-loop {R}/closed_loop '
          f'--closed-loop-hybrid {R}/closed_loop_hybrid --closed-loop-force {R}/closed_loop_forcefit '
          '--out reports/validation_pressure', '```', '',
          'The twins are copied to split_A/, split_B/ here (fitted_model.json, summary.json).', '']
    for s, r in res['splits'].items():
        L += [f'## Split {s}: fitted on {", ".join(r["fit"])}, held out {", ".join(r["held_out"])}', '']
        run = r['run']
        if run:
            lb = run.get('load_before')
            L += [f'Command: `{run["command"]}` (exit {run["rc"]}); wall {run["wall_s"]:.0f} s'
                  + (f', CPU (user + sys) {run["cpu_s"]:.0f} s' if run.get('cpu_s') else '') + '; load average '
                  '(1/5/15 min) ' + (f'before {"/".join(f"{x:.1f}" for x in lb)}, ' if lb else '')
                  + f'after {"/".join(f"{x:.1f}" for x in run["load_after"])} on {run["cpus"]} cores.', '']
        L += [f'Criterion: {r["criterion"]}', '', '| parameter | validate (force) | validate (pressures) | 1-sigma '
              '(pressures) | twin_pressure_refit |', '|---|---|---|---|---|']
        th = r['theta']
        for k in KEYS:
            vals = [th[c].get(k) for c in ('validate_force', 'validate_pressures', 'twin_pressure_refit')]
            if all(v is None for v in vals):
                continue
            L.append(f'| {k} | {fmt(vals[0])} | {fmt(vals[1])} | {fmt(r["stderr"].get(k))} | {fmt(vals[2])} |')
        L += ['', 'Held-out chamber pressure RMS over the fit mask [bar], p_A / p_B (open-loop replay on the '
              'measured motion and command):', '',
              '| recording | untuned | validate (force) | validate (pressures) | twin_pressure_refit |',
              '|---|---|---|---|---|']
        for rid, v in list(r['heldout_pressure_rms_bar'].items()) + [('**all held out**',
                                                                     {k: [x['p_a_bar'], x['p_b_bar']] for k, x in
                                                                      r['heldout_pressure_rms_bar_all'].items()})]:
            L.append(f'| {rid} | ' + ' | '.join(f'{v[c][0]:.2f} / {v[c][1]:.2f}' for c in
                                                ('untuned', 'validate_force', 'validate_pressures',
                                                 'twin_pressure_refit')) + ' |')
        f = r['heldout_force_rms_n']
        L += ['', f'Held-out hydraulic force RMS [kN]: untuned {f["untuned"] / 1e3:.2f}, validate (force) '
              f'{f["validate_force"] / 1e3:.2f}, validate (pressures) {f["validate_pressures"] / 1e3:.2f} (the force '
              'is no longer what is minimised; it is expected to move a little).', '']
        if r['trade_offs']:
            L += ['Hydraulic trade-offs (|correlation| > 0.8): ' + '; '.join(
                f'{t["a"]} vs {t["b"]} {t["correlation"]:+.2f}' for t in r['trade_offs']), '']
        st = r['timing']['stages_s']
        cpu = r['timing'].get('stages_cpu_s') or {}
        frac = (run['cpu_s'] / run['wall_s']) if run and run.get('cpu_s') and not cpu else None
        L += [f'Wall time per stage [s] (validate\'s own `timing`; total {r["timing"]["total_s"]:.0f} s, target '
              f'< {WALL_TARGET_S:.0f} s on a quiet host). CPU per stage: validate\'s `stages_cpu_s` when the run has '
              'it, otherwise the wall time times the run\'s CPU share (CPU / wall, an estimate):', '',
              '| stage | wall s | CPU s |', '|---|---|---|']
        L += [f'| {k} | {v:.1f} | ' + (f'{cpu[k]:.1f}' if k in cpu else (f'~{v * frac:.1f}' if frac else '-')) + ' |'
              for k, v in st.items()]
        L.append('')
    for key, title, note in (
            ('closed_loop', 'Closed loop (issue 13 must-show 1) on the new twins',
             'benchmarks/stock_closed_loop.py with `--model-a RUNS/split_A/fitted_model.json --model-b '
             'RUNS/split_B/fitted_model.json` (each recording on the twin of the split that held it out); its '
             'report is copied to closed_loop/ (closed_loop.md, .json, .png).'),
            ('closed_loop_hybrid', 'DIAGNOSTIC: closed loop on the hybrid twins (committed mechanics, new hydraulic)',
             'The same benchmark with `--model-a RUNS/hybrid_A/fitted_model.json --model-b RUNS/hybrid_B/...` '
             '(`validate_pressure_report.py --hybrid`, written before the `recovery` merge regenerated '
             'reports/validation): the mechanics and thesis-actuator effects of reports/validation/split_S at main '
             '479fd6e (the earlier conditioning; each file\'s provenance `derived_from` names it with its sha256) with '
             'the hydraulic effects of this run, to separate the hydraulic refit from the mechanics the merged branch '
             'fits; copied to closed_loop_hybrid/.'),
            ('closed_loop_force', 'For comparison: closed loop on the force-fitted twins (reports/validation/split_S)',
             'The same benchmark with `--model-a reports/validation/split_A/fitted_model.json --model-b '
             'reports/validation/split_B/fitted_model.json`: validate\'s force fit with the same conditioning and '
             'mechanics as this branch (the `recovery` regeneration); copied to closed_loop_force/.')):
        cl = res.get(key)
        if not cl:
            continue
        L += [f'## {title}', '', note, '']
        recs = cl['recordings']
        keys = sorted({k for rr in recs.values() for k in rr['checks']})
        L += ['| check | ' + ' | '.join(recs) + ' |', '|---' * (len(recs) + 1) + '|']
        n_met = n_all = 0
        for k in keys:
            cells = []
            for rr in recs.values():
                c = rr['checks'].get(k)
                n_all += 1
                if c is None:
                    cells.append('not reached')
                    continue
                n_met += bool(c['met'])
                if 'rms' in c:
                    cells.append(f'{c["rms"]:.4g} {"met" if c["met"] else "**MISSED**"}')
                else:
                    extra = f' ({c["rel"] * 100:+.1f} %)' if 'rel' in c else f' ({c["diff"]:+.4f})'
                    cells.append(f'{c["twin"]:.4g}{extra} {"met" if c["met"] else "**MISSED**"}')
            L.append(f'| {k} | ' + ' | '.join(cells) + ' |')
        fails = {rid: rr['failure'] for rid, rr in recs.items() if rr.get('failure')}
        L += ['', f'{n_met} of {n_all} checks met' + (f'; failures: {fails}' if fails else '') + '.', '']
    path.write_text('\n'.join(L) + '\n')


def plot(path: Path, res: dict):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    labs = ('untuned', 'validate_force', 'validate_pressures', 'twin_pressure_refit')
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, ch, name in ((axes[0], 0, 'p_A'), (axes[1], 1, 'p_B')):
        rows = [(s, rid, v) for s, r in res['splits'].items() for rid, v in r['heldout_pressure_rms_bar'].items()]
        x = np.arange(len(rows))
        for i, lab in enumerate(labs):
            ax.bar(x + (i - 1.5) * 0.2, [v[lab][ch] for _, _, v in rows], 0.2, label=lab.replace('_', ' '))
        ax.set_xticks(x, [f'{rid}\n(twin {s})' for s, rid, _ in rows])
        ax.set_ylabel(f'held-out {name} RMS [bar]')
        ax.set_title(f'{name}: replay on the measured motion, held-out recordings', fontsize=10)
        ax.grid(axis='y', alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
