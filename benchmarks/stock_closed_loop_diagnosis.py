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
Also: the same closed loop on a DIAGNOSTIC twin with a differential changeover (the plant parameter
differential_changeover_time_constant_s, --tau, set in a copy of the model file), an open-loop scan of that
changeover (and of a pure delay) on every recording, and a search of the clamping -> hold switch rule of the
recordings. Plots: diagnosis_<rid>.png (p_A, p_B, v, valve over position per phase).
Analysis tool: it prints what it finds; the reported result stays stock_closed_loop.py's.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_closed_loop import (FITTED_ON_A, MEASUREMENTS, MODEL_A, MODEL_B, ROOT, run_options,  # noqa: E402
                               run_twin, with_changeover)

from clamp_analysis.measurement import load_measurement  # noqa: E402
from clamp_controller.estimators import Stork  # noqa: E402
from clamp_controller.params import ControllerParams  # noqa: E402
from clamp_controller.stock import replay, sidecar_values  # noqa: E402
from clamp_harness.scenarios import node_values  # noqa: E402
from clamp_plant.build import build_plant  # noqa: E402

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
        v[k] = abs(q[k - half:k + half + 1] @ t) / tt
    return v


def plant_values(meas, model):
    values = node_values('cycle', run_options(meas, model))
    pv = dict(values['plant'])
    pv['initial_position_m'] = float(meas.crosshead_position_m[0])
    return pv


class DelayedDifferential:
    """DIAGNOSTIC alternative to the changeover time constant: the twin with the differential command delayed
    (pure delay)."""

    def __init__(self, values, delay_ticks: int):
        self.inner = build_plant(values)
        self.dt_s = self.inner.dt_s
        self.delay = int(delay_ticks)
        self.queue = []
        self.output = self.inner.output

    def step(self, valve_v, differential_on=False):
        self.queue.append(bool(differential_on))
        on = self.queue[max(len(self.queue) - 1 - self.delay, 0)]
        self.output = self.inner.step(valve_v, on)
        return self.output


