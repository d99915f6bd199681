#!/usr/bin/env python3
"""Why the closing C2C stops short on the twin: the band corners' die-kiss margin against q_dec1.

    nice .venv/bin/python benchmarks/c2c_dk_coupling.py [--fitted-model reports/validation_current/split_A/fitted_model.json]
        [--mold 0] [--q-dec2 0.4464] [--t-dec1 0.35 0.28] [--q-dec1 0.76 0.73 0.70] [--out reports/hydraulic_tune/dk_coupling.md]

Closing runs on the split-A twin at every corner of the tuner's hydraulic band (friction +-10 % x LSP + mold mass
+-5 % x valve flow +-10 %; the plant on a copy of the model with the valve flow scaled, tune.varied_model_file, the
flow-valve controller on the nominal model, as tune._corner_check runs them), dec1_overlap 1 (the tuner's profile),
q_dec2 fixed: per (t_dec1, q_dec1) the worst corner's die-kiss and mold-protection margins, which corner, and its
speed at q_dec2 (whether the ramp to v_mp has finished there), and over all 8 corners the highest measured p_B
and the lowest measured p_A while the crosshead is above the die-kiss zone (the first deceleration brakes with B
against the pump line: how near the 250 bar port relief it comes, whether A cavitates). Writes a markdown table
(OUT) and a JSON beside it (OUT with .json) and prints it.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DIE_KISS_START_M = 0.27     # the machine spec's die-kiss zone start (pressures judged above it)
DEFAULT_MODEL = ROOT / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'


def one(model: Path, mold: float, t_dec1: float, q_dec1: float, q_dec2: float, folder: Path, friction: float,
        mass: float, flow: float) -> dict:
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.summary import run_trace
    from clamp_harness.tune import measure, varied_model_file
    corner = varied_model_file(model, {'valve_flow': flow, 'spool_lag': 1.0, 'pump_flow': 1.0, 'bulk_modulus': 1.0},
                               folder / 'corner.json')
    ov = {'plant': {'fitted_model': str(corner), 'friction_scale': friction, 'lsp_mass_scale': mass},
          'controller': {'ff_model_file': str(model)},
          'reference': {'dec1_overlap': 1.0, 't_dec1': t_dec1, 'q_dec1': q_dec1, 'q_dec2': q_dec2}}
    r = run_in_process('closing', RunOptions(actuator='hydraulic', mold_mass_kg=mold, overrides=ov))
    s = measure(r, None)
    tr = run_trace(r)
    i = int(np.argmax(tr.q_m <= q_dec2))
    from clamp_io import topics
    analog = r.recording.rows[topics.PLANT_ANALOG.name]
    qa = np.array([p[topics.ANALOG_FIELDS.index('crosshead_position_m')] for _, p in analog])
    pa = np.array([p[topics.ANALOG_FIELDS.index('p_a_pa')] for _, p in analog])
    pb = np.array([p[topics.ANALOG_FIELDS.index('p_b_pa')] for _, p in analog])
    above = qa > DIE_KISS_START_M     # the first deceleration and the mold-protection zone, not the clamping
    return {'t_dec1': t_dec1, 'q_dec1': q_dec1, 'corner': f'friction {friction:g}, mass {mass:g}, valve {flow:g}',
            'mp_mm': 1e3 * s['margins_m']['mold_protection'],
            'dk_mm': 1e3 * s['margins_m']['die_kiss'], 'v_at_q_dec2': float(-tr.v_mps[i]),
            'violations': len(s['limit_violations']), 'duration_s': s['duration_s'],
            'p_b_max_bar': float(pb[above].max()) / 1e5, 'p_a_min_bar': float(pa[above].min()) / 1e5}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fitted-model', type=Path, default=DEFAULT_MODEL)
    ap.add_argument('--mold', type=float, default=0.0)
    ap.add_argument('--q-dec2', type=float, default=0.4464)
    ap.add_argument('--t-dec1', type=float, nargs='+', default=[0.35, 0.28])
    ap.add_argument('--q-dec1', type=float, nargs='+', default=[0.76, 0.73, 0.70])
    ap.add_argument('--corners', choices=('all', 'weak-valve'), default='all',
                    help='weak-valve: only the 4 corners with valve flow -10 %% (where the die-kiss margin binds)')
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'hydraulic_tune' / 'dk_coupling.md')
    a = ap.parse_args(argv)
    if not a.fitted_model.is_file():
        print(f'--fitted-model {a.fitted_model}: no such file', file=sys.stderr)
        return 2
    from clamp_harness.tune import centred_mold_mass_kg
    a.mold = centred_mold_mass_kg(a.mold, 0.05)     # as the tuner runs it: the +5 % corner within the plant's maximum
    load0, t0 = os.getloadavg(), time.perf_counter()
    rows = []
    n_corners = 4 if a.corners == 'weak-valve' else 8
    with tempfile.TemporaryDirectory(prefix='clamp-dk-') as tmp:
        for td in a.t_dec1:
            for q1 in a.q_dec1:
                from clamp_reference.errors import ProfileError
                try:
                    runs = [one(a.fitted_model.resolve(), a.mold, td, q1, a.q_dec2, Path(tmp), f, m, v)
                            for f in (0.9, 1.1) for m in (0.95, 1.05)
                            for v in ((0.9,) if a.corners == 'weak-valve' else (0.9, 1.1))]
                except ProfileError as exc:       # the profile check refuses the points (ramps do not fit)
                    print(f'  t_dec1 {td} q_dec1 {q1}: refused by the profile ({exc})', file=sys.stderr, flush=True)
                    rows.append({'t_dec1': td, 'q_dec1': q1, 'refused': str(exc)})
                    continue
                worst = min(runs, key=lambda r: r['dk_mm'])
                worst['worst_mp_mm'] = min(r['mp_mm'] for r in runs)
                worst['violations'] = sum(r['violations'] for r in runs)
                worst['p_b_max_bar'] = max(r['p_b_max_bar'] for r in runs)
                worst['p_a_min_bar'] = min(r['p_a_min_bar'] for r in runs)
                rows.append(worst)
                print(f'  t_dec1 {td} q_dec1 {q1}: worst dk {worst["dk_mm"]:.1f} mm ({worst["corner"]})',
                      file=sys.stderr, flush=True)
    md = ['# Die-kiss margin at a weak-valve band corner against q_dec1 (the closing C2C\'s binding coupling)', '',
          '`nice .venv/bin/python benchmarks/c2c_dk_coupling.py ' + ' '.join(sys.argv[1:]) + '`', '',
          f'Twin {a.fitted_model}, the {n_corners} corners of the hydraulic band per row, mold {a.mold / 1000:g} t, '
          f'q_dec2 {a.q_dec2} m, dec1_overlap 1; controller on the nominal fitted model. {n_corners * len(rows)} closing runs, '
          f'{time.perf_counter() - t0:.0f} s wall, load average before {load0[0]:.1f}, after {os.getloadavg()[0]:.1f}.',
          '', '| t_dec1 s | q_dec1 m | worst die-kiss corner | its speed at q_dec2 m/s | its die-kiss margin mm | '
          'worst mold-protection margin (any corner) mm | violations (all corners) | its closing s | '
          'max p_B above 0.27 m (any corner) bar | min p_A above 0.27 m (any corner) bar |',
          '|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        if 'refused' in r:
            md.append(f'| {r["t_dec1"]:.2f} | {r["q_dec1"]:.3f} | refused by the profile check: {r["refused"]} |'
                      + ' |' * 7)
            continue
        md.append(f'| {r["t_dec1"]:.2f} | {r["q_dec1"]:.3f} | {r["corner"]} | {r["v_at_q_dec2"]:.3f} | '
                  f'{r["dk_mm"]:.1f} | {r["worst_mp_mm"]:.1f} | {r["violations"]} | {r["duration_s"]:.4f} | '
                  f'{r["p_b_max_bar"]:.1f} | {r["p_a_min_bar"]:.2f} |')
    md += ['', 'Port relief 250 bar (the pressure ADC ends there too): a p_B at 250 bar means the braking reached the '
           'relief.']
    from clamp_harness.outputs import write_json
    write_json(a.out.with_suffix('.json'), {'rows': rows, 'args': {k: str(v) for k, v in vars(a).items()},
                                            'command': md[2]}, True, force=True, what='benchmark table')
    a.out.write_text('\n'.join(md) + '\n')
    print('\n'.join(md))
    return 0


if __name__ == '__main__':
    sys.exit(main())
