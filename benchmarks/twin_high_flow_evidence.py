#!/usr/bin/env python3
"""Which effect the fitted twin lacks at high flow (M02) and in the oil column's damping (M03): the measured
residuals, for the twins before and after the pump droop / piston leakage candidates (issue 13 must-show 1).

    .venv/bin/python benchmarks/twin_high_flow_evidence.py [--before-a F] [--before-b F] [--out DIR]

Two pieces of evidence, each for the "before" twins (the fitted-model files given; by default the copies of the
previous fit kept in --out) and the "after" twins (reports/validation/split_A|B/fitted_model.json):

1. Chamber pressure residual against the pump flow. The hydraulic channel's replay (clamp_analysis.hydraulic_channel,
   what `clamp validate` fits) on the measured motion and recorded valve command of every recording, on the twin it
   is held out from (M02, M04: split A's; M01, M03, M05: split B's); the residual measured - replayed p_A, p_B
   binned by the pump flow the measured motion needs (closing: (A_A - A_B)|v| with the differential, A_A|v|
   without; opening: A_B v). A supply pressure that falls with the pump flow (a compensator droop) shows as both
   residuals falling with the flow, at every valve opening.
2. The oil column's ringing after the differential switch: the twin driven open loop by the recorded valve
   command and differential (stock_closed_loop_diagnosis.open_loop), the speed (line through +-10 ms) over the
   stretch 0.33 .. 0.22 m of the closing, its standard deviation about a 60 ms running mean (the ~11 Hz ringing),
   recorded against the twin; for M03 also the twin with the piston leakage G set to a few values on top.

Writes twin_high_flow.md (tables) and twin_high_flow.png (residual vs pump flow; M03 speed over position) to --out.
"""
import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_closed_loop import MEASUREMENTS  # noqa: E402
from stock_closed_loop import VALIDATE_MODEL_A as MODEL_A, VALIDATE_MODEL_B as MODEL_B  # noqa: E402
from stock_closed_loop_diagnosis import open_loop, plant_values, speed  # noqa: E402

from clamp_analysis import hydraulic_channel as hc  # noqa: E402
from clamp_analysis.measurement import load_measurement  # noqa: E402
from clamp_analysis.residuals import delayed, prepare  # noqa: E402
from clamp_plant.build import build_plant  # noqa: E402
from clamp_plant.spec import MachineSpec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / 'reports' / 'validation' / 'twin_high_flow'
HELD_OUT_FROM = {'M01': 'B', 'M02': 'A', 'M03': 'B', 'M04': 'A', 'M05': 'B'}
FLOW_EDGES_LPM = (0, 120, 240, 360, 480, 600, 720, 840, 960)
RING_STRETCH_M = (0.33, 0.22)
LEAKAGE_SCAN = (1e-11, 3e-11, 1e-10)
KEY_LEAK = 'leakage_conductance_m3_per_s_pa'


def theta_of(model: Path) -> dict:
    """The hydraulic channel's parameters (hydraulic_channel keys) of a fitted-model file."""
    th = {}
    for e in json.loads(model.read_text())['effects']:
        if e.get('actuator') != 'hydraulic':
            continue
        th.update(e.get('hydraulic_parameters') or {})
        sc = e.get('spec_changes') or {}
        if 'hydraulics.valve_flow_scale' in sc:
            th['flow_scale'] = sc['hydraulics.valve_flow_scale']
        if 'hydraulics.pump_max_flow_m3s' in sc:
            th['pump_max_flow_m3s'] = sc['hydraulics.pump_max_flow_m3s']
        if e.get('class') == 'TransportDelay':
            th['extra_delay_s'] = e['parameters']['delay_steps'] * 1e-3
        if e.get('class') == 'ValveDeadband':
            th['deadband_v'] = e['parameters']['deadband_v']
    return th


