#!/usr/bin/env python3
"""Benchmark (issue 2 must-show 7, issue 17 must-show 1): cost of one 1 ms plant step and the real-time factor
of a 10 s run of the plant alone, for each actuator; the integration error of the fixed-step kernel against
solve_ivp (DOP853, rtol 1e-9) through a die-kiss, for the thesis actuator and for the hydraulic one with each
substep count; the cost of solve_ivp (DOP853, LSODA) restarted per step.

    .venv/bin/python benchmarks/plant_step.py [--runs 3] [--baseline /path/to/other/worktree] [--no-accuracy]
                                              [--json out.json]

With --baseline the speed runs alternate, in fresh processes, between this tree and the other one (its
``src/*`` first on PYTHONPATH, its own compiled build), --runs pairs, so both see the same host load; the
medians are printed side by side. The accuracy part runs on this tree only.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from clamp_plant.build import make_actuator
from clamp_plant.plant import Plant
from clamp_plant.reference_solution import reference_run
from clamp_plant.spec import MachineSpec

PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')
SUBSTEP_CHOICES = (10, 6, 5, 4, 3, 2)


def scripted_command(q: float, v: float, t: float):
    """A plant-alone drive over 10 s: close with a P velocity loop on the true speed, clamp, hold, open."""
    period = 5.0
    tc = t % period
    if tc < 2.5:                                   # closing at -0.6 m/s, slowing near the mold
        v_ref = -0.6 if q > 0.35 else -0.15
        return 2.0 * (v - v_ref) * 10.0 / 2.0 + (1.5 if q < 0.24 else 0.0), q > 0.45
    v_ref = 0.6 if q < 1.4 else 0.0                # opening
    return 2.0 * (v - v_ref) * 10.0 / 2.0, False


def bench(name: str, spec, seconds: float = 10.0):
    plant = Plant(spec, actuator=make_actuator(name, spec))
    n = int(seconds / plant.dt_s)
    costs = []
    o = plant.output
    t_start = time.perf_counter()
    for k in range(n):
        u, diff = scripted_command(o.crosshead_position_m, o.crosshead_velocity_mps, k * 1e-3)
        u = max(-10.0, min(10.0, u))
        t0 = time.perf_counter()
        o = plant.step(u, diff)
        costs.append(time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    costs_us = sorted(c * 1e6 for c in costs)
    return {'actuator': name, 'substeps': plant.substeps, 'median_us': statistics.median(costs_us),
            'p99_us': costs_us[int(0.99 * len(costs_us))], 'realtime_factor_step_only': seconds / sum(costs),
            'realtime_factor_run': seconds / wall}


def die_kiss_commands(spec, actuator: str, steps: int = 1500):
    """(plant factory, commands): a drive from 80 mm before die-kiss through the impact and the clamp build-up,
    a hold and an opening; the commands come from a velocity loop on the plant (default substeps) and are then
    replayed open-loop on every integrator."""
    def make(substeps=None):
        p = Plant(spec, actuator=make_actuator(actuator, spec), q0_m=q0, substeps=substeps)
        return p
    probe = Plant(spec, actuator=make_actuator(actuator, spec))
    q_dk = probe.model.die_kiss_position_m()
    q0 = q_dk + 0.08
    plant = make()
    o = plant.output
    cmds = []
    contact_at = None
    for k in range(steps):
        q, v = o.crosshead_position_m, o.crosshead_velocity_mps
        if contact_at is None and o.clamp_force_n > 0.0:
            contact_at = k
        if k >= 1100:
            u = -5.0                                         # opening
        elif contact_at is None:
            u = 20.0 * (v - (-0.3 if q > q_dk + 0.03 else -0.1))
        else:
            u = 4.0 if q > 0.003 else 0.0                    # clamp build-up to the lock position, hold
        u = max(-10.0, min(10.0, u))
        cmds.append((u, False))
        o = plant.step(u, False)
    return make, cmds, contact_at


def accuracy(spec, actuator: str, choices):
    make, cmds, contact_at = die_kiss_commands(spec, actuator)
    t0 = time.perf_counter()
    ref = reference_run(make(), cmds, method='DOP853')
    dop_us = (time.perf_counter() - t0) / len(cmds) * 1e6
    t0 = time.perf_counter()
    reference_run(make(), cmds[:200], method='LSODA')
    lsoda_us = (time.perf_counter() - t0) / 200 * 1e6
    rows = []
    for sub in choices:
        plant = make(sub)
        states = []
        t0 = time.perf_counter()
        for u in cmds:
            plant.step(*u)
            states.append(list(plant.x))
        cost_us = (time.perf_counter() - t0) / len(cmds) * 1e6
        s = np.array(states)
        row = {'substeps': sub, 'max_abs_dq_m': float(np.max(np.abs(s[:, 0] - ref[:, 0]))),
               'max_abs_dv_mps': float(np.max(np.abs(s[:, 1] - ref[:, 1]))), 'step_us': cost_us}
        if actuator == 'hydraulic':
            nb = plant.model.n_base
            row['max_abs_dp_bar'] = float(np.max(np.abs(s[:, nb + 1:nb + 4] - ref[:, nb + 1:nb + 4]))) / 1e5
        rows.append(row)
    return {'actuator': actuator, 'contact_step': contact_at, 'steps': len(cmds),
            'max_speed_mps': float(np.max(np.abs(ref[:, 1]))), 'solve_ivp_dop853_per_step_us': dop_us,
            'solve_ivp_lsoda_per_step_us': lsoda_us, 'rows': rows}


def speed_worker():
    spec = MachineSpec.load()
    rows = []
    for name in ('thesis', 'hydraulic'):
        rows.append(bench(name, spec))
    import clamp_plant.plant as m
    return {'plant_module': m.__file__, 'rows': rows}


def run_worker(tree: Path | None):
    env = dict(os.environ)
    if tree is not None:
        env['PYTHONPATH'] = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
    out = subprocess.run([sys.executable, __file__, '--worker'], capture_output=True, text=True, env=env,
                         timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f'speed worker failed ({tree}): {out.stderr[-2000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=1, help='fresh-process speed runs (pairs with --baseline)')
    ap.add_argument('--baseline', type=Path, default=None, help='another worktree to measure interleaved')
    ap.add_argument('--no-accuracy', action='store_true')
    ap.add_argument('--json', type=Path, default=None, help='write the figures here')
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(speed_worker()))
        return 0
    if a.baseline is not None and not (a.baseline / 'src' / 'clamp_plant').is_dir():
        print(f'plant_step: --baseline {a.baseline} is not a worktree of this project (no src/clamp_plant)',
              file=sys.stderr)
        return 2
    trees = [('this', None)] + ([('baseline', a.baseline)] if a.baseline is not None else [])
    runs = {label: [] for label, _ in trees}
    for _ in range(max(1, a.runs)):
        for label, tree in trees:
            runs[label].append(run_worker(tree))
    result = {'speed': {}, 'host': 'shared 2-core host (other sessions running)'}
    print(f'{"tree":9s} {"actuator":10s} {"substeps":>8s} {"median us":>10s} {"p99 us":>8s} {"RTF step":>9s} '
          f'{"RTF run":>8s}   (median over {max(1, a.runs)} fresh-process runs)')
    for label, _ in trees:
        result['speed'][label] = {'plant_module': runs[label][0]['plant_module'], 'actuators': {}}
        for i, name in enumerate(('thesis', 'hydraulic')):
            rs = [r['rows'][i] for r in runs[label]]
            med = {k: statistics.median(r[k] for r in rs) for k in ('median_us', 'p99_us',
                                                                     'realtime_factor_step_only',
                                                                     'realtime_factor_run')}
            med['substeps'] = rs[0]['substeps']
            med['runs'] = rs
            result['speed'][label]['actuators'][name] = med
            print(f'{label:9s} {name:10s} {med["substeps"]:8d} {med["median_us"]:10.1f} {med["p99_us"]:8.1f} '
                  f'{med["realtime_factor_step_only"]:9.0f} {med["realtime_factor_run"]:8.0f}')
    if not a.no_accuracy:
        spec = MachineSpec.load()
        result['accuracy'] = []
        for actuator, choices in (('thesis', (1,)), ('hydraulic', SUBSTEP_CHOICES)):
            e = accuracy(spec, actuator, choices)
            result['accuracy'].append(e)
            print(f'{actuator}: fixed-step RK4 vs solve_ivp DOP853 rtol 1e-9 (restarted per 1 ms step) over '
                  f'{e["steps"]} steps from 80 mm before die-kiss (contact at step {e["contact_step"]}, '
                  f'{e["max_speed_mps"]:.2f} m/s max); solve_ivp per step: DOP853 '
                  f'{e["solve_ivp_dop853_per_step_us"]:.0f} us, LSODA {e["solve_ivp_lsoda_per_step_us"]:.0f} us')
            for r in e['rows']:
                dp = f', max |dp| = {r["max_abs_dp_bar"]:.2e} bar' if 'max_abs_dp_bar' in r else ''
                print(f'  substeps {r["substeps"]:2d}: max |dq| = {r["max_abs_dq_m"]:.2e} m, max |dv| = '
                      f'{r["max_abs_dv_mps"]:.2e} m/s{dp}; {r["step_us"]:.1f} us/step')
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
