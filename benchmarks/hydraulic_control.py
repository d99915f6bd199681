"""The flow-valve controller on the hydraulic plant (issue 13, must-shows 2 and 3) -> reports/hydraulic_control/.

Loop analysis (must-show 2): clamp_controller.loop_analysis.HydraulicLoop at 5 positions x 0 / 15 t on the closing
stroke (the planned speeds; where the valve cannot deliver one, the largest it can): oil-column mode open and closed
loop, crossover, phase and gain margin with the 2 ms I/O delay and the velocity estimator -> loop_table.md/.json,
loop_bode.png. Runs (must-show 3): closing, opening and cycle in process, molds 0/5/10/15 t x clamp 100 / 60 %, the
criteria from the true plant signals (clamp_harness.summary, clamp_harness.tracking), and stops (obstacle; frozen
position sensor at the fast stroke and on the die-kiss approach) with the time to rest -> runs.md/.json.

Diagnosis (--part diagnose, also in all): where the 5-30 Hz content of v - v_ref sits, per constant-reference
stretch of one cycle (0 t, 100 %): the literal figure (the run's error band-passed, RMS over the stretch), the same
against the controller's own set point v_set, the error of the stretch alone band-passed (nothing leaks in from the
ramps around it), the spectral peak, the mean error, and which command term carries the band (u_ff, u_pid) ->
ripple_diagnosis.md, ripple_diagnosis.png.

Usage: .venv/bin/python benchmarks/hydraulic_control.py [--part loop|runs|diagnose|all] [--fitted-model FILE]
       [--part stopbound]: the sensor-fault stop against the fastest stop the circuit allows -> stop_bound.md/.png
       [--molds 0 5000 10000 15000] [--clamp 100 60] [--out reports/hydraulic_control]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from control_loop_analysis import bode_figure   # benchmarks/ (the script's directory is on sys.path)

LIMITS = {'mold_protection_mps': 0.68, 'die_kiss_mps': 0.24, 'lock_m': (0.75e-3, 1.25e-3), 'force_tol': 0.02,
          'peak_max': 1.02, 'band_rms_mps': 5e-3, 'rest_s': 0.2, 'damping': 0.3, 'pm_deg': 45.0, 'gm_db': 6.0}
NOMINAL_CLAMP_N = 12.0e6
SENSOR_FAULT = {'io_rack': {'fault_position_freeze_start_tick': 700, 'fault_position_freeze_ticks': 200}}
# frozen at 1.7 s on the die-kiss approach (q 0.32 m, v_ref 0.225 m/s: below the supervisor's 0.3 m/s plausibility
# speed; flowvalve.MotionWitness finds it)
SENSOR_FAULT_DIE_KISS = {'io_rack': {'fault_position_freeze_start_tick': 1700, 'fault_position_freeze_ticks': 200}}


def loop_part(out: Path, controller_values=None, hydraulic_params=None) -> list[dict]:
    from clamp_controller.loop_analysis import HYDRAULIC_STROKE, ANALYSIS_MOLDS_KG, HydraulicLoop, feasible_speed
    from clamp_plant.spec import MachineSpec
    spec = MachineSpec.load()
    loop = HydraulicLoop(spec, controller_values, hydraulic_params)
    rows = []
    head = (f"{'q [m]':>5} {'mold':>6} {'v [m/s]':>7} {'diff':>4} {'M(q) [kg]':>9} {'u0 [V]':>6} {'Kp':>5} "
            f"{'oil open [Hz]':>13} {'zeta open':>9} {'oil closed [Hz]':>15} {'zeta closed':>11} {'w_c [rad/s]':>11} "
            f"{'PM [deg]':>8} {'GM [dB]':>7} {'max |z|':>7} ok")
    print(head)
    curves = []
    for m in ANALYSIS_MOLDS_KG:
        for q, v_plan, diff in HYDRAULIC_STROKE:
            v = feasible_speed(loop, q, v_plan, m, diff)
            r = loop.point(q, v, m, diff)
            ok = (r.oil_closed_damping >= LIMITS['damping'] and r.phase_margin_deg >= LIMITS['pm_deg']
                  and r.gain_margin_db >= LIMITS['gm_db'] and r.max_pole_radius < 1.0)
            row = {**r.__dict__, 'planned_speed_mps': v_plan, 'valve_limited': v != v_plan, 'ok': bool(ok)}
            rows.append(row)
            print(f'{q:5.2f} {m:6.0f} {v:7.3f} {int(diff):4d} {r.mass_kg:9.0f} {r.valve_v:6.2f} {r.kp:5.2f} '
                  f'{r.oil_open_hz:13.1f} {r.oil_open_damping:9.3f} {r.oil_closed_hz:15.1f} {r.oil_closed_damping:11.3f} '
                  f'{r.crossover_rad_s:11.1f} {r.phase_margin_deg:8.1f} {r.gain_margin_db:7.1f} {r.max_pole_radius:7.4f} '
                  f'{"yes" if ok else "NO"}{"  (valve-limited speed)" if v != v_plan else ""}', flush=True)
            w, h = loop.response(q, v, m, diff)
            curves.append((w, h, '-' if m == 0 else '--', f'q={q} m, {m / 1000:.0f} t, v={v:.2f}'))
    bode_figure(curves, 'flow-valve loop at the plant input: PI x estimator + force high pass + FF pressure path, '
                '2 ms delay', out / 'loop_bode.png', (9, 8), 110)
    (out / 'loop_table.json').write_text(json.dumps(rows, indent=1) + '\n')
    lines = ['| q [m] | mold [kg] | v [m/s] | diff | oil open [Hz] | zeta open | oil closed [Hz] | zeta closed | '
             'w_c [rad/s] | PM [deg] | GM [dB] | ok |', '|' + '---|' * 12]
    for r in rows:
        lines.append(f"| {r['position_m']:.2f} | {r['mold_mass_kg']:.0f} | {r['speed_mps']:.3f}"
                     f"{' (valve-limited)' if r['valve_limited'] else ''} | {int(r['differential_on'])} | "
                     f"{r['oil_open_hz']:.1f} | {r['oil_open_damping']:.3f} | {r['oil_closed_hz']:.1f} | "
                     f"{r['oil_closed_damping']:.3f} | {r['crossover_rad_s']:.1f} | {r['phase_margin_deg']:.1f} | "
                     f"{r['gain_margin_db']:.1f} | {'yes' if r['ok'] else 'NO'} |")
    (out / 'loop_table.md').write_text('\n'.join(lines) + '\n')
    print(f"loop analysis: {sum(r['ok'] for r in rows)}/{len(rows)} points meet zeta >= {LIMITS['damping']}, "
          f"PM >= {LIMITS['pm_deg']} deg, GM >= {LIMITS['gm_db']} dB")
    return rows


def judge(scenario: str, clamp_percent: float, s: dict, t: dict) -> dict:
    """The must-show-3 criteria of one run (True / False per criterion, None where it does not apply)."""
    complete = s.get('failure') is None and math.isfinite(s.get('duration_s') or math.nan)
    closing = scenario in ('closing', 'cycle')
    c = {'complete': complete, 'band_rms': t['worst_band_rms_mps'] < LIMITS['band_rms_mps']
         if math.isfinite(t['worst_band_rms_mps']) else None}
    if closing:
        c['zones'] = (not s['limit_violations'] and s['speed_at_mold_protection_mps'] <= LIMITS['mold_protection_mps']
                      and s['speed_at_die_kiss_mps'] <= LIMITS['die_kiss_mps'])
        lock = s.get('lock_position_m')
        c['lock'] = lock is not None and math.isfinite(lock) and LIMITS['lock_m'][0] <= lock <= LIMITS['lock_m'][1]
        target = clamp_percent / 100.0 * NOMINAL_CLAMP_N
        f = s.get('clamp_force_settled_n')
        c['force'] = f is not None and math.isfinite(f) and abs(f - target) <= LIMITS['force_tol'] * target
        c['peak'] = s['peak_clamp_force_n'] <= LIMITS['peak_max'] * target
    return c


def _band(x):
    import numpy as np
    from scipy.signal import butter, sosfiltfilt
    from clamp_harness.tracking import BAND_HZ
    return sosfiltfilt(butter(4, BAND_HZ, btype='bandpass', fs=1000.0, output='sos'), np.nan_to_num(x))


def stretch_diagnosis(result) -> list[dict]:
    """Per constant-reference stretch (clamp_harness.tracking): the 5-30 Hz RMS of v - v_ref as judged (whole-run
    band pass), of v - v_set (the set point the controller tracks: + the position loop), of the stretch's own error
    alone (linear trend removed, band-passed inside the stretch), of the first 100 ms and of the rest, the spectral
    peak in the band, the mean error, and the band RMS of the command's feed-forward and PI terms [V]."""
    import numpy as np
    from scipy.signal import detrend, periodogram
    from clamp_harness.summary import run_trace
    from clamp_harness.tracking import constant_reference_stretches
    from clamp_controller.telegrams import COMMAND_DIAGNOSTIC_FIELDS
    from clamp_io import topics
    tr = run_trace(result)
    cm = result.recording.rows[topics.CONTROLLER_COMMAND.name][:tr.n]
    i_set = len(topics.COMMAND_FIELDS) + COMMAND_DIAGNOSTIC_FIELDS.index('setpoint_mps')
    v_set = np.array([p[i_set] for _, p in cm])
    err = tr.v_at_tick_mps - tr.v_ref_mps
    b_ref, b_set = _band(err), _band(tr.v_at_tick_mps - v_set)
    b_ff, b_pid = _band(tr.u_ff_v), _band(tr.u_pid_v)
    rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan
    out = []
    for st in constant_reference_stretches(tr):
        i, j = int(round(st.start_s * 1000)), int(round(st.end_s * 1000))
        e = 20
        seg = err[i:j]
        own = _band(detrend(seg))[e:-e]
        f, pw = periodogram(detrend(seg), fs=1000.0, window='hann', nfft=4096)
        band = (f >= 5.0) & (f <= 30.0)
        out.append({'phase': st.phase, 'start_s': st.start_s, 'end_s': st.end_s, 'v_ref_mps': st.v_ref_mps,
                    'band_rms_mps': st.band_rms_mps, 'band_rms_vs_v_set_mps': rms(b_set[i + e:j - e]),
                    'band_rms_stretch_alone_mps': rms(own), 'band_rms_first_100ms_mps': rms(b_ref[i + e:i + 100]),
                    'band_rms_after_100ms_mps': rms(b_ref[i + 100:j - e]),
                    'peak_hz': float(f[band][np.argmax(pw[band])]), 'mean_error_mps': float(np.mean(seg)),
                    'rms_error_mps': rms(seg), 'band_u_ff_v': rms(b_ff[i + e:j - e]),
                    'band_u_pid_v': rms(b_pid[i + e:j - e])})
    return out


