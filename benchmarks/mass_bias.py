"""Where the recovery study's LSP mass-error bias came from (issue 14, must-show 1: coverage): the fitted LSP mass
error was 1-5 % low on every machine with one (reports/validation_recovery/recovery.md before the fix).

For each library machine of the recovery study with a mass error (benchmarks/recovery_study.py's seeds, the same
recordings), the mass error alone is fitted by linear least squares (it is linear in its two parameters) on the
three fit recordings, with the machine's other true effects taken off with their own candidate law at their true
parameters: what is left is the mass error's own fit, not the selection or the trade-offs. Variants:
* `as recorded`: the synthetic force of row k is the thesis actuator's force over the period [t_{k-1}, t_k], and
  the motion is taken at t_k (the code before the fix: half a sample between the force and the acceleration);
* `aligned`: the motion at t_k - dt / 2 (Measurement.force_is_period_mean, residuals.prepare: the fix);
* `commuted`: as recorded, but the mass regressor is S(j^2 a_w + j j' v_w^2) (a_w, v_w the derivatives at 4x the
  conditioning bandwidth, then the low-pass S) instead of j^2 S(a) + j j' (S v)^2: tests the hypothesis that S and
  the lever j(q) do not commute within the low-pass window;
and on the mass-only machine (the other effects not simulated), the same without quantisation (noise-free) to
separate the sensors from the alignment.

    .venv/bin/python benchmarks/mass_bias.py [--out reports/validation_recovery]
Writes mass_bias.json (with `complete`) and mass_bias.md.
"""
import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))
sys.path.insert(0, str(ROOT / 'tests' / 'analysis'))
import recovery_study as rs                                  # noqa: E402   the study's machines
import sim_helpers as h                                      # noqa: E402
from clamp_analysis.conditioning import consistent_derivatives   # noqa: E402
from clamp_analysis.residuals import prepare                 # noqa: E402
from clamp_harness.outputs import write_json                 # noqa: E402


def regressors(p, commuted=False):
    j, dj = p.comps['j'], p.comps['dj_per_m']
    if not commuted:
        return [p.a_mps2, j * j * p.a_mps2 + j * dj * p.v_mps ** 2]
    _, vw, aw = consistent_derivatives(p.q_m, p.fs_hz, min(4.0 * p.extra['cutoff_hz'], 0.45 * p.fs_hz))
    return [p.smooth(aw), p.smooth(j * j * aw + j * dj * vw * vw)]


def fit_mass(preps, others, commuted=False):
    """(crosshead_kg, lsp_kg) by least squares: measured force = baseline + other effects - (th0 g0 + th1 g1)."""
    A, b = [], []
    for p in preps:
        base = p.force_model_n + sum((c.delta(p, th) for c, th in others), np.zeros_like(p.q_m))
        g = regressors(p, commuted)
        m = np.flatnonzero(p.mask)[::5]
        A.append(np.column_stack([x[m] for x in g]))
        b.append((p.force_n - base)[m])
    th, *_ = np.linalg.lstsq(np.vstack(A), -np.concatenate(b), rcond=None)
    return [float(x) for x in th]


def machine_rows(seed):
    fl = rs.Floor(seed)
    effects, _ = rs.machine(seed, fl)
    if 'mass_error' not in [k for k, _, _ in effects]:
        return None
    true = next(t for k, t, _ in effects if k == 'mass_error')
    others = [(rs.LIB[k], rs.theta_of(k, t)) for k, t, _ in effects if k != 'mass_error']
    recs = rs.recordings(seed, effects)[:-1]
    win = rs.SETTINGS.savgol_window_s
    row = {'seed': seed, 'effects': [k for k, _, _ in effects], 'true_lsp_kg': true['lsp_kg']}
    unaligned = [prepare(replace(m, force_is_period_mean=False), rs.SPEC, win) for m in recs]
    aligned = [prepare(replace(m, force_is_period_mean=True), rs.SPEC, win) for m in recs]
    row['as_recorded'] = fit_mass(unaligned, others)
    row['aligned'] = fit_mass(aligned, others)
    row['commuted'] = fit_mass(unaligned, others, commuted=True)
    only = [e for e in effects if e[0] == 'mass_error']
    for label, quant in (('mass_only_quantised', True), ('mass_only_noise_free', False)):
        saved = h.quantise
        if not quant:
            h.quantise = lambda x, lo, hi, bits=12: np.asarray(x, dtype=float)
        try:
            mo = rs.recordings(seed, only)[:-1]
        finally:
            h.quantise = saved
        for tag, flag in (('as_recorded', False), ('aligned', True)):
            ps = [prepare(replace(m, force_is_period_mean=flag), rs.SPEC, win) for m in mo]
            row[f'{label}_{tag}'] = fit_mass(ps, [])
    return row


