#!/usr/bin/env python3
"""Open-loop replay of measurements through the plant node: the thesis model against a fitted model.

    .venv/bin/python benchmarks/measurement_replay.py [M01 M03 M05] [--model reports/validation/split_B/fitted_model.json]
                                                      [--plot reports/validation/replay_open_loop.png]

For each recording, `clamp import` makes a bag, and `clamp play` republishes its /io/valve (the measured valve
command, V_k = U_{k-1}) into the plant node alone, in lockstep. The plant is set up like the measured machine:
its actuator, mold mass, clamp setting and start position come from the measurement. This runs twice: once with
the thesis model and once with the fitted-model file of `clamp validate` (`clamp play --fitted-model`). The
default model, split B, was fitted on M02 and M04, so M01, M03 and M05 are held out from it.

Printed per run: the ticks the replay ran, and where it stopped when the plant left its range; the RMS and
largest |q_model - q_measured| over the ticks it ran and over the first second. The plot shows q(t) of the
measurement and of both replays. Progress goes to stderr; Ctrl-C keeps the runs finished so far.
"""
import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from clamp_harness import bags
from clamp_harness.errors import RunFailed
from clamp_harness.measurement_bag import import_measurement
from clamp_harness.play import play
from clamp_plant.model_file import load_fitted_model

MEASUREMENTS = Path(__file__).resolve().parents[1] / 'data' / 'measurements'   # the shipped development recordings
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / 'reports' / 'validation' / 'split_B' / 'fitted_model.json'
FIRST_S = 1.0


def positions(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(ticks, crosshead positions) of a bag's /plant/analog."""
    t = bags.topic_table(bag, ['/plant/analog'])['/plant/analog']
    return np.asarray(t['ticks']).astype(int), np.asarray(t['columns']['crosshead_position_m'])


def replay(measured: Path, out: Path, model: Path | None) -> dict:
    stopped = None
    try:
        play(measured, ['/io/valve'], out, 'plant', log=lambda *a, **k: None, fitted_model=model)
    except RunFailed as exc:              # the plant node stopped (left its range): the bag up to there stays
        stopped = str(exc).splitlines()[0].split('; last output')[0]
    ticks, q = positions(out)
    _, q_measured = positions(measured)
    keep = ticks < len(q_measured)
    ticks, q = ticks[keep], q[keep]
    error = np.abs(q - q_measured[ticks])
    first = ticks < FIRST_S * 1000
    return {'ticks': int(ticks.max()) + 1 if ticks.size else 0, 'of': len(q_measured), 'stopped': stopped,
            'rms_mm': float(np.sqrt(np.mean(error ** 2)) * 1e3), 'max_mm': float(error.max() * 1e3),
            'rms_first_mm': float(np.sqrt(np.mean(error[first] ** 2)) * 1e3), 't_s': ticks * 1e-3, 'q_m': q}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('recordings', nargs='*', default=['M01', 'M03', 'M05'])
    ap.add_argument('--model', type=Path, default=DEFAULT_MODEL, help='fitted-model file (clamp validate)')
    ap.add_argument('--plot', type=Path, default=Path('reports/validation/replay_open_loop.png'))
    a = ap.parse_args()
    load_fitted_model(a.model)           # a model file that does not load stops here, before any replay
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for rec in a.recordings:
                measured = Path(tmp) / rec
                import_measurement(MEASUREMENTS / f'{rec}.csv', measured)
                _, q_measured = positions(measured)
                results[rec] = {'measured': (np.arange(len(q_measured)) * 1e-3, q_measured)}
                for label, model in (('thesis model', None), ('fitted model', a.model)):
                    print(f'measurement_replay: {rec} {label} ...', file=sys.stderr, flush=True)
                    r = replay(measured, Path(tmp) / f'{rec}-{label.split()[0]}', model)
                    results[rec][label] = r
                    print(f'{rec} {label:<12}: {r["ticks"]} of {r["of"]} ticks'
                          + (f' (stopped: {r["stopped"]})' if r['stopped'] else '')
                          + f'; |q error| RMS {r["rms_mm"]:.1f} mm, max {r["max_mm"]:.1f} mm;'
                          f' first {FIRST_S:g} s RMS {r["rms_first_mm"]:.1f} mm', flush=True)
        except KeyboardInterrupt:
            print('measurement_replay: interrupted, plotting the runs finished', file=sys.stderr)
    done = {rec: r for rec, r in results.items() if 'fitted model' in r}
    if done and a.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(len(done), 1, figsize=(9, 2.8 * len(done)), sharex=True, squeeze=False)
        for ax, (rec, r) in zip(axes[:, 0], done.items()):
            ax.plot(*r['measured'], 'k', lw=1.2, label='measured')
            for label, style in (('thesis model', 'C3--'), ('fitted model', 'C0')):
                ax.plot(r[label]['t_s'], r[label]['q_m'], style, lw=1.0,
                        label=f'{label} (RMS {r[label]["rms_mm"]:.0f} mm)')
            ax.set_ylabel(f'{rec}: q [m]')
            ax.legend(loc='upper right', fontsize=8)
        axes[-1, 0].set_xlabel('t [s]')
        fig.suptitle(f'Open-loop replay of the measured valve command (fitted model: {a.model.parent.name})')
        fig.tight_layout()
        a.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.plot, dpi=110)
        print(f'plot: {a.plot}')


if __name__ == '__main__':
    try:
        main()
    except ValueError as exc:            # bad input: a missing or malformed measurement or model file
        print(f'measurement_replay: error: {exc}', file=sys.stderr)
        raise SystemExit(2) from None
