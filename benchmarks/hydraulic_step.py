#!/usr/bin/env python3
"""Benchmark of the hydraulic actuator in the plant: integration error of `Plant(substeps=N)` (fixed-step
RK4, 1 ms held input) against solve_ivp (LSODA, rtol = atol = 1e-9) on `plant_rhs` over 1 s of closing, and
the cost of one 1 ms step (median, p99) plus the real-time factor of a 10 s plant-alone run.

    .venv/bin/python benchmarks/hydraulic_step.py                 # default substeps 2 4 5 8 10 20
    .venv/bin/python benchmarks/hydraulic_step.py --substeps 10   # one setting
"""
import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from clamp_plant.hydraulics import HydraulicActuator
from clamp_plant.plant import Plant, plant_rhs
from clamp_plant.spec import MachineSpec

SCENARIOS = (('10 V, differential', 10.0, True), ('4 V, no differential', 4.0, False))


def reference(spec, valve_v, diff, seconds=1.0):
    plant = Plant(spec, actuator=HydraulicActuator(spec))
    x0 = list(plant.x)
    t_eval = np.arange(int(round(seconds * 1000)) + 1) * 1e-3
    t0 = time.perf_counter()
    sol = solve_ivp(lambda t, x: plant_rhs(t, x, (valve_v, diff), plant.model), (0.0, seconds), x0,
                    method='LSODA', rtol=1e-9, atol=1e-9, t_eval=t_eval)
    if sol.status != 0:
        raise RuntimeError(f'solve_ivp failed: {sol.message}')
    return sol.y, time.perf_counter() - t0, plant.state_names


def fixed_step(spec, valve_v, diff, substeps, seconds=1.0):
    plant = Plant(spec, actuator=HydraulicActuator(spec), substeps=substeps)
    xs = [list(plant.x)]
    for _ in range(int(round(seconds * 1000))):
        plant.step(valve_v, diff)
        xs.append(list(plant.x))
    return np.array(xs).T


def scripted_drive(q, v, t):
    """Plant-alone drive over 10 s: a position loop (P on position -> velocity reference, P on velocity ->
    valve) moving between 0.5 m and 1.5 m every 2.5 s; the differential on for fast closing above 0.6 m."""
    target = 0.5 if (t % 5.0) < 2.5 else 1.5
    v_ref = max(-1.1, min(1.0, 3.0 * (target - q)))
    u = max(-10.0, min(10.0, 15.0 * (v - v_ref)))
    return u, (v_ref < -0.3 and q > 0.6)


def cost(spec, substeps, seconds=10.0):
    plant = Plant(spec, actuator=HydraulicActuator(spec), substeps=substeps)
    o = plant.output
    costs = []
    t_start = time.perf_counter()
    for k in range(int(round(seconds * 1000))):
        u, diff = scripted_drive(o.crosshead_position_m, o.crosshead_velocity_mps, k * 1e-3)
        t0 = time.perf_counter()
        o = plant.step(u, diff)
        costs.append(time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    us = sorted(c * 1e6 for c in costs)
    return statistics.median(us), us[int(0.99 * len(us))], seconds / wall, o.crosshead_position_m


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--substeps', type=int, nargs='+', default=[2, 4, 5, 8, 10, 20])
    args = ap.parse_args()
    spec = MachineSpec.load()
    print('Integration error over 1 s of closing from rest at q = 1.62 m (held input), vs LSODA rtol 1e-9:')
    print(f'{"scenario":22s} {"substeps":>8s} {"max|dq| m":>10s} {"max|dv| m/s":>11s} {"max|dpA| bar":>12s} '
          f'{"max|dpB| bar":>12s}')
    for label, valve_v, diff in SCENARIOS:
        ref, ref_s, names = reference(spec, valve_v, diff)
        ia, ib = names.index('p_a_pa'), names.index('p_b_pa')
        for n in args.substeps:
            try:
                x = fixed_step(spec, valve_v, diff, n)
            except ValueError as exc:       # PlantError / StateError: the fixed step diverged
                print(f'{label:22s} {n:8d}   diverged ({exc})')
                continue
            print(f'{label:22s} {n:8d} {np.max(np.abs(x[0] - ref[0])):10.2e} {np.max(np.abs(x[1] - ref[1])):11.2e} '
                  f'{np.max(np.abs(x[ia] - ref[ia])) / 1e5:12.2e} {np.max(np.abs(x[ib] - ref[ib])) / 1e5:12.2e}')
        print(f'{"":22s} (LSODA reference: {ref_s:.2f} s of wall time)')
    print('\nCost of one 1 ms plant step (hydraulic actuator, 10 s scripted position-loop drive, plant alone):')
    print(f'{"substeps":>8s} {"median us":>10s} {"p99 us":>8s} {"RTF run":>8s}')
    for n in args.substeps:
        med, p99, rtf, _ = cost(spec, n)
        print(f'{n:8d} {med:10.1f} {p99:8.1f} {rtf:8.1f}')


if __name__ == '__main__':
    main()
