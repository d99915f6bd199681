"""Velocity-loop margins (5 positions x empty / 15 t mold) and Bode plot -> reports/loop_bode.png.

Usage: .venv/bin/python benchmarks/control_loop_analysis.py [--crossover W_RAD_S]
"""
import argparse
from pathlib import Path

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from clamp_controller.loop_analysis import ANALYSIS_MOLDS_KG, ANALYSIS_POSITIONS_M, VelocityLoop, margin_table, segment_at
from clamp_plant.spec import MachineSpec


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--crossover', type=float, default=None, help='velocity_crossover_rad_s (default: controller default)')
    ap.add_argument('--out', default='reports/loop_bode.png')
    a = ap.parse_args()
    values = {} if a.crossover is None else {'velocity_crossover_rad_s': a.crossover}
    spec = MachineSpec.load()
    print(f"{'q [m]':>6} {'mold [kg]':>9} {'M(q) [kg]':>9} {'diff':>4} {'Kp [V/(m/s)]':>12} {'w_c [rad/s]':>11} "
          f"{'PM [deg]':>8} {'GM [dB]':>7} {'w_180 [rad/s]':>13}")
    for r in margin_table(spec, values):
        print(f'{r.position_m:6.2f} {r.mold_mass_kg:9.0f} {r.mass_kg:9.0f} {int(r.differential_on):4d} {r.kp:12.2f} '
              f'{r.crossover_rad_s:11.1f} {r.phase_margin_deg:8.1f} {r.gain_margin_db:7.1f} {r.phase_crossover_rad_s:13.1f}')
    loop = VelocityLoop(spec, values)
    curves = []
    for m, ls in zip(ANALYSIS_MOLDS_KG, ('-', '--')):
        for q in ANALYSIS_POSITIONS_M:
            seg, diff = segment_at(q)
            w, h = loop.response(q, m, seg, diff)
            curves.append((w, h, ls, f'q={q} m, mold {m / 1000:.0f} t'))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    bode_figure(curves, 'open velocity loop: PID x 2 ms I/O delay x plant x estimator', a.out, (8, 7), 120)
    print('wrote', a.out)


def bode_figure(curves, title, path, figsize=(8, 7), dpi=120):
    """Magnitude and phase (unwrapped, low-frequency phase in (-360, 0]) of open loops [(w, L(jw), style, label)]
    with the 0 dB and -180 deg lines, saved to ``path`` (also benchmarks/hydraulic_control.py)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=figsize, sharex=True)
    for w, h, ls, label in curves:
        ph = np.degrees(np.unwrap(np.angle(h)))
        ph -= 360.0 * np.ceil(ph[0] / 360.0)
        ax1.semilogx(w, 20 * np.log10(np.abs(h)), ls, label=label)
        ax2.semilogx(w, ph, ls)
    ax1.axhline(0, color='k', lw=0.5)
    ax2.axhline(-180, color='k', lw=0.5)
    ax1.set_ylabel('|L| [dB]')
    ax2.set_ylabel('phase L [deg]')
    ax2.set_xlabel('w [rad/s]')
    ax1.legend(fontsize=6, ncol=2)
    ax1.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)


if __name__ == '__main__':
    main()