def diagnose_part(out: Path, fitted_model=None) -> list[dict]:
    import numpy as np
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from clamp_harness.summary import run_trace
    r, _, _, _ = run_one('cycle', 0.0, 100.0, fitted_model)
    rows = stretch_diagnosis(r)
    head = ('| phase | stretch [s] | v_ref [m/s] | 5-30 Hz RMS of v - v_ref (as judged) | of v - v_set | stretch '
            'alone | first 100 ms | after | peak [Hz] | mean error | RMS error | u_ff band [V] | u_pid band [V] |')
    lines = ['5-30 Hz content per constant-reference stretch, one cycle (0 t, 100 %, ' +
             ('fitted' if fitted_model else 'nominal') + ' plant); speeds in mm/s', '', head, '|' + '---|' * 13]
    print(head)
    for d in rows:
        line = (f"| {d['phase']} | {d['start_s']:.3f}-{d['end_s']:.3f} | {d['v_ref_mps']:+.3f} | "
                f"{d['band_rms_mps'] * 1e3:.1f} | {d['band_rms_vs_v_set_mps'] * 1e3:.1f} | "
                f"{d['band_rms_stretch_alone_mps'] * 1e3:.1f} | {d['band_rms_first_100ms_mps'] * 1e3:.1f} | "
                f"{d['band_rms_after_100ms_mps'] * 1e3:.1f} | {d['peak_hz']:.1f} | {d['mean_error_mps'] * 1e3:+.1f} | "
                f"{d['rms_error_mps'] * 1e3:.1f} | {d['band_u_ff_v']:.3f} | {d['band_u_pid_v']:.3f} |")
        lines.append(line)
        print(line, flush=True)
    (out / 'ripple_diagnosis.md').write_text('\n'.join(lines) + '\n')
    (out / 'ripple_diagnosis.json').write_text(json.dumps(rows, indent=1) + '\n')
    tr = run_trace(r)
    from clamp_io import topics
    an = np.array([p for _, p in r.recording.rows[topics.PLANT_ANALOG.name][:tr.n]])
    fig, ax = plt.subplots(5, 3, figsize=(15, 12), sharex='col')
    for c, ph in enumerate(('clamping', 'hold', 'easing')):
        st = [d for d in rows if d['phase'] == ph]
        if not st:
            continue
        t0, t1 = st[0]['start_s'] - 0.1, st[0]['end_s'] + 0.1
        s = (tr.t_s >= t0) & (tr.t_s <= t1)
        t = tr.t_s[s]
        ax[0, c].plot(t, tr.v_at_tick_mps[s], label='v (true)')
        ax[0, c].plot(t, tr.v_ref_mps[s], label='v_ref')
        ax[0, c].plot(t, tr.v_est_mps[s], lw=0.6, label='v_est')
        ax[0, c].set_title(f"{ph} {st[0]['start_s']:.2f}-{st[0]['end_s']:.2f} s")
        ax[1, c].plot(t, _band(tr.v_at_tick_mps - tr.v_ref_mps)[s] * 1e3, label='5-30 Hz of v - v_ref [mm/s]')
        ax[2, c].plot(t, tr.u_ff_v[s], label='u_ff [V]')
        ax[2, c].plot(t, tr.valve_v[s], lw=0.8, label='valve [V]')
        ax[3, c].plot(t, tr.u_pid_v[s], label='u_pid (+ damping) [V]')
        ax[4, c].plot(t, an[s, topics.ANALOG_FIELDS.index('p_a_pa')] / 1e5, label='p_A [bar]')
        ax[4, c].plot(t, an[s, topics.ANALOG_FIELDS.index('p_b_pa')] / 1e5, label='p_B [bar]')
        for a in ax[:, c]:
            a.axvspan(st[0]['start_s'], st[0]['end_s'], color='0.9')
            a.legend(fontsize=7)
    ax[4, 1].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(out / 'ripple_diagnosis.png', dpi=80)
    return rows


