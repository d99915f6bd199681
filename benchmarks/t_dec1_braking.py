#!/usr/bin/env python3
"""The hydraulic profile's first deceleration time t_dec1 per mold mass, chosen from the fitted model's braking force.

    nice .venv/bin/python benchmarks/t_dec1_braking.py [--fitted-model reports/validation_current/split_A/fitted_model.json]
        [--q-ref 0.75] [--reserve 0.9] [--out reports/hydraulic_tune/t_dec1_braking.md]

The deceleration v_fast -> v_mp (the cycloidal time ramp of clamp_reference.profile) from q_dec1 needs, at every
instant, the cylinder to pull with the force the twin's motion model says (clamp_plant.model_file
FittedFeedforwardModel.force: M(q) a + the velocity and friction terms; the LSP + mold mass +5 %, the tuner's band
corner). With the differential on, chamber B brakes against the pump line: the braking force it has before B reaches
the port relief is F_cap = (p_relief - p_supply) A_B (~125 kN; docs/hydraulic_control.md). The rule: the shortest
t_dec1 on a 10 ms grid, not shorter than the machine's own setting (the recordings' sidecar profile t_dec1), whose
planned peak braking force from q_dec1 = q_ref stays within ``reserve`` x F_cap. q_ref 0.75 m: the sidecar profile's
own q_dec1 (C2C's points on the twin end at 0.64-0.80 m; with 0.70 m the heavy molds got 0.26 / 0.29 s, and their
heavy band corners could not follow the ramp from the points C2C passes on its way); the mass the toggle reflects onto the crosshead falls steeply with q (0 t:
~33 t at 0.85 m, ~19 t at 0.70 m), so the stock point 0.85 m needs more (the table shows it: the stock cycles brake
harder than the deployed ones). A shorter t_dec1 finishes the ramp to v_mp before q_dec2 at the band corners, so the
die-kiss margin no longer follows q_dec1 (reports/hydraulic_tune/t_dec1_scan_*.md, benchmarks/c2c_dk_coupling.py).

Writes OUT (markdown) and OUT with .json; prints the chosen values (tune.HYDRAULIC_T_DEC1_S holds them: the tuning profile, tune.tuning_profile).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / 'reports' / 'validation_current' / 'split_A' / 'fitted_model.json'
SIDECAR = ROOT / 'data' / 'measurements' / 'M01.json'
MOLDS_KG = (0.0, 5000.0, 10000.0, 15000.0)
T_GRID_S = tuple(round(0.20 + 0.01 * i, 2) for i in range(26))       # 0.20 .. 0.45 s
Q_SHOWN_M = (0.85, 0.75, 0.70, 0.65)
MASS_CORNER = 0.05          # the tuner's band: LSP + mold mass +5 %


def peak_braking_force_n(ff, q_dec1_m: float, t_dec1_s: float, v_fast: float, v_mp: float,
                         mass_fraction: float = MASS_CORNER, dt_s: float = 1e-3) -> float:
    """Largest force towards opening [N] the cylinder must pull while the reference ramps v_fast -> v_mp in t_dec1
    from q_dec1 (followed exactly; +q = opening, the closing speed is -v)."""
    from clamp_reference.profile import TimeRamp
    ramp = TimeRamp(0.0, t_dec1_s, v_fast, v_mp)
    q, t, worst = q_dec1_m, 0.0, 0.0
    while t < t_dec1_s:
        v, a = ramp.at(t)                        # speed magnitude and its rate (< 0 while decelerating)
        f = float(ff.force(q, -v, -a)) + mass_fraction * float(ff.mass(q)) * (-a)
        worst = max(worst, f)
        q -= v * dt_s
        t += dt_s
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fitted-model', type=Path, default=DEFAULT_MODEL)
    ap.add_argument('--q-ref', type=float, default=0.75)
    ap.add_argument('--reserve', type=float, default=0.9)
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'hydraulic_tune' / 't_dec1_braking.md')
    a = ap.parse_args(argv)
    if not a.fitted_model.is_file():
        print(f'--fitted-model {a.fitted_model}: no such file', file=sys.stderr)
        return 2
    if not 0.0 < a.reserve <= 1.0:
        print(f'--reserve {a.reserve}: expected a fraction in (0, 1]', file=sys.stderr)
        return 2
    from clamp_plant.build import load_machine, make_actuator
    from clamp_plant.model_file import fitted_feedforward_model
    from clamp_reference.params import PARAM_TABLE
    from clamp_io.paramtable import table_by_name
    from clamp_harness.scenarios import HYDRAULIC_PROFILE
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    spec, _, meta = load_machine({'fitted_model': str(a.fitted_model), 'machine_spec': '', 'mold_mass_kg': 0.0,
                                  'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'}, None)
    act = make_actuator('hydraulic', spec, 1.0, meta)
    f_cap = (act.params.relief_pressure_pa - act.supply_pressure_pa) * act.area_b_m2
    sidecar_t = float(json.loads(SIDECAR.read_text())['profile']['t_dec1'])
    v_fast = float(HYDRAULIC_PROFILE['v_fast'])
    v_mp = float(table_by_name(PARAM_TABLE)['v_mp'].default)
    rows, chosen = [], {}
    for mold in MOLDS_KG:
        centre = min(mold, spec.bodies.mold_max_on_lsp_kg / (1.0 + MASS_CORNER)) if mold > 0 else 0.0
        ff = fitted_feedforward_model(str(a.fitted_model), centre, 'hydraulic')
        table = {q: [peak_braking_force_n(ff, q, t, v_fast, v_mp) for t in T_GRID_S]
                 for q in sorted(set(Q_SHOWN_M) | {a.q_ref}, reverse=True)}
        ok = [t for t, f in zip(T_GRID_S, table[a.q_ref]) if f <= a.reserve * f_cap and t >= sidecar_t - 1e-9]
        chosen[mold] = ok[0] if ok else T_GRID_S[-1]
        rows.append({'mold_kg': mold, 'mold_centred_kg': centre, 'chosen_t_dec1_s': chosen[mold],
                     'peak_braking_force_n': {f'{q:.2f}': dict(zip(map(str, T_GRID_S), fs)) for q, fs in table.items()}})
        print(f'{mold / 1000:.0f} t: t_dec1 {chosen[mold]:.2f} s', file=sys.stderr, flush=True)
    shown_t = (0.25, 0.28, 0.30, 0.35, 0.40)
    md = ['# t_dec1 per mold mass from the braking force of the fitted model', '',
          '`nice .venv/bin/python benchmarks/t_dec1_braking.py ' + ' '.join(sys.argv[1:]) + '`', '',
          f'Twin {a.fitted_model.relative_to(ROOT) if a.fitted_model.is_relative_to(ROOT) else a.fitted_model}; '
          f'ramp v_fast {v_fast} -> v_mp {v_mp} m/s (cycloid in time), LSP + mold mass +{100 * MASS_CORNER:.0f} % '
          f'(15 t: centred at the mass whose +5 % corner is the machine limit, as the tuner runs it). Braking force '
          f'with the differential on before B reaches the relief: F_cap = (p_relief - p_supply) A_B = '
          f'({act.params.relief_pressure_pa / 1e5:.0f} - {act.supply_pressure_pa / 1e5:.0f}) bar x '
          f'{act.area_b_m2 * 1e4:.1f} cm^2 = {f_cap / 1e3:.0f} kN. Rule: the shortest t_dec1 (10 ms grid, not below '
          f'the sidecar profile\'s {sidecar_t} s) whose planned peak braking force from q_dec1 = {a.q_ref} m is within '
          f'{a.reserve} x F_cap = {a.reserve * f_cap / 1e3:.0f} kN. {time.perf_counter() - t0:.1f} s wall, load '
          f'average {load0:.1f}.', '',
          '| mold t | chosen t_dec1 s | ' + ' | '.join(f'F at q_dec1 {q:.2f} m, t_dec1 ' + '/'.join(map(str, shown_t))
                                                     + ' s [kN]' for q in sorted(set(Q_SHOWN_M) | {a.q_ref},
                                                                                  reverse=True)) + ' |',
          '|---|---|' + '---|' * len(set(Q_SHOWN_M) | {a.q_ref})]
    for r in rows:
        cells = []
        for q, by_t in r['peak_braking_force_n'].items():
            cells.append(' / '.join(f'{by_t[str(t)] / 1e3:.0f}' for t in shown_t))
        md.append(f'| {r["mold_kg"] / 1000:.0f} | **{r["chosen_t_dec1_s"]:.2f}** | ' + ' | '.join(cells) + ' |')
    from clamp_harness.outputs import write_json
    write_json(a.out.with_suffix('.json'), {'rows': rows, 'f_cap_n': f_cap, 'reserve': a.reserve, 'q_ref_m': a.q_ref,
                                            'sidecar_t_dec1_s': sidecar_t, 'fitted_model': str(a.fitted_model),
                                            'command': md[2]}, True, force=True, what='benchmark table')
    a.out.write_text('\n'.join(md) + '\n')
    print('\n'.join(md))
    return 0


if __name__ == '__main__':
    sys.exit(main())
