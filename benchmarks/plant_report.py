#!/usr/bin/env python3
"""Issue 2 report: every must-show figure of the machine model, printed as markdown, plots in reports/plant/.

    .venv/bin/python benchmarks/plant_report.py            (about a minute)
"""
import sys
from pathlib import Path

import numpy as np

from clamp_plant.kinematics import Kinematics
from clamp_plant.reduced import InverseModel, ReducedModel
from clamp_plant.spec import Friction, MachineSpec
from clamp_plant.verification import driven_stroke, energy_balance, modified_sine_move

OUT = Path(__file__).resolve().parents[1] / 'reports' / 'plant'
TABLE_D1 = [(1.59, 0.68), (1.304, 1.0), (0.89, 1.51), (0.6136, 1.0), (0.4529, 0.5), (0.005, 0.001)]


def log(text):
    print(text, file=sys.stderr, flush=True)


def kinematics(spec):
    kin = Kinematics(spec.geometry)
    print('## 1. Kinematics against Table D-1 (`clamp kinematics`)\n')
    print('| x_chd [m] | j thesis | j model | error |\n|---|---|---|---|')
    for q, j in TABLE_D1:
        jm = kin.transformation_ratio(q)
        print(f'| {q} | {j} | {jm:.4f} | {100 * (jm - j) / j:+.2f} % |')
    stroke = kin.lsp_position(1.5939) - kin.lsp_position(0.0)
    print(f'\nLSP stroke 1.5939 -> 0 m: {stroke:.5f} m (thesis 1.3301 m, {100 * (stroke / 1.3301 - 1):+.3f} %)\n')


def free_stroke(spec):
    t, q, v, a = modified_sine_move(1.5939, 0.40, 2.0)
    run = driven_stroke(spec, t, q, v, a)
    lsp_err = np.max(np.abs(run.col('lsp_position_m') - run.col('lsp_position_integrated_m')))
    eb = energy_balance(run)
    print('## 2-3. Driven free stroke 1.5939 -> 0.40 m (modified sine, 2 s)\n')
    print(f'- LSP position, dynamic (integrated j v) vs kinematic (eq. B.5): max |error| = {lsp_err:.2e} m')
    print(f'- energy balance: max |dE_kin - (W_cyl + W_fric + W_clamp)| = {eb["max_abs_error_j"]:.3g} J of '
          f'{eb["input_work_scale_j"]:.4g} J cylinder work ({100 * eb["relative_error"]:.2e} %)\n')
    return t, q, v, a, run


def lsp_mass(spec):
    print('## 4. Fig 2-29: peak cylinder force to follow the same closing profile (1.5939 -> 0.40 m, 1.5 s)\n')
    t, q, v, a = modified_sine_move(1.5939, 0.40, 1.5)
    rows = []
    for name, sp in (('friction off (section 2.7, before the fit of ch. 3)', spec.with_changes(
            friction=Friction(0.0, 0.0, spec.friction.g_mps2))), ('spec friction (mu_chd 1.25, mu_lsp 0.01 s/m)', spec)):
        peaks = [np.max(np.abs(driven_stroke(sp, t, q, v, a, mold_mass_kg=m, limit=False).col('cylinder_force_n')))
                 for m in (0.0, 5000.0, 10000.0, 15000.0)]
        rows.append((name, peaks))
    print('| case | 14680 kg | 19680 kg | 24680 kg | 29680 kg | ratio 29680/14680 |\n|---|---|---|---|---|---|')
    for name, p in rows:
        print(f'| {name} | ' + ' | '.join(f'{x / 1e3:.1f} kN' for x in p) + f' | {p[-1] / p[0]:.2f} |')
    print()


def clamping(spec):
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.summary import run_trace
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    print('## 5. Closed-loop clamping (in process: reference + controller + I/O rack + plant), APL force (eq. 2.7)\n')
    print('| clamp | settled clamp force | set point | error | lock position | peak APL force | peak APL force before die-kiss |')
    print('|---|---|---|---|---|---|---|')
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for ax, pct in zip(axes, (100.0, 50.0)):
        log(f'closed-loop cycle at {pct:g} % clamp')
        res = run_in_process('cycle', RunOptions(clamp_percent=pct, max_duration_s=12.0))
        forces = np.array([p for _, p in res.recording.rows['/plant/forces']])
        state = res.recording.rows['/plant/state']
        q = np.array([p[0][0] for _, p in state])
        t = forces[:, 0] * 1e-3
        clamp, apl, cyl = forces[:, 1], forces[:, 2], forces[:, 3]
        phases = np.array([sp[4] for _, sp in res.recording.rows['/reference/setpoint']])
        hold = np.flatnonzero(phases == 3)
        settled = float(np.mean(clamp[hold[len(hold) // 2]:hold[-1]])) if hold.size else float('nan')
        target = pct / 100 * spec.clamping.max_clamp_force_n
        lock = float(np.mean(q[hold[len(hold) // 2]:hold[-1]])) if hold.size else float('nan')
        contact = np.flatnonzero(clamp > 0)
        free = apl[:contact[0]] if contact.size else apl
        print(f'| {pct:g} % | {settled / 1e3:.1f} kN | {target / 1e3:.0f} kN | {100 * (settled / target - 1):+.2f} % | '
              f'{lock * 1e3:.3f} mm | {np.max(apl) / 1e3:.0f} kN | {np.max(np.abs(free)) / 1e3:.0f} kN |')
        ax.plot(t, apl / 1e3, 'k', label='total APL force F_cyl + F_L4 (eq. 2.7)')
        ax.plot(t, cyl / 1e3, 'r--', label='cylinder F_cyl')
        ax.plot(t, (apl - cyl) / 1e3, 'b:', label='via L4')
        ax.set_ylabel('force [kN]')
        ax.set_title(f'cycle at {pct:g} % clamp force (cf. Figs 2-25/2-26)')
        ax.set_yscale('symlog', linthresh=100)
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('t [s]')
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / 'apl_force.png', dpi=110)
    print(f'\nPlot: reports/plant/apl_force.png\n')


def reduced_vs_detailed(spec, t, q, v, a):
    print('## 6. Reduced model (eq. 4.3, corrected) against the detailed inverse dynamics, same closing stroke\n')
    for m in (0.0, 15000.0):
        fr = ReducedModel(spec, m).cylinder_force(q, v, a)
        fd = InverseModel(spec, m).cylinder_force(q, v, a)
        e = fr - fd
        print(f'- mold {m:g} kg: RMS error {np.sqrt(np.mean(e ** 2)) / 1e3:.2f} kN, max {np.max(np.abs(e)) / 1e3:.2f} kN '
              f'of a {np.max(np.abs(fd)) / 1e3:.0f} kN peak ({100 * np.sqrt(np.mean(e ** 2)) / np.max(np.abs(fd)):.1f} % RMS '
              f'of peak); the bars (L2, L4, L6: 1630 kg with inertia) are what the reduction leaves out')
    print()


def main():
    spec = MachineSpec.load()
    kinematics(spec)
    t, q, v, a, _ = free_stroke(spec)
    lsp_mass(spec)
    reduced_vs_detailed(spec, t, q, v, a)
    clamping(spec)
    print('## 7. Step cost: `benchmarks/plant_step.py`\n')


if __name__ == '__main__':
    main()