def run_one(scenario, mold, cp, fitted_model=None, overrides=None, max_duration_s=15.0):
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.summary import run_summary
    from clamp_harness.tracking import tracking_report
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    if fitted_model:
        ov.setdefault('plant', {})['fitted_model'] = str(fitted_model)
        ov.setdefault('controller', {})['ff_model_file'] = str(fitted_model)
    t0 = time.perf_counter()
    r = run_in_process(scenario, RunOptions(mold_mass_kg=mold, clamp_percent=cp, actuator='hydraulic',
                                            max_duration_s=max_duration_s, overrides=ov))
    wall = time.perf_counter() - t0
    return r, run_summary(r), tracking_report(r), wall


def runs_part(out: Path, molds, clamps, fitted_model=None) -> list[dict]:
    rows = []
    print(f"{'model':>7} {'scenario':>8} {'mold':>6} {'clamp':>5} {'dur [s]':>7} {'v_mp':>6} {'v_dk':>6} {'lock [mm]':>9} "
          f"{'F/F_set':>8} {'peak':>6} {'band [mm/s]':>11} {'worst stretch':>24} {'wall [s]':>8} criteria")
    label = 'fitted' if fitted_model else 'nominal'
    for mold in molds:
        for cp in clamps:
            for scenario in ('closing', 'opening', 'cycle'):
                _, s, t, wall = run_one(scenario, mold, cp, fitted_model)
                c = judge(scenario, cp, s, t)
                target = cp / 100.0 * NOMINAL_CLAMP_N
                f = s.get('clamp_force_settled_n')
                ws = t['worst_stretch']
                row = {'model': label, 'scenario': scenario, 'mold_mass_kg': mold, 'clamp_percent': cp,
                       'duration_s': s.get('duration_s'), 'speed_at_mold_protection_mps': s['speed_at_mold_protection_mps'],
                       'speed_at_die_kiss_mps': s['speed_at_die_kiss_mps'], 'lock_position_m': s.get('lock_position_m'),
                       'clamp_force_ratio': (f / target) if f is not None and math.isfinite(f) else None,
                       'peak_clamp_force_ratio': s['peak_clamp_force_n'] / target,
                       'limit_violations': len(s['limit_violations']), 'failure': s.get('failure'),
                       'worst_band_rms_mps': t['worst_band_rms_mps'], 'worst_stretch': ws, 'stretches': t['stretches'],
                       'wall_s': wall, 'criteria': c}
                rows.append(row)
                fr = row['clamp_force_ratio']
                lock = s.get('lock_position_m')
                print(f"{label:>7} {scenario:>8} {mold:6.0f} {cp:5.0f} {s.get('duration_s') or math.nan:7.3f} "
                      f"{s['speed_at_mold_protection_mps']:6.3f} {s['speed_at_die_kiss_mps']:6.3f} "
                      f"{(lock * 1e3) if lock is not None and math.isfinite(lock) else math.nan:9.3f} "
                      f"{fr if fr is not None else math.nan:8.4f} {row['peak_clamp_force_ratio']:6.3f} "
                      f"{t['worst_band_rms_mps'] * 1e3:11.2f} "
                      f"{(ws['phase'] + ' %.2f-%.2f s' % (ws['start_s'], ws['end_s'])) if ws else '-':>24} {wall:8.1f} "
                      + ' '.join(f'{k}={"ok" if v else ("-" if v is None else "FAIL")}' for k, v in c.items()),
                      flush=True)
    for name, mold, ov in (('obstacle', 0.0, {'plant': {'obstacle_stiffness_n_per_m': 50e6, 'obstacle_gap_m': 0.02}}),
                           ('obstacle', 15000.0, {'plant': {'obstacle_stiffness_n_per_m': 50e6, 'obstacle_gap_m': 0.02}}),
                           ('sensor_fault', 0.0, SENSOR_FAULT),
                           ('sensor_fault_die_kiss', 0.0, SENSOR_FAULT_DIE_KISS)):
        _, s, t, wall = run_one('closing', mold, 100.0, fitted_model, ov, max_duration_s=3.0)
        ok = math.isfinite(t['rest_after_stop_s']) and t['rest_after_stop_s'] <= LIMITS['rest_s']
        stopped = 'obstacle' if name == 'obstacle' else 'sensor_fault'
        rows.append({'model': label, 'scenario': f'stop:{name}', 'mold_mass_kg': mold, 'clamp_percent': 100.0,
                     'stop_t_s': t['stop_t_s'], 'rest_after_stop_s': t['rest_after_stop_s'],
                     'limit_violations': len(s['limit_violations']), 'events': s['controller_events'], 'wall_s': wall,
                     'criteria': {'stopped': stopped in s['controller_events'], 'rest': ok,
                                  'zones': not s['limit_violations']}})
        print(f"{label:>7} stop:{name:<13} mold {mold:6.0f}: stop at {t['stop_t_s']:.3f} s, |v| < 1 mm/s after "
              f"{t['rest_after_stop_s']:.3f} s (limit {LIMITS['rest_s']} s) {'ok' if ok else 'FAIL'}; "
              f"violations {len(s['limit_violations'])}", flush=True)
    return rows


