#!/usr/bin/env python3
"""Fig. F-7 of the thesis, recomputed: Bode plot of the Stork (F.9, corrected), SVF1 (F.4) and SVF2
(F.6, corrected) velocity estimators at 500 Hz sampling, with the continuous F.2 / F.5 filters.

Usage: .venv/bin/python benchmarks/velocity_estimators_bode.py [--fs 500] [--out reports/velocity_estimators_bode.png]
Prints the table (magnitude dB / phase deg) and, per method, the frequency where the phase first
drops below 89/85/80 deg.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from clamp_controller.estimators import bode_table

METHODS = ('stork', 'svf1', 'svf2', 'svf1_continuous', 'svf2_continuous')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--fs', type=float, default=500.0, help='sampling frequency [Hz] (Fig. F-7: 500)')
    ap.add_argument('--out', default=str(Path(__file__).resolve().parents[1] / 'reports' / 'velocity_estimators_bode.png'))
    args = ap.parse_args(argv)
    t = 1.0 / args.fs

    table_f = np.array([0.1, 0.3, 1.0, 3.0, 5.0, 10.0, 25.0, 50.0, 100.0, 200.0])
    table_f = table_f[table_f < 0.5 * args.fs]
    tab = bode_table(table_f, t)
    print(f'Velocity estimators at fs = {args.fs:g} Hz (SVF1 25 Hz, SVF2 50 Hz zeta 0.7, Stork LPs 40/40 Hz)')
    print('f_Hz     ' + ''.join(f'{m:>22s}' for m in METHODS))
    for i, f in enumerate(table_f):
        cells = ''.join(f"{tab[m]['mag_db'][i]:10.2f} dB {tab[m]['phase_deg'][i]:7.1f}°" for m in METHODS)
        print(f'{f:7.1f}  {cells}')
    dense = np.logspace(-2, np.log10(0.499 * args.fs), 4000)
    d = bode_table(dense, t)
    print('first frequency [Hz] with phase below: 89 / 85 / 80 deg')
    for m in METHODS:
        marks = [dense[np.argmax(d[m]['phase_deg'] < th)] for th in (89.0, 85.0, 80.0)]
        print(f'  {m:16s} ' + ' / '.join(f'{x:7.3f}' for x in marks))

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 7))
    style = {'stork': '-', 'svf1': '-', 'svf2': '-', 'svf1_continuous': ':', 'svf2_continuous': ':'}
    for m in METHODS:
        ax_m.semilogx(dense, d[m]['mag_db'], style[m], label=m)
        ax_p.semilogx(dense, d[m]['phase_deg'], style[m], label=m)
    ax_m.set_ylabel('magnitude [dB]')
    ax_p.set_ylabel('phase [deg]')
    ax_p.set_xlabel('frequency [Hz]')
    ax_p.set_ylim(-200, 100)
    for ax in (ax_m, ax_p):
        ax.grid(True, which='both', alpha=0.3)
    ax_m.legend()
    ax_m.set_title(f'Velocity estimators (Fig. F-7), fs = {args.fs:g} Hz')
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f'saved {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