COLS = ('as_recorded', 'aligned', 'commuted', 'mass_only_quantised_as_recorded', 'mass_only_quantised_aligned',
        'mass_only_noise_free_as_recorded', 'mass_only_noise_free_aligned')


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', type=Path, default=Path('reports/validation_recovery'))
    ap.add_argument('--seeds', default=','.join(str(s) for s in range(20)))
    a = ap.parse_args(argv)
    t0, load = time.perf_counter(), os.getloadavg()
    rows, complete = [], False
    try:
        for s in (int(x) for x in a.seeds.split(',')):
            r = machine_rows(s)
            if r is None:
                continue
            rows.append(r)
            print(f"seed {s}: true {r['true_lsp_kg']:.0f} kg; " + ', '.join(
                f"{c} {100 * (r[c][1] / r['true_lsp_kg'] - 1):+.2f} %" for c in COLS), flush=True)
        complete = True
    except KeyboardInterrupt:
        print('mass_bias: interrupted, writing the machines finished', file=sys.stderr)
    rel = {c: [100 * (r[c][1] / r['true_lsp_kg'] - 1) for r in rows] for c in COLS}
    data = {'rows': rows, 'relative_error_percent': rel, 'load_average': list(load),
            'wall_s': time.perf_counter() - t0,
            'command': '.venv/bin/python benchmarks/mass_bias.py ' + ' '.join(argv if argv is not None else sys.argv[1:])}
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / 'mass_bias.json', data, complete, force=True)
    L = ['# The LSP mass-error bias of the recovery study: where it came from', '',
         f"Generated by `{data['command'].strip()}` ({'complete' if complete else 'INCOMPLETE'}; "
         f"{data['wall_s']:.0f} s, load average {', '.join(f'{x:.1f}' for x in load)} at the start, 2-core host). "
         'The mass error alone fitted by least squares on each machine\'s three fit recordings, its other true '
         'effects taken off with their candidate law at the true values (the docstring of benchmarks/mass_bias.py '
         'has the variants). Relative error of the fitted LSP mass error [%]:', '',
         '| seed | effects | true LSP kg | as recorded | aligned (the fix) | commuted regressor | mass only, 12-bit: as recorded / aligned | mass only, noise-free: as recorded / aligned |',
         '|---|---|---|---|---|---|---|---|']
    f = lambda r, c: f"{100 * (r[c][1] / r['true_lsp_kg'] - 1):+.2f}"
    for r in rows:
        L.append(f"| {r['seed']} | {', '.join(r['effects'])} | {r['true_lsp_kg']:.0f} | {f(r, 'as_recorded')} | "
                 f"{f(r, 'aligned')} | {f(r, 'commuted')} | {f(r, 'mass_only_quantised_as_recorded')} / "
                 f"{f(r, 'mass_only_quantised_aligned')} | {f(r, 'mass_only_noise_free_as_recorded')} / "
                 f"{f(r, 'mass_only_noise_free_aligned')} |")
    if rows:
        L += ['', '| mean [%] | ' + ' | '.join(f'{c}: {np.mean(rel[c]):+.2f}' for c in COLS) + ' |', '|---|' + '---|' * len(COLS)]
    L += ['', 'Reading: the synthetic force of row k is the force over the period ending at t_k, the acceleration '
          'from the positions is that at t_k; half a sample apart, the fitted mass error comes out low even on a '
          'noise-free machine with nothing else (the noise-free "as recorded" column) and is right once the motion '
          'is taken half a sample back ("aligned"). Commuting the low-pass with the lever (the hypothesis in '
          'docs/validation.md before this) changes the fit by a fraction of that. What is left after the alignment '
          'is the 12-bit position\'s errors-in-variables (the acceleration regressor is noisy: fitted slopes shrink; '
          'the mass-only 12-bit column) and the other effects\' laws against the plant\'s (the friction\'s '
          'tanh(v / v_eps) at the starts and stops).', '']
    (a.out / 'mass_bias.md').write_text('\n'.join(L) + '\n')
    print('\n'.join(L))
    return 0 if complete else 1


if __name__ == '__main__':
    sys.exit(main())
