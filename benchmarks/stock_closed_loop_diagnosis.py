#!/usr/bin/env python3
"""Why the stock replica's closed loop on the fitted twin misses the recording: twin vs recorded per phase.

    .venv/bin/python benchmarks/stock_closed_loop_diagnosis.py [M01] [--out reports/stock_replica/closed_loop]
                                                               [--model FILE]

For one recording (default M01, on the twin it was not fitted on, as benchmarks/stock_closed_loop.py) three
runs are compared with the recording, over the position (closing / opening) or the time (clamping, hold):

* ``closed``: the replica in closed loop on the twin (what stock_closed_loop.py judges);
* ``open``: the twin driven open loop by the recorded valve command and differential (row k applied from
  tick k+1, io_timing): its speed and pressures at the same command isolate the plant (the twin) from the
  controller rules;
* ``fed``: the replica fed the recorded samples (stock.replay), the controller alone.

Tables (diagnosis_tables.md, generated): per phase segment the mean and RMS of twin - recorded for p_A, p_B, the
force p_A A_A - p_B A_B and the "common" pressure (p_A A_A + p_B A_B) / (A_A + A_B) (a static offset of the
return line moves both chambers together, a force error moves them apart); the speed, valve command and
pressures at 0.41 / 0.27 m; the valve command needed for the recorded speed; and the steady stretches.
Plots: diagnosis_<rid>.png (p_A, p_B, v, valve over position per phase).
Analysis tool: it prints what it finds; the reported result stays stock_closed_loop.py's.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_closed_loop import FITTED_ON_A, MEASUREMENTS, MODEL_A, MODEL_B, ROOT, run_twin  # noqa: E402

from clamp_analysis.measurement import load_measurement  # noqa: E402
from clamp_controller.params import ControllerParams  # noqa: E402
from clamp_controller.stock import replay, sidecar_values  # noqa: E402
from clamp_harness.scenarios import RunOptions, node_values  # noqa: E402
from clamp_plant.build import build_plant  # noqa: E402
from clamp_reference.params import from_sidecar_profile  # noqa: E402

A_A = np.pi / 4 * 0.17 ** 2
A_B = A_A - np.pi / 4 * 0.1202 ** 2
SEGMENTS = ('closing diff on', 'closing diff off', 'clamping', 'hold', 'easing', 'opening')


def speed(q, half=10):
    """|dq/dt| from a line through the positions +-half rows (the benchmark's speed)."""
    q = np.asarray(q, float)
    n = q.size
    v = np.full(n, np.nan)
    t = np.arange(-half, half + 1) * 1e-3
    tt = t @ t
    for k in range(half, n - half):
        v[k] = (q[k - half:k + half + 1] @ t) / tt
    return v


def opts_for(meas, model, overrides=None):
    sc = meas.sidecar
    ov = {'plant': {'fitted_model': str(model)}, 'reference': from_sidecar_profile(sc['profile']),
          'controller': sidecar_values(sc)}
    for node, d in (overrides or {}).items():
        ov.setdefault(node, {}).update(d)
    return RunOptions(mold_mass_kg=meas.mold_mass_kg, clamp_percent=meas.clamp_percent, actuator='hydraulic',
                      max_duration_s=meas.n_samples / 1000.0 + 2.0, overrides=ov)


def open_loop(meas, model, stop=None):
    """The twin driven by the recorded valve command and differential (row k applied over tick k+1 -> k+2)."""
    values = node_values('cycle', opts_for(meas, model))
    pv = dict(values['plant'])
    pv['initial_position_m'] = float(meas.crosshead_position_m[0])
    plant = build_plant(pv)
    n = meas.n_samples if stop is None else stop
    u = np.concatenate([[0.0], meas.valve_command_v[:n - 1]])
    d = np.concatenate([[bool(meas.differential_on[0])], meas.differential_on[:n - 1]])
    out = {k: np.empty(n) for k in ('q', 'v', 'p_a', 'p_b')}
    for k in range(n):       # row k: the state at t_k (sampled by the rack at tick k)
        o = plant.output
        out['q'][k], out['v'][k] = o.crosshead_position_m, -o.crosshead_velocity_mps
        out['p_a'][k], out['p_b'][k] = o.p_a_pa / 1e5, o.p_b_pa / 1e5
        plant.step(float(u[k]), bool(d[k]))
    return out


def segments(phase, diff):
    ph = np.asarray(phase)
    diff = np.asarray(diff, bool)
    seg = np.array(ph, dtype=object)
    seg[(ph == 'closing') & diff] = 'closing diff on'
    seg[(ph == 'closing') & ~diff] = 'closing diff off'
    return seg


def at_position(q, sig, x, closing_rows):
    k = np.flatnonzero((q <= x) & closing_rows)
    return (int(k[0]), float(sig[k[0]])) if k.size else (None, np.nan)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('recording', nargs='?', default='M01')
    ap.add_argument('--measurements', type=Path, default=MEASUREMENTS)
    ap.add_argument('--model', type=Path, default=None, help='twin (default: the split not fitted on it)')
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'stock_replica' / 'closed_loop')
    args = ap.parse_args(argv)
    rid = args.recording
    meas = load_measurement(args.measurements / f'{rid}.csv')
    model = args.model or (MODEL_B if rid in FITTED_ON_A else MODEL_A)
    n = meas.n_samples
    rec = {'q': meas.crosshead_position_m, 'p_a': meas.p_a_pa / 1e5, 'p_b': meas.p_b_pa / 1e5,
           'u': meas.valve_command_v}
    rec['v'] = speed(rec['q'])
    seg = segments(meas.phase, meas.differential_on)
    print(f'{rid} on {model}: closed loop ...', flush=True)
    twin, failure, _ = run_twin(meas, model)
    m = min(n, twin['position_m'].size)
    cl = {'q': twin['position_m'][:m], 'p_a': twin['p_a_bar'][:m], 'p_b': twin['p_b_bar'][:m],
          'u': twin['valve_v'][:m]}
    cl['v'] = speed(cl['q'])
    cl_seg = segments(twin['phase'][:m], twin['differential_on'][:m])
    print('open loop ...', flush=True)
    ol = open_loop(meas, model)
    ol['v_true'] = ol['v']
    ol['v'] = speed(ol['q'])
    print('replica fed the recorded samples ...', flush=True)
    params = ControllerParams(sidecar_values(meas.sidecar))
    fed = np.asarray(replay(params, meas.crosshead_position_m, meas.reference_velocity_mps, meas.phase,
                            meas.differential_on))
    lines = [f'# Diagnosis tables: {rid}, twin {model.relative_to(ROOT) if model.is_relative_to(ROOT) else model}',
             '', f'Generated by `.venv/bin/python benchmarks/stock_closed_loop_diagnosis.py {rid}`. '
             'closed = replica in closed loop on the twin, open = twin driven by the recorded valve command, '
             'rec = recording. Pressures in bar; "force" = (p_A A_A - p_B A_B) / A_B in bar of B; '
             '"common" = (p_A A_A + p_B A_B) / (A_A + A_B).', '']
    if failure:
        lines += [f'closed loop failure: {failure}', '']

    def derived(d):
        return {'force': (d['p_a'] * A_A - d['p_b'] * A_B) / A_B,
                'common': (d['p_a'] * A_A + d['p_b'] * A_B) / (A_A + A_B)}

    # 1. per-segment pressure errors, closed loop (by row: the closed loop's own phases) and open loop
    lines += ['## Pressure error per phase segment (twin - recorded, mean / RMS, bar)', '',
              '| segment | rows | run | p_A mean | p_A RMS | p_B mean | p_B RMS | force mean | force RMS | '
              'common mean | common RMS |', '|---|---|---|---|---|---|---|---|---|---|---|']
    rd = derived(rec)
    for run, d, sg in (('closed', cl, seg[:m]), ('open', ol, seg)):
        dd = derived(d)
        k_all = min(d['p_a'].size, n)
        for s in SEGMENTS:
            rows = np.flatnonzero(sg[:k_all] == s)
            if run == 'open' and s not in ('closing diff on', 'closing diff off'):
                continue          # open loop drifts in position after the closing: judged over the closing only
            if not rows.size:
                continue
            cells = []
            for key, a, b in (('p_a', d['p_a'], rec['p_a']), ('p_b', d['p_b'], rec['p_b']),
                              ('force', dd['force'], rd['force']), ('common', dd['common'], rd['common'])):
                e = a[rows] - b[rows]
                e = e[np.isfinite(e)]
                cells += [f'{e.mean():+.1f}', f'{np.sqrt(np.mean(e * e)):.1f}']
            lines.append(f'| {s} | {rows.size} | {run} | ' + ' | '.join(cells) + ' |')
    # RMS share of the closed loop's p_A / p_B by segment
    lines += ['', '## Share of the closed loop\'s p_A / p_B mean-square error by phase segment', '',
              '| segment | p_A share | p_B share | p_A RMS without it | p_B RMS without it |', '|---|---|---|---|---|']
    e_a = cl['p_a'] - rec['p_a'][:m]
    e_b = cl['p_b'] - rec['p_b'][:m]
    ok = np.isfinite(e_a) & np.isfinite(e_b)
    tot_a, tot_b = np.sum(e_a[ok] ** 2), np.sum(e_b[ok] ** 2)
    for s in SEGMENTS:
        r = ok & (seg[:m] == s)
        w = ok & ~r
        lines.append(f'| {s} | {np.sum(e_a[r] ** 2) / tot_a:.0%} | {np.sum(e_b[r] ** 2) / tot_b:.0%} | '
                     f'{np.sqrt(np.mean(e_a[w] ** 2)):.1f} | {np.sqrt(np.mean(e_b[w] ** 2)):.1f} |')
    # 2. at the zone positions
    lines += ['', '## At the zone positions while closing', '',
              '| q [m] | run | row | speed [m/s] | valve [V] | p_A | p_B |', '|---|---|---|---|---|---|---|']
    cl_closing = np.asarray(twin['phase'][:m]) == 'closing'
    rec_closing = np.asarray(meas.phase) == 'closing'
    for x in (0.75, 0.6, 0.5, 0.45, 0.41, 0.35, 0.27):
        for run, d, cr, uu in (('rec', rec, rec_closing, rec['u']), ('closed', cl, cl_closing, cl['u']),
                               ('open', ol, rec_closing, rec['u'])):
            k, _ = at_position(d['q'], d['q'], x, cr[:d['q'].size])
            if k is None:
                continue
            u_cell = f'{uu[k]:.2f}' if run != 'open' else f'{uu[max(k - 1, 0)]:.2f} (rec)'
            lines.append(f'| {x} | {run} | {k} | {d["v"][k]:.3f} | {u_cell} | {d["p_a"][k]:.1f} | '
                         f'{d["p_b"][k]:.1f} |')
    # 3. closed-loop speed error vs position bins (closing) for the three runs
    lines += ['', '## Speed over position while closing (m/s; the open loop has the recorded command)', '',
              '| q bin [m] | v_ref rec | rec | closed | open | closed - rec | open - rec |', '|---|---|---|---|---|---|---|']
    vref_rec = -meas.reference_velocity_mps
    for lo, hi in ((1.2, 1.0), (1.0, 0.75), (0.75, 0.6), (0.6, 0.5), (0.5, 0.45), (0.45, 0.41), (0.41, 0.35),
                   (0.35, 0.27), (0.27, 0.1)):
        vals = []
        for d, cr in ((rec, rec_closing), (cl, cl_closing), (ol, rec_closing)):
            k = np.flatnonzero((d['q'] <= lo) & (d['q'] > hi) & cr[:d['q'].size])
            vals.append(np.nanmean(d['v'][k]) if k.size else np.nan)
        kr = np.flatnonzero((rec['q'] <= lo) & (rec['q'] > hi) & rec_closing)
        lines.append(f'| {lo}-{hi} | {np.mean(vref_rec[kr]):.3f} | {vals[0]:.3f} | {vals[1]:.3f} | {vals[2]:.3f} | '
                     f'{vals[1] - vals[0]:+.3f} | {vals[2] - vals[0]:+.3f} |')
    # 4. the controller alone
    e = fed - meas.valve_command_v
    lines += ['', f'Replica fed the recorded samples: valve RMS {np.sqrt(np.mean(e * e)):.4f} V over the recording.',
              '']
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / 'diagnosis_tables.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    plot(out / f'diagnosis_{rid}.png', rid, rec, cl, ol, seg, cl_seg, m)
    print(f'wrote {out}/diagnosis_tables.md, diagnosis_{rid}.png')
    return 0


