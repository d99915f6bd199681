#!/usr/bin/env python3
"""Benchmark (issue 2, must-show 7): cost of one 1 ms plant step and the real-time factor of a 10 s run
of the plant alone, for each actuator; plus the integration error of the fixed-step RK4 against
solve_ivp (DOP853, rtol 1e-9) and the cost of solve_ivp restarted per step.

    .venv/bin/python benchmarks/plant_step.py
"""
import statistics
import sys
import time

import numpy as np

from clamp_plant.build import make_actuator
from clamp_plant.plant import Plant
from clamp_plant.reference_solution import reference_run
from clamp_plant.spec import MachineSpec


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
            'realtime_factor_run': seconds / wall, 'q_min_m': None}


def integration_error(spec, steps: int = 2500):
    cmds = [(4.0 if k < 300 else (1.5 if k < 1200 else (-1.0 if k < 1500 else 2.5)), k < 1200) for k in range(steps)]
    plant = Plant(spec)
    t0 = time.perf_counter()
    ref = reference_run(plant, cmds)
    ivp_cost = (time.perf_counter() - t0) / steps
    states = []
    for u in cmds:
        plant.step(*u)
        states.append(list(plant.x))
    states = np.array(states)
    return {'max_abs_position_error_m': float(np.max(np.abs(states[:, 0] - ref[:, 0]))),
            'max_abs_velocity_error_mps': float(np.max(np.abs(states[:, 1] - ref[:, 1]))),
            'max_speed_mps': float(np.max(np.abs(ref[:, 1]))),
            'solve_ivp_restarted_per_step_us': ivp_cost * 1e6}


def main():
    spec = MachineSpec.load()
    rows = []
    for name in ('thesis', 'hydraulic'):
        try:
            rows.append(bench(name, spec))
        except Exception as exc:   # noqa: BLE001 - a benchmark reports what it could not measure
            print(f'{name}: not measured ({type(exc).__name__}: {exc})', file=sys.stderr)
    print(f'{"actuator":10s} {"substeps":>8s} {"median us":>10s} {"p99 us":>8s} {"RTF step":>9s} {"RTF run":>8s}')
    for r in rows:
        print(f'{r["actuator"]:10s} {r["substeps"]:8d} {r["median_us"]:10.1f} {r["p99_us"]:8.1f} '
              f'{r["realtime_factor_step_only"]:9.0f} {r["realtime_factor_run"]:8.0f}')
    e = integration_error(spec)
    print(f'RK4 (1 step/ms, thesis actuator) vs solve_ivp DOP853 rtol 1e-9 over 2.5 s incl. die-kiss impact at '
          f'{e["max_speed_mps"]:.2f} m/s: max |dq| = {e["max_abs_position_error_m"]:.2e} m, '
          f'max |dv| = {e["max_abs_velocity_error_mps"]:.2e} m/s; solve_ivp restarted per step: '
          f'{e["solve_ivp_restarted_per_step_us"]:.0f} us/step')


if __name__ == '__main__':
    main()