def pressure_residual_bins(spec, preps, models):
    """{'closing'|'opening': [(flow bin, n, mean res p_A, mean res p_B, share at full opening)]} in bar."""
    a_a, a_b = spec.cylinder.area_a_m2, spec.cylinder.area_b_m2
    acc = {kind: np.zeros((len(FLOW_EDGES_LPM) - 1, 4)) for kind in ('closing', 'opening')}
    for p in preps:
        params, kw = hc._kwargs(theta_of(models[HELD_OUT_FROM[p.recording_id]]))
        _, pa, pb = hc.replay(p, spec, params, **kw)
        u = delayed(p.valve_v, p.command_delay).astype(float)
        dif = delayed(np.asarray(p.differential_on, bool), p.command_delay)
        v = p.v_mps
        ra, rb = (p.p_a_pa - pa) / 1e5, (p.p_b_pa - pb) / 1e5
        for kind, sel, flow in (('closing', p.mask & (v < -0.02) & (u > 0.5), np.where(dif, a_a - a_b, a_a) * -v),
                                ('opening', p.mask & (v > 0.02) & (u < -0.5), a_b * v)):
            lpm = flow * 6e4
            for i in range(len(FLOW_EDGES_LPM) - 1):
                s = sel & (lpm >= FLOW_EDGES_LPM[i]) & (lpm < FLOW_EDGES_LPM[i + 1])
                acc[kind][i] += (s.sum(), ra[s].sum(), rb[s].sum(), (np.abs(u[s]) >= 9.99).sum())
    out = {}
    for kind, a in acc.items():
        out[kind] = [(f'{FLOW_EDGES_LPM[i]}-{FLOW_EDGES_LPM[i + 1]}', int(n), sa / n, sb / n, f / n)
                     for i, (n, sa, sb, f) in enumerate(a) if n >= 20]
    return out


def ringing(q, lo_hi=RING_STRETCH_M, stop=None):
    """(std of the speed about its 60 ms running mean [m/s], speed trace, rows) over the closing stretch."""
    q = np.asarray(q if stop is None else q[:stop], float)
    v = speed(q)
    hi, lo = lo_hi[0], lo_hi[1]
    k0 = int(np.flatnonzero(q <= hi)[0])
    k1 = int(np.flatnonzero(q <= lo)[0])
    w = 61
    mean = np.convolve(v, np.ones(w) / w, mode='same')
    rows = np.arange(k0, k1)
    return float(np.std(v[rows] - mean[rows])), v, rows


def with_leakage(model: Path, g: float, out_dir: Path) -> Path:
    """DIAGNOSTIC: a copy of a fitted-model file with the piston leakage G on top (replacing a fitted one)."""
    doc = json.loads(model.read_text())
    doc['effects'] = [e for e in doc['effects'] if KEY_LEAK not in (e.get('hydraulic_parameters') or {})]
    doc['effects'].append({'name': 'piston_leakage', 'category': 'hydraulic_compliance', 'channel': 'actuator',
                           'actuator': 'hydraulic', 'class': None, 'parameters': {KEY_LEAK: g},
                           'fitted_parameters': {}, 'uncertainty': {}, 'hydraulic_parameters': {KEY_LEAK: g}})
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'diagnostic_{model.parent.name}_leakage_{g:g}.json'
    path.write_text(json.dumps(doc, indent=1) + '\n')
    return path


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', default=str(DEFAULT_OUT))
    ap.add_argument('--before-a', default=None, help='fitted-model file of split A before (default OUT/before_split_A.json)')
    ap.add_argument('--before-b', default=None)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    before = {'A': Path(a.before_a or out / 'before_split_A.json'), 'B': Path(a.before_b or out / 'before_split_B.json')}
    for s, src in before.items():            # keep a copy of the "before" files beside the report
        dst = out / f'before_split_{s}.json'
        if src.resolve() != dst.resolve():
            shutil.copyfile(src, dst)
            before[s] = dst
    after = {'A': MODEL_A, 'B': MODEL_B}
    spec = MachineSpec.load()
    meas = {r: load_measurement(MEASUREMENTS / f'{r}.csv', spec) for r in HELD_OUT_FROM}
    preps = [prepare(m, spec) for m in meas.values()]
    res = {}
    for label, models in (('before', before), ('after', after)):
        print(f'twin_high_flow_evidence: pressure residuals, {label}', file=sys.stderr)
        res[label] = {'bins': pressure_residual_bins(spec, preps, models),
                      'theta': {s: theta_of(m) for s, m in models.items()}}
    ring = {}
    for rid, m in meas.items():
        stop = int(np.flatnonzero(np.asarray(m.phase) == 'clamping')[0]) + 50
        rec, v_rec, rows = ringing(m.crosshead_position_m, stop=stop)
        ring[rid] = {'recorded': rec}
        for label, models in (('before', before), ('after', after)):
            model = models[HELD_OUT_FROM[rid]]
            ol = open_loop(m, build_plant(plant_values(m, model)), stop=stop)
            ring[rid][label] = ringing(ol['q'])[0]
            if rid == 'M03':
                ring[rid][f'{label}_q'] = ol['q']
        ring[rid]['recorded_trace'] = (v_rec, rows)
        print(f'  {rid} ringing: recorded {rec:.4f}, before {ring[rid]["before"]:.4f}, '
              f'after {ring[rid]["after"]:.4f} m/s', file=sys.stderr)
    m3 = meas['M03']
    stop = int(np.flatnonzero(np.asarray(m3.phase) == 'clamping')[0]) + 50
    scan = []
    for g in LEAKAGE_SCAN:
        model = with_leakage(before[HELD_OUT_FROM['M03']], g, out)
        ol = open_loop(m3, build_plant(plant_values(m3, model)), stop=stop)
        scan.append((g, ringing(ol['q'])[0]))
        model.unlink()
    switch = switch_window(spec, preps[list(meas).index('M03')], after[HELD_OUT_FROM['M03']])
    write(out, res, ring, scan, before, switch)
    plot(out / 'twin_high_flow.png', res, ring, m3)
    print(f'wrote {out / "twin_high_flow.md"}, {out / "twin_high_flow.png"}', file=sys.stderr)