def plot(path, rid, rec, cl, ol, seg, cl_seg, m):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = (('v', 'speed |v| [m/s]'), ('u', 'valve [V]'), ('p_a', 'p_A [bar]'), ('p_b', 'p_B [bar]'))
    cols = (('closing', ('closing diff on', 'closing diff off'), 'q'), ('clamping + hold', ('clamping', 'hold'), 't'),
            ('easing + opening', ('easing', 'opening'), 'q'))
    fig, axes = plt.subplots(len(rows), len(cols), figsize=(15, 12), squeeze=False)
    for c, (title, segs, xaxis) in enumerate(cols):
        for r, (key, label) in enumerate(rows):
            ax = axes[r, c]
            for name, d, sg, style in (('recorded', rec, seg, dict(lw=1.2, color='k')),
                                       ('closed loop (replica on twin)', cl, cl_seg, dict(lw=1.0, color='C1')),
                                       ('open loop (twin, recorded valve)', ol, seg, dict(lw=0.8, color='C0'))):
                if key not in d or (name.startswith('open') and c > 0):
                    continue
                k = np.flatnonzero(np.isin(sg[:d['q'].size], segs))
                if not k.size:
                    continue
                x = d['q'][k] if xaxis == 'q' else k * 1e-3
                ax.plot(x, d[key][k], label=name, **style)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if xaxis == 'q' and c == 0:
                ax.invert_xaxis()
                for xz in (0.41, 0.27):
                    ax.axvline(xz, color='grey', ls=':', lw=0.8)
        axes[0, c].set_title(f'{rid}: {title}')
        axes[-1, c].set_xlabel('position q [m]' if xaxis == 'q' else 't [s]')
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