def write_runs(out: Path, rows: list[dict]) -> None:
    (out / 'runs.json').write_text(json.dumps(rows, indent=1, default=str) + '\n')
    lines = ['| model | run | mold [kg] | clamp [%] | duration [s] | v_mp max | v_dk max | lock [mm] | F / F_set | '
             'peak | 5-30 Hz RMS [mm/s] (worst stretch) | rest after stop [s] | criteria |', '|' + '---|' * 13]
    for r in rows:
        crit = ', '.join(f'{k} {"ok" if v else ("-" if v is None else "FAIL")}' for k, v in r['criteria'].items())
        if r['scenario'].startswith('stop:'):
            lines.append(f"| {r['model']} | {r['scenario']} | {r['mold_mass_kg']:.0f} | 100 | | | | | | | | "
                         f"{r['rest_after_stop_s']:.3f} | {crit} |")
            continue
        lock = r['lock_position_m']
        ws = r['worst_stretch']
        lines.append(f"| {r['model']} | {r['scenario']} | {r['mold_mass_kg']:.0f} | {r['clamp_percent']:.0f} | "
                     f"{r['duration_s']:.3f} | {r['speed_at_mold_protection_mps']:.3f} | {r['speed_at_die_kiss_mps']:.3f} | "
                     f"{'' if lock is None or not math.isfinite(lock) else '%.3f' % (lock * 1e3)} | "
                     f"{'' if r['clamp_force_ratio'] is None else '%.4f' % r['clamp_force_ratio']} | "
                     f"{r['peak_clamp_force_ratio']:.4f} | {r['worst_band_rms_mps'] * 1e3:.2f}"
                     f"{' (%s %.2f-%.2f s)' % (ws['phase'], ws['start_s'], ws['end_s']) if ws else ''} | | {crit} |")
    (out / 'runs.md').write_text('\n'.join(lines) + '\n')