def changeover_plant(values, tau_s: float):
    """The twin of plant values ``values`` (a fitted model) with the plant's differential changeover time
    constant set to ``tau_s`` (stock_closed_loop.with_changeover: a model copy, in a temporary directory)."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        v = dict(values)
        v['fitted_model'] = str(with_changeover(Path(values['fitted_model']), tau_s, Path(tmp)))
        return build_plant(v)


def open_loop(meas, plant, stop=None):
    """A plant driven by the recorded valve command and differential (row k applied over tick k+1 -> k+2)."""
    n = meas.n_samples if stop is None else stop
    u = np.concatenate([[0.0], meas.valve_command_v[:n - 1]])
    d = np.concatenate([[bool(meas.differential_on[0])], meas.differential_on[:n - 1]])
    out = {k: np.empty(n) for k in ('q', 'p_a', 'p_b')}
    for k in range(n):       # row k: the state at t_k (sampled by the rack at tick k)
        o = plant.output
        out['q'][k] = o.crosshead_position_m
        out['p_a'][k], out['p_b'][k] = o.p_a_pa / 1e5, o.p_b_pa / 1e5
        plant.step(float(u[k]), bool(d[k]))
    return out


def changeover_scan(meas, model, taus=(0.0, 0.03, 0.05, 0.06, 0.07, 0.09), delays_ms=(20, 40, 60)):
    """p_A / p_B RMS (bar) over the recording's differential-off closing rows, open loop on the recorded
    command, for the twin with a first-order changeover tau and with a delayed differential command."""
    seg = segments(meas.phase, meas.differential_on)
    rows = np.flatnonzero(seg == 'closing diff off')
    stop = int(rows[-1]) + 1
    pv = plant_values(meas, model)
    out = []
    for kind, values in [('tau', t) for t in taus] + [('delay', d) for d in delays_ms]:
        plant = changeover_plant(pv, values) if kind == 'tau' else DelayedDifferential(pv, values)
        o = open_loop(meas, plant, stop)
        ea = o['p_a'][rows] - meas.p_a_pa[rows] / 1e5
        eb = o['p_b'][rows] - meas.p_b_pa[rows] / 1e5
        out.append((kind, values, float(np.sqrt(np.mean(ea * ea))), float(np.sqrt(np.mean(eb * eb)))))
    return out


def hold_trigger(measurements):
    """The stock machine's clamping -> hold switch against candidate rules: for each (position signal, velocity
    signal, lead time) the range of the threshold d (q_sig + t_lead v - q_lock <= d at the hold row, > d at every
    clamping row before it) that all recordings allow; and the recorded values at the hold rows."""
    recs = []
    for meas in measurements:
        q = meas.crosshead_position_m
        est = Stork(1e-3, 40.0, 40.0)
        est.reset(float(q[0]))
        q_prev = np.concatenate([[q[0]], q[:-1]])
        v_est = np.array([est.step(float(x)) for x in q_prev])
        ph = np.asarray(meas.phase)
        c, h = int(np.flatnonzero(ph == 'clamping')[0]), int(np.flatnonzero(ph == 'hold')[0])
        q_lock = float(meas.sidecar['profile']['q_lock'])
        recs.append((meas.recording_id, c, h, q_prev, v_est, q_lock))
    found = []
    for t_lead in np.round(np.arange(0.0, 0.0605, 0.001), 4):
        lo, hi = -np.inf, np.inf
        for _, c, h, q_prev, v_est, q_lock in recs:
            pred = q_prev + v_est * t_lead - q_lock
            lo, hi = max(lo, pred[h]), min(hi, float(np.min(pred[c:h])))
        if lo < hi:
            found.append((float(t_lead), lo, hi))
    rows = [(rid, h, q_prev[h], v_est[h], (q_prev[h] - q_lock) / -v_est[h], (q_prev[h - 1] - q_lock) / -v_est[h - 1])
            for rid, c, h, q_prev, v_est, q_lock in recs]
    return found, rows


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
    ap.add_argument('--tau', type=float, default=0.06, help='changeover time constant of the diagnostic twin [s]')
    ap.add_argument('--scan', nargs='*', default=['M01', 'M02', 'M03', 'M04', 'M05'],
                    help='recordings for the open-loop changeover scan and the hold-trigger search')
    args = ap.parse_args(argv)
    rid = args.recording
    meas = load_measurement(args.measurements / f'{rid}.csv')
    model = args.model or (MODEL_B if rid in FITTED_ON_A else MODEL_A)
    n = meas.n_samples
    rec = {'q': meas.crosshead_position_m, 'p_a': meas.p_a_pa / 1e5, 'p_b': meas.p_b_pa / 1e5,
           'u': meas.valve_command_v}
    rec['v'] = speed(rec['q'])
    rec['v_ref'] = np.abs(meas.reference_velocity_mps)
    seg = segments(meas.phase, meas.differential_on)
    print(f'{rid} on {model}: closed loop ...', flush=True)
    twin, failure, _ = run_twin(meas, model)
    m = min(n, twin['position_m'].size)
    cl = {'q': twin['position_m'][:m], 'p_a': twin['p_a_bar'][:m], 'p_b': twin['p_b_bar'][:m],
          'u': twin['valve_v'][:m]}
    cl['v'] = speed(cl['q'])
    cl['v_ref'] = np.abs(twin['v_ref_mps'][:m])
    cl_seg = segments(twin['phase'][:m], twin['differential_on'][:m])
    print(f'closed loop, diagnostic twin (differential changeover {args.tau:g} s) ...', flush=True)
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        twin_c, _, _ = run_twin(meas, with_changeover(model, args.tau, Path(tmp)))
    mc = min(n, twin_c['position_m'].size)
    clc = {'q': twin_c['position_m'][:mc], 'p_a': twin_c['p_a_bar'][:mc], 'p_b': twin_c['p_b_bar'][:mc],
           'u': twin_c['valve_v'][:mc]}
    clc['v'] = speed(clc['q'])
    clc['v_ref'] = np.abs(twin_c['v_ref_mps'][:mc])
    clc_seg = segments(twin_c['phase'][:mc], twin_c['differential_on'][:mc])
    print('open loop ...', flush=True)
    ol = open_loop(meas, build_plant(plant_values(meas, model)))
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
    for run, d, sg in (('closed', cl, seg[:m]), ('open', ol, seg), (f'closed, changeover {args.tau:g} s', clc,
                                                                     seg[:mc])):
        dd = derived(d)
        k_all = min(d['p_a'].size, n)
        for s in SEGMENTS:
            rows = np.flatnonzero(sg[:k_all] == s)
            if run != 'closed' and s not in ('closing diff on', 'closing diff off'):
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
              '| q [m] | run | row | v_ref [m/s] | speed [m/s] | valve [V] | p_A | p_B |',
              '|---|---|---|---|---|---|---|---|']
    cl_closing = np.asarray(twin['phase'][:m]) == 'closing'
    rec_closing = np.asarray(meas.phase) == 'closing'
    for x in (0.75, 0.6, 0.5, 0.45, 0.41, 0.35, 0.27):
        for run, d, cr, uu in (('rec', rec, rec_closing, rec['u']), ('closed', cl, cl_closing, cl['u']),
                               ('open', ol, rec_closing, rec['u']),
                               (f'closed, changeover {args.tau:g} s', clc,
                                np.asarray(twin_c['phase'][:mc]) == 'closing', clc['u'])):
            k, _ = at_position(d['q'], d['q'], x, cr[:d['q'].size])
            if k is None:
                continue
            u_cell = f'{uu[k]:.2f}' if run != 'open' else f'{uu[max(k - 1, 0)]:.2f} (rec)'
            v_ref = f'{d["v_ref"][k]:.3f}' if 'v_ref' in d else '-'
            lines.append(f'| {x} | {run} | {k} | {v_ref} | {d["v"][k]:.3f} | {u_cell} | {d["p_a"][k]:.1f} | '
                         f'{d["p_b"][k]:.1f} |')
    # 3. closed-loop speed error vs position bins (closing) for the three runs
    lines += ['', '## Speed over position while closing (m/s; the open loop has the recorded command)', '',
              '| q bin [m] | v_ref rec | rec | closed | open | closed - rec | open - rec |',
              '|---|---|---|---|---|---|---|']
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
    # 5. open-loop changeover scan over the recordings
    lines += ['## Differential changeover: open loop on the recorded command, p_A / p_B RMS over the '
              'differential-off closing rows (bar)', '',
              'tau: the twin with a first-order changeover of the B discharge (pump line -> tank), '
              'the plant parameter differential_changeover_time_constant_s; delay: the twin with the differential '
              'command delayed. tau 0 = the twin without the changeover.', '',
              '| recording | twin | variant | p_A RMS | p_B RMS |',
              '|---|---|---|---|---|']
    scans = {}
    for sid in args.scan:
        ms = load_measurement(args.measurements / f'{sid}.csv')
        mod = MODEL_B if sid in FITTED_ON_A else MODEL_A
        print(f'changeover scan {sid} ...', flush=True)
        scans[sid] = changeover_scan(ms, mod)
        for kind, value, ra, rb in scans[sid]:
            name = f'tau {value:g} s' if kind == 'tau' else f'delay {value} ms'
            lines.append(f'| {sid} | {mod.parent.name} | {name} | {ra:.1f} | {rb:.1f} |')
    best = {sid: min((r for r in sc if r[0] == 'tau'), key=lambda r: r[2] ** 2 + r[3] ** 2)[1]
            for sid, sc in scans.items()}
    lines += ['', 'Best tau per recording (p_A^2 + p_B^2): ' + ', '.join(f'{k} {v:g} s' for k, v in best.items()), '']
    # 6. clamping -> hold switch
    found, hold_rows = hold_trigger([load_measurement(args.measurements / f'{sid}.csv')
                                     for sid in args.scan])
    lines += ['## Clamping -> hold switch of the recordings', '',
              'Rule searched: hold at the first clamping row k with q_{k-1} + t_lead v_est,k - q_lock <= d '
              '(v_est: the replica\'s estimator fed q_{k-1}, < 0 closing); every t_lead (1 ms grid, 0-60 ms) for '
              'which one d fits all recordings:', '']
    lines += [f'* t_lead {t * 1e3:.0f} ms: d in [{lo * 1e3:.3f}, {hi * 1e3:.3f}) mm'
              for t, lo, hi in found] or ['* none']
    lines += ['', '(t_lead 0 is the position trigger q - q_lock <= d_pos_lock of clamp_reference.)', '',
              '| recording | hold row | q_{k-1} [mm] | v_est [m/s] | '
              '(q_{k-1} - q_lock) / -v_est at the hold row [ms] | the same one row before [ms] |',
              '|---|---|---|---|---|---|']
    for sid, h, qh, vh, ttg, ttg_prev in hold_rows:
        lines.append(f'| {sid} | {h} | {qh * 1e3:.3f} | {vh:.4f} | {ttg * 1e3:.1f} | {ttg_prev * 1e3:.1f} |')
    lines.append('')
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / 'diagnosis_tables.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    plot(out / f'diagnosis_{rid}.png', rid, rec, cl, ol, clc, seg, cl_seg, clc_seg, args.tau)
    print(f'wrote {out}/diagnosis_tables.md, diagnosis_{rid}.png')
    return 0


def plot(path, rid, rec, cl, ol, clc, seg, cl_seg, clc_seg, tau):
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
                                       (f'closed loop, diagnostic twin (changeover {tau:g} s)', clc, clc_seg,
                                        dict(lw=0.9, color='C2', ls='--')),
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