def switch_window(spec, p, model):
    """M03 after the differential switch, hydraulic channel replay on the twin it is held out from: rows every
    10 ms from the switch (q, v, command, measured / replayed p_A, p_B, the pump flow the motion needs)."""
    params, kw = hc._kwargs(theta_of(model))
    _, pa, pb = hc.replay(p, spec, params, **kw)
    u = delayed(p.valve_v, p.command_delay)
    d = delayed(np.asarray(p.differential_on, bool), p.command_delay)
    k0 = int(np.flatnonzero(~d & (np.arange(d.size) > 100))[0])
    rows = []
    for k in range(k0, min(k0 + 140, d.size), 10):
        q_need = (spec.cylinder.area_a_m2 if not d[k] else spec.cylinder.area_a_m2 - spec.cylinder.area_b_m2) \
            * abs(p.v_mps[k])
        rows.append((k - k0, p.q_m[k], p.v_mps[k], u[k], p.p_a_pa[k] / 1e5, pa[k] / 1e5, p.p_b_pa[k] / 1e5,
                     pb[k] / 1e5, q_need * 6e4))
    return rows


def write(out, res, ring, scan, before, switch):
    L = ['# The fitted twin at high flow and in the oil column: residual -> missing effect', '',
         'Generated by `.venv/bin/python benchmarks/twin_high_flow_evidence.py` (complete). "before": the fitted '
         'models of the previous fit (copies: before_split_A.json, before_split_B.json); "after": '
         'reports/validation/split_A|B/fitted_model.json. Each recording on the twin it is held out from (M02, M04: '
         'split A; M01, M03, M05: split B).', '', '## Hydraulic parameters of the twins (hydraulic channel)', '']
    for label in ('before', 'after'):
        for s, th in res[label]['theta'].items():
            L.append(f'- {label} split_{s}: ' + ', '.join(f'{k} = {v:.4g}' for k, v in th.items()))
    L += ['', '## 1. Chamber pressure residual (measured - replayed) against the pump flow', '',
          'The hydraulic channel replayed on the measured motion and recorded command (what `clamp validate` fits). '
          'Mean residual per pump-flow bin over every recording, in bar; "full" = share of the rows at full '
          'valve opening (|u| >= 9.99 V).', '']
    for kind in ('closing', 'opening'):
        L += [f'### {kind}', '', '| pump flow [l/min] | rows | full | p_A before | p_B before | p_A after | p_B after |',
              '|---|---|---|---|---|---|---|']
        after = {b[0]: b for b in res['after']['bins'][kind]}
        for b in res['before']['bins'][kind]:
            x = after.get(b[0], (None, 0, float('nan'), float('nan'), 0))
            L.append(f'| {b[0]} | {b[1]} | {b[4]:.2f} | {b[2]:+.2f} | {b[3]:+.2f} | {x[2]:+.2f} | {x[3]:+.2f} |')
        L.append('')
    L += ['## 2. The oil column ringing over 0.33 .. 0.22 m of the closing (after the differential switch)', '',
          'Standard deviation of the speed about its 60 ms running mean [m/s]; the twin open loop on the recorded '
          'command and differential.', '', '| recording | recorded | twin before | twin after |', '|---|---|---|---|']
    for rid, r in ring.items():
        L.append(f'| {rid} | {r["recorded"]:.4f} | {r["before"]:.4f} | {r["after"]:.4f} |')
    L += ['', f'M03 on the "before" twin (split B) with the piston leakage G on top (diagnostic, not fitted):', '',
          '| G [m^3/(s Pa)] | G [l/min per bar] | ringing [m/s] |', '|---|---|---|',
          f'| 0 | 0 | {ring["M03"]["before"]:.4f} |']
    for g, s in scan:
        L.append(f'| {g:g} | {g * 6e4 * 1e5:.3g} | {s:.4f} |')
    L += ['', '## 3. M03 after the differential switch (hydraulic channel replay, the twin it is held out from, '
          'after)', '', f'Pump maximum flow {MachineSpec.load().hydraulics.pump_max_flow_m3s * 6e4:.0f} l/min. "pump flow needed": '
          'A_A |v| with the differential off (what B still returns to the pump line through the changeover, '
          'tau ~ 0.06 s, is not subtracted: an upper bound in the first ~100 ms).', '',
          '| t from switch [ms] | q [m] | v [m/s] | command [V] | p_A measured / replayed [bar] | '
          'p_B measured / replayed [bar] | pump flow needed [l/min] |', '|---|---|---|---|---|---|---|']
    for r in switch:
        L.append(f'| {r[0]:+d} | {r[1]:.3f} | {r[2]:+.3f} | {r[3]:+.2f} | {r[4]:.1f} / {r[5]:.1f} | '
                 f'{r[6]:.1f} / {r[7]:.1f} | {r[8]:.0f} |')
    L.append('')
    (out / 'twin_high_flow.md').write_text('\n'.join(L) + '\n')