def stop_bound_part(out: Path, fitted_model=None) -> dict:
    """The sensor-fault stop (position frozen at the fast stroke, closing 0 t 100 %) against the fastest stop the
    circuit allows: B at its relief, A at its cavitation floor, F_max = p_relief A_B - p_floor A_A on the effective
    mass the run shows (least squares F_cyl = M a + c over the braking), after the spool's lag, the I/O delay and
    B's compression to the relief: t_min = tau_spool + t_io + C_B (p_relief - p_B0) / (A_B v_0) + v_0 M / F_max.
    -> stop_bound.md/.json/.png (nominal and, with --fitted-model, the twin)."""
    import numpy as np
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from clamp_harness.summary import run_trace
    from clamp_io import topics
    from clamp_plant.build import load_machine, make_actuator
    models = [('nominal', None)] + ([('fitted', fitted_model)] if fitted_model else [])
    rows, fig = [], None
    fig, ax = plt.subplots(3, len(models), figsize=(6.5 * len(models), 9), squeeze=False, sharex='col')
    for c, (label, fm) in enumerate(models):
        r, s, t, _ = run_one('closing', 0.0, 100.0, fm, SENSOR_FAULT, max_duration_s=2.0)
        machine = {'fitted_model': str(fm or ''), 'machine_spec': '', 'mold_mass_kg': 0.0, 'lsp_mass_scale': 1.0,
                   'actuator': 'hydraulic'}
        spec, _, meta = load_machine(machine, None)
        act = make_actuator('hydraulic', spec, 1.0, meta)
        tr = run_trace(r)
        an = np.array([p for _, p in r.recording.rows[topics.PLANT_ANALOG.name][:tr.n]])
        p_a = an[:, topics.ANALOG_FIELDS.index('p_a_pa')]
        p_b = an[:, topics.ANALOG_FIELDS.index('p_b_pa')]
        k0 = int(round(t['stop_t_s'] * 1000))
        v = tr.v_mps
        v0 = float(v[k0])
        # the braking: from the stop until the speed has fallen to 10 % of v0
        k1 = k0 + int(np.argmax(np.abs(v[k0:]) < 0.1 * abs(v0)))
        a = np.gradient(v, 1e-3)
        sel = slice(k0 + 20, k1)
        A = np.vstack([-a[sel], np.ones(k1 - k0 - 20)]).T      # F_cyl > 0 pushes closing, v < 0 (DESIGN.md)
        mass, offset = np.linalg.lstsq(A, tr.cylinder_force_n[sel], rcond=None)[0]
        f_max = act.params.relief_pressure_pa * act.area_b_m2 - act.floor * act.area_a_m2
        c_b = act.chamber_volumes_m3(float(tr.q_m[k0]))[1] / act.beta
        t_compress = c_b * max(0.0, act.params.relief_pressure_pa - float(p_b[k0])) / (act.area_b_m2 * abs(v0))
        t_onset = act.params.spool_time_constant_s + spec.io.io_delay_s + t_compress
        t_brake = abs(v0) * mass / f_max
        row = {'model': label, 'stop_t_s': t['stop_t_s'], 'speed_at_stop_mps': v0, 'effective_mass_kg': float(mass),
               'force_offset_n': float(offset), 'max_braking_force_n': float(f_max), 'onset_s': t_onset,
               'braking_s': t_brake, 'bound_s': t_onset + t_brake, 'rest_after_stop_s': t['rest_after_stop_s'],
               'peak_p_b_pa': float(p_b[k0:].max()), 'min_p_a_pa': float(p_a[k0:].min()),
               'target_s': LIMITS['rest_s']}
        rows.append(row)
        print(f"{label}: v0 {v0:+.3f} m/s, M_eff {mass / 1e3:.1f} t, F_max {f_max / 1e3:.0f} kN: bound "
              f"{t_onset * 1e3:.0f} ms onset + {t_brake * 1e3:.0f} ms braking = {row['bound_s']:.3f} s; "
              f"the stop: rest after {t['rest_after_stop_s']:.3f} s (target {LIMITS['rest_s']} s)", flush=True)
        tt = (np.arange(tr.n) - k0) * 1e-3
        w = (tt >= -0.05) & (tt <= 0.8)
        ideal = np.where(tt < t_onset, abs(v0), np.maximum(0.0, abs(v0) - (tt - t_onset) * f_max / mass))
        ax[0, c].plot(tt[w], -v[w], label='|v| (true), the stop')
        ax[0, c].plot(tt[w], ideal[w], '--', label=f'bound: B at relief, A cavitated ({row["bound_s"]:.3f} s)')
        ax[0, c].axvline(LIMITS['rest_s'], color='r', lw=0.8, label='0.2 s target')
        ax[0, c].axvline(t['rest_after_stop_s'], color='k', lw=0.8, ls=':',
                         label=f"|v| < 1 mm/s from {t['rest_after_stop_s']:.3f} s")
        ax[0, c].set_ylabel('closing speed [m/s]')
        ax[0, c].set_title(f'sensor-fault stop, {label} plant, 0 t')
        ax[1, c].plot(tt[w], p_a[w] / 1e5, label='p_A')
        ax[1, c].plot(tt[w], p_b[w] / 1e5, label='p_B')
        ax[1, c].axhline(act.params.relief_pressure_pa / 1e5, color='r', lw=0.8, label='relief')
        ax[1, c].set_ylabel('bar')
        ax[2, c].plot(tt[w], tr.valve_v[w], label='valve [V]')
        ax[2, c].plot(tt[w], tr.cylinder_force_n[w] / 1e5, label='F_cyl [100 kN]')
        ax[2, c].set_xlabel('time after the stop [s]')
        for x in ax[:, c]:
            x.legend(fontsize=7)
            x.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / 'stop_bound.png', dpi=80)
    (out / 'stop_bound.json').write_text(json.dumps(rows, indent=1) + '\n')
    lines = ['Sensor-fault stop (position frozen at the fast stroke, 0 t, 100 %) against the fastest stop the circuit '
             'allows (B at the relief, A at its cavitation floor); `benchmarks/hydraulic_control.py --part stopbound`',
             '', '| model | v at stop [m/s] | M_eff [t] | F_max [kN] | onset [ms] | braking [ms] | bound [s] | '
             'the stop: rest after [s] | peak p_B [bar] | min p_A [bar] |', '|' + '---|' * 10]
    for r in rows:
        lines.append(f"| {r['model']} | {r['speed_at_stop_mps']:+.3f} | {r['effective_mass_kg'] / 1e3:.1f} | "
                     f"{r['max_braking_force_n'] / 1e3:.0f} | {r['onset_s'] * 1e3:.0f} | {r['braking_s'] * 1e3:.0f} | "
                     f"{r['bound_s']:.3f} | {r['rest_after_stop_s']:.3f} | {r['peak_p_b_pa'] / 1e5:.0f} | "
                     f"{r['min_p_a_pa'] / 1e5:.1f} |")
    lines.append('')
    lines.append('complete')
    (out / 'stop_bound.md').write_text('\n'.join(lines) + '\n')
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--part', choices=('loop', 'runs', 'diagnose', 'stopbound', 'all'), default='all')
    ap.add_argument('--fitted-model', default=None, help='also run on the twin this fitted-model file describes')
    ap.add_argument('--molds', type=float, nargs='+', default=[0.0, 5000.0, 10000.0, 15000.0])
    ap.add_argument('--clamp', type=float, nargs='+', default=[100.0, 60.0])
    ap.add_argument('--out', default='reports/hydraulic_control')
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if a.part in ('loop', 'all'):
        loop_part(out)
    if a.part in ('diagnose', 'all'):
        diagnose_part(out)
    if a.part in ('stopbound', 'all'):
        stop_bound_part(out, a.fitted_model)
    if a.part in ('runs', 'all'):
        rows = runs_part(out, a.molds, a.clamp)
        if a.fitted_model:
            rows += runs_part(out, a.molds, a.clamp, a.fitted_model)
        write_runs(out, rows)
        met = sum(all(v is not False for v in r['criteria'].values()) for r in rows)
        print(f'runs: {met}/{len(rows)} meet every criterion that applies to them')
    print(f'wrote {out} in {time.perf_counter() - t0:.0f} s (host shared with three other jobs)')


if __name__ == '__main__':
    main()
