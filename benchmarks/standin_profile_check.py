#!/usr/bin/env python3
"""The stand-in's deployed params files with the hydraulic profile before fvc5: do the clamping, hold and opening-end
changes cause the deployed cycles' violations, and what do they save on the stand-in? (issue 13, must-show 5)

    nice .venv/bin/python benchmarks/standin_profile_check.py [--out reports/standin] [--molds 0 5000 10000 15000]

For each mold: OUT/params/cycle_<M>t.yaml (the file benchmarks/standin_deploy.py's tune stage wrote) on the stand-in
(tests/standin/standin_plant.py, OUT/machine), one cycle as written and one with the profile of the hydraulic chain
before fvc5 (cycle_anatomy.PROFILE_C2C3: v_clamp 0.4, the hold from 0.5 mm, the linear final opening law, t_ease
0.35 s) over it. Writes OUT/profile_check.md and .json (complete flag).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'standin'))
sys.path.insert(0, str(ROOT / 'benchmarks'))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'standin')
    ap.add_argument('--molds', type=float, nargs='+', default=[0.0, 5000.0, 10000.0, 15000.0])
    a = ap.parse_args(argv)
    import standin_plant as sp
    from cycle_anatomy import PROFILE_C2C3
    from clamp_harness.loop import run_in_process
    from clamp_harness.outputs import write_json
    from clamp_harness.scenarios import RunOptions, node_values
    from clamp_harness.tune import measure
    machine = sp.StandinMachine(a.out / 'machine')
    load0, rows, complete = os.getloadavg(), [], True
    try:
        for mold in a.molds:
            pf = a.out / 'params' / f'cycle_{mold / 1000:.0f}t.yaml'
            if not pf.is_file():
                print(f'{pf}: no such file (run benchmarks/standin_deploy.py first)', file=sys.stderr)
                return 2
            for profile, ref in (('deployed (fvc5)', {}), ('before fvc5', dict(PROFILE_C2C3))):
                opts = RunOptions(params_file=str(pf), max_duration_s=12.0, overrides={'reference': ref} if ref else {})
                v = node_values('cycle', opts)
                t0 = time.perf_counter()
                r = run_in_process('cycle', opts, plant=machine.plant(v['plant']['mold_mass_kg'],
                                                                      v['plant']['clamp_percent']))
                s = measure(r, None)
                rows.append({'mold_kg': mold, 'profile': profile, 'duration_s': s['duration_s'],
                             'violations': [{k: x[k] for k in ('kind', 'position_m', 'speed_mps', 'limit_mps')}
                                            for x in s['limit_violations']],
                             'die_kiss_margin_m': s['margins_m'].get('die_kiss'),
                             'lock_position_m': s.get('lock_position_m'), 'wall_s': time.perf_counter() - t0})
                print(f'{mold / 1000:g} t {profile}: {s["duration_s"]:.4f} s, {len(s["limit_violations"])} violations',
                      file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        complete = False
    load1 = os.getloadavg()
    cmd = 'nice .venv/bin/python benchmarks/standin_profile_check.py ' + ' '.join(sys.argv[1:] if argv is None else argv)
    write_json(a.out / 'profile_check.json', {'command': cmd, 'rows': rows, 'load_average_before': load0,
                                              'load_average_after': load1}, complete, force=True,
               what='stand-in profile check')
    md = ['# The deployed files on the stand-in, with the hydraulic profile before fvc5', '',
          f'`{cmd}`' + ('' if complete else ' (INCOMPLETE: interrupted)'), '',
          f'Load average before {load0[0]:.1f}, after {load1[0]:.1f} (shared 2-core host; durations are simulated).', '',
          '| mold t | profile | cycle s | violations (kind, position m, speed m/s) | die-kiss margin mm | lock mm |',
          '|---|---|---|---|---|---|']
    for r in rows:
        vs = '; '.join(f'{x["kind"]} {x["position_m"]:.4f} {x["speed_mps"]:.4f}' for x in r['violations']) or 'none'
        md.append(f'| {r["mold_kg"] / 1000:g} | {r["profile"]} | {r["duration_s"]:.4f} | {vs} | '
                  f'{1e3 * r["die_kiss_margin_m"]:.1f} | {1e3 * r["lock_position_m"]:.3f} |')
    (a.out / 'profile_check.md').write_text('\n'.join(md) + '\n')
    print('\n'.join(md))
    return 0 if complete else 1


if __name__ == '__main__':
    sys.exit(main())