def plot(path, res, ring, m3):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    for ax, kind in zip(axes[:2], ('closing', 'opening')):
        for label, ls in (('before', '-o'), ('after', '--s')):
            b = res[label]['bins'][kind]
            x = [np.mean([float(t) for t in r[0].split('-')]) for r in b]
            ax.plot(x, [r[2] for r in b], ls, color='C0', label=f'p_A {label}')
            ax.plot(x, [r[3] for r in b], ls, color='C1', label=f'p_B {label}')
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_xlabel('pump flow the measured motion needs [l/min]')
        ax.set_ylabel('measured - replayed pressure [bar]')
        ax.set_title(f'{kind}: hydraulic channel residual vs pump flow')
        ax.legend(fontsize=8)
    ax = axes[2]
    q = np.asarray(m3.crosshead_position_m)
    v, rows = ring['M03']['recorded_trace']
    ax.plot(q[rows], v[rows], 'k', label=f'M03 recorded ({ring["M03"]["recorded"]:.4f})')
    for label, c in (('before', 'C3'), ('after', 'C2')):
        qt = np.asarray(ring['M03'][f'{label}_q'])
        std, vt, rt = ringing(qt)
        ax.plot(qt[rt], vt[rt], c, lw=1, label=f'twin {label} ({std:.4f})')
    ax.legend(fontsize=8, title='speed std about 60 ms mean [m/s]', title_fontsize=8)
    ax.set_xlabel('crosshead position [m]')
    ax.set_ylabel('speed [m/s]')
    ax.invert_xaxis()
    ax.set_title('M03 after the differential switch: speed (open loop twin)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
