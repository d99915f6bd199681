#!/usr/bin/env python3
"""Issue 13 must-show 5: record -> fit -> tune -> deploy on a machine that is not the twin.

    nice .venv/bin/python benchmarks/standin_deploy.py [--quick] [--out reports/standin] [--fresh]
        [--tune-cycles 6] [--online-cycles 3] [--molds KG ...] [--jobs N]
        [--stages NAME ...]

The machine is the stand-in of tests/standin/standin_plant.py (the split-A twin with friction +20 %, masses
+10 %, valve flow -15 %, spool lag +50 %, bulk modulus -40 %, a laminar seal leak A <-> B (since then a library
effect: piston_leakage) and a spool hysteresis (play 3 % of the full opening) that the candidate library does not
have), attached through the plant interface only. Stages (each one's output written atomically under OUT/stages/
with its `complete` flag and the digest of its inputs; reused on a rerun when that digest is unchanged, redone
when it is not; --fresh redoes them; --stages runs only the named ones, using what the others left):

record       the sidecar stock controller replica (clamp_controller.stock, M01's sidecar gains and profile) on the
             stand-in: cycles at 0 / 5 / 10 / 15 t, 100 %, and 10 t at 60 % -> OUT/recordings/S0*.csv + .json (the
             measurement format of data/measurements: ADC position and pressures, the DAC command, the reference,
             differential and phase per 1 ms row). These runs are also the stand-in's STOCK cycles.
validate     `clamp validate` (the CLI, as a user) on them -> OUT/val/fitted_model.json (fit S01 S03 S04 S05,
             hold out S02; --quick: fit both recordings). Keyed on the recordings' bytes and the fit's code: a
             rerun whose recordings came out the same reuses it.
per mold M:
  twin_stock_M  the stock controller and profile on the fitted twin (the twin's own stock cycle).
  stock_standin_M  the stand-in's stock cycle with the reference's contact at the stand-in's own (the cut's base).
  tune_M        `clamp tune cycle --actuator hydraulic --fitted-model OUT/val/fitted_model.json --mold-mass M
                --cycles N --write-params OUT/params/cycle_<M>t.yaml` (project margins): one params file per mold
                (it carries the mold's tuned points and mold mass).
  twin_trace_M  the written file on the twin (`clamp simulate cycle --params FILE` in process), for the figure.
  deploy_M      the written params file loaded (scenarios.node_values with params_file: the provenance checks of
                `clamp simulate --params`) on the stand-in: one run at the deployed points (the figure's and the
                per-phase times'), then online C2C (clamp_harness.tune.tune with plant_factory = the stand-in, no
                injected variation; the band corners and step checks on the twin, as deployed) for --online-cycles
                cycles; every cycle judged (no violation, zone maxima of the true speed, lock 1.0 +- 0.25 mm, clamp
                force +- 2 %, peak <= 102 %).
record_no_play, validate_no_play  (full run) the same stand-in without the spool play, recorded and fitted the same
             way: what the hysteresis does to the fit (the leak-free control of the earlier run is not repeated: the
             leak is now a library effect, judged against its truth instead).
directions   (full run) each deviation alone and its opposite on the split-A twin, closing at 10 t, the
             flow-valve controller with the hydraulic profile: do they erode the margins as the table claims?
report       OUT/report.md, OUT/report.json, OUT/velocity_vs_position.png from the stage files that exist.

--jobs N (default 1): the per-mold chains (and the controls) in N worker processes of this script (--molds M
--stages ...), after record and validate; each worker writes its own stage files, the report is assembled from
them. --quick: molds 0 t only (recordings 0 t 100 % and 10 t 60 %), tune 4 cycles, 1 online cycle, no controls.
Ctrl-C: the finished stages stay; the report is written from what exists (complete: false).
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'standin'))     # the stand-in machine (one copy, in tests/)
sys.path.insert(0, str(ROOT / 'benchmarks'))

import standin_plant as sp                               # noqa: E402

CLAMP = str(Path(sys.executable).parent / 'clamp')
SIDECAR = ROOT / 'data' / 'measurements' / 'M01.json'    # the stock controller's gains and profile
FULL_CONDITIONS = (('S01', 0.0, 100.0), ('S02', 5000.0, 100.0), ('S03', 10000.0, 100.0), ('S04', 15000.0, 100.0),
                   ('S05', 10000.0, 60.0))
QUICK_CONDITIONS = (('S01', 0.0, 100.0), ('S05', 10000.0, 60.0))
FULL_MOLDS = (0.0, 5000.0, 10000.0, 15000.0)
LIMITS = {'mold_protection_mps': 0.68, 'die_kiss_mps': 0.24, 'lock_m': (0.75e-3, 1.25e-3), 'force_tol': 0.02,
          'peak_max': 1.02, 'first_cycle_cut': 0.05}
POSITION_NOISE_M = 2e-5            # the rack's position-sensor noise on the recordings (40 um resolution sensor)


def log(msg: str) -> None:
    print(f'[{time.strftime("%H:%M:%S")}] {msg}', file=sys.stderr, flush=True)


def _write(path: Path, data: dict, complete: bool) -> None:
    from clamp_harness.outputs import write_json
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, data, complete, force=True, what='stage result')


def _done(path: Path, fresh: bool) -> dict | None:
    if fresh:
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if data.get('complete') else None


def _running_elsewhere(marker: Path) -> bool:
    """A stage another invocation of this benchmark is running (its marker names a live process)."""
    try:
        pid = int(marker.read_text().strip())
    except (OSError, ValueError):
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True


def _digest(*parts) -> str:
    """The digest of a stage's inputs (JSON-able parts; Paths by their bytes)."""
    h = hashlib.sha256()
    for x in parts:
        if isinstance(x, Path):
            h.update(x.read_bytes() if x.exists() else b'<missing>')
        else:
            h.update(json.dumps(x, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


_SRC_CACHE: dict = {}


def src_digest(*packages: str, standin: bool = True) -> str:
    """The code a stage ran (committed tree of src/<package> and of the stand-in, plus any uncommitted change of
    them): a merge or an edit of that code makes the stages that used it stale. This script's own stage code is
    not in it (an edit of the report would redo every tuning): after changing a stage, rerun it with --stages NAME
    --fresh."""
    key = (packages or ('',)) + (standin,)
    if key not in _SRC_CACHE:
        paths = [f'src/{p}' if p else 'src' for p in key[:-1]] + (['tests/standin/standin_plant.py'] if standin else [])
        git = lambda *a: subprocess.run(['git', '-C', str(ROOT), *a], capture_output=True, text=True).stdout  # noqa: E731
        trees = [git('rev-parse', f'HEAD:{x}').strip() for x in paths]
        dirty = git('diff', 'HEAD', '--', *paths)
        _SRC_CACHE[key] = _digest(trees, dirty)
    return _SRC_CACHE[key]


def _sidecar() -> dict:
    return json.loads(SIDECAR.read_text())


def stock_overrides() -> dict:
    from clamp_controller.stock import sidecar_values
    from clamp_reference.params import from_sidecar_profile
    sc = _sidecar()
    return {'reference': from_sidecar_profile(sc['profile']), 'controller': sidecar_values(sc)}


def judge(s: dict, clamp_percent: float) -> dict:
    """Every criterion of one cycle: zones on the true speed (and no violation of any kind), lock, force."""
    from clamp_plant.spec import MachineSpec
    nominal = MachineSpec.load().clamping.max_clamp_force_n
    target = clamp_percent / 100.0 * nominal
    lock = s.get('lock_position_m', math.nan)
    f = s.get('clamp_force_settled_n', math.nan)
    peak = s.get('peak_clamp_force_n', math.nan)
    vmp, vdk = s.get('speed_at_mold_protection_mps', math.nan), s.get('speed_at_die_kiss_mps', math.nan)
    c = {'no_violation': not s.get('limit_violations') and not s.get('violations'),
         'zones': bool(vmp <= LIMITS['mold_protection_mps'] and vdk <= LIMITS['die_kiss_mps']),
         'lock': bool(LIMITS['lock_m'][0] <= lock <= LIMITS['lock_m'][1]),
         'force': bool(abs(f - target) <= LIMITS['force_tol'] * target),
         'peak': bool(peak <= LIMITS['peak_max'] * target)}
    return {'checks': c, 'ok': all(c.values()), 'v_mp_max_mps': vmp, 'v_dk_max_mps': vdk, 'lock_mm': 1e3 * lock,
            'force_ratio': f / target, 'peak_ratio': peak / target}


def _trace(result) -> dict:
    from clamp_harness.summary import run_trace
    tr = run_trace(result)
    closing = np.isin(tr.phase, ('closing', 'clamping'))
    return {'q_m': tr.q_m[closing][::5].tolist(), 'v_mps': tr.v_mps[closing][::5].tolist()}


def phase_times(result) -> dict:
    """Where the cycle's time goes: seconds per reference phase from the closing command to the open end, the
    closing split at the zone starts (fast stroke to the mold-protection start, the mold-protection zone, the
    die-kiss zone to contact = the end of the closing phase)."""
    from clamp_harness.summary import run_trace
    from clamp_plant.spec import MachineSpec
    tr = run_trace(result)
    prof = MachineSpec.load().profile
    t_of = {}
    for ph in ('closing', 'clamping', 'hold', 'easing', 'opening'):
        t_of[ph] = 1e-3 * int(np.count_nonzero(tr.phase == ph))
    closing = np.nonzero(tr.phase == 'closing')[0]
    out = {'phases_s': t_of}
    if closing.size:
        q = tr.q_m[closing]
        x_mp, x_dk = prof.mold_protection_start_m, prof.die_kiss_position_m
        out['closing_split_s'] = {'to_mold_protection': 1e-3 * int(np.count_nonzero(q > x_mp)),
                                  'mold_protection_zone': 1e-3 * int(np.count_nonzero((q <= x_mp) & (q > x_dk))),
                                  'die_kiss_zone': 1e-3 * int(np.count_nonzero(q <= x_dk))}
    return out


# ----------------------------------------------------------------------------------------------- stages
def stage_directions(machine_folder: Path) -> dict:
    """Each deviation alone (and its opposite) on the split-A twin, closing 10 t, flow-valve controller."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    base = sp.NONE
    cases = {'base': base}
    for name, factor in (('friction', 1.2), ('mass', 1.1), ('valve_flow', 0.85), ('spool_lag', 1.5),
                         ('bulk_modulus', 0.6)):
        cases[f'{name} x{factor:g}'] = dataclasses.replace(base, **{name: factor})
        cases[f'{name} x{2 - factor:g} (opposite)'] = dataclasses.replace(base, **{name: 2.0 - factor})
    cases['leak only'] = dataclasses.replace(base, leak_m3_per_s_pa=sp.NOMINAL.leak_m3_per_s_pa)
    cases[f'spool play {100 * sp.NOMINAL.spool_play:g} % only'] = dataclasses.replace(base,
                                                                                  spool_play=sp.NOMINAL.spool_play)
    cases[f'spool play {200 * sp.NOMINAL.spool_play:g} % only'] = dataclasses.replace(
        base, spool_play=2.0 * sp.NOMINAL.spool_play)
    cases['all but the spool play'] = dataclasses.replace(sp.NOMINAL, spool_play=0.0)
    cases['all (the stand-in)'] = sp.NOMINAL
    rows = {}
    import tempfile
    scratch = Path(tempfile.mkdtemp(prefix='standin-directions-'))     # the one-deviation model files: scratch
    for name, dev in cases.items():
        m = sp.StandinMachine(scratch, dev)
        # the run's parameters describe the base twin (split A: the controller's feed-forward model, the contact
        # position of the reference and the controller); the plant stepped is the stand-in
        opts = RunOptions(actuator='hydraulic', mold_mass_kg=10000.0, fitted_model=str(sp.BASE_MODEL))
        t0 = time.perf_counter()
        s = measure(run_in_process('closing', opts, plant=m.plant(10000.0, 100.0)), None)
        rows[name] = {'margins_m': s['margins_m'], 'violations': len(s['limit_violations']),
                      'duration_s': s['duration_s'], 'lock_position_m': s.get('lock_position_m'),
                      'v_mp_max_mps': s['speed_at_mold_protection_mps'],
                      'v_dk_max_mps': s['speed_at_die_kiss_mps'], 'wall_s': time.perf_counter() - t0}
        log(f'  directions {name}: margins mp {1e3 * s["margins_m"]["mold_protection"]:.1f} / dk '
            f'{1e3 * s["margins_m"]["die_kiss"]:.1f} mm, violations {len(s["limit_violations"])}')
    return {'rows': rows, 'scenario': 'closing', 'mold_mass_kg': 10000.0}


def write_recording(folder: Path, rid: str, mold_kg: float, clamp_percent: float, result) -> dict:
    """The run as a measurement (CSV + JSON sidecar of data/measurements' format), written atomically."""
    from clamp_io import topics
    from stock_closed_loop import loop_columns
    cols = loop_columns(result.recording)
    n = len(cols['valve_v'])
    q = cols['crosshead_position_m']
    pa, pb = cols['p_a_pa'] / 1e5, cols['p_b_pa'] / 1e5
    u, diff = cols['valve_v'], cols['differential_on']
    vref, phase = cols['v_ref_mps'], cols['phase_code']
    ok = np.isfinite(q) & np.isfinite(pa) & np.isfinite(pb) & np.isfinite(u) & np.isfinite(vref) & np.isfinite(phase)
    names = np.array([topics.PHASE_NAMES[int(x)] if np.isfinite(x) else '' for x in phase])
    ok &= np.isin(names, ('closing', 'clamping', 'hold', 'easing', 'opening'))   # the recordings' phases (no 'done')
    n_ok = int(np.argmin(ok)) if not ok.all() else n          # the leading rows where every column is known
    lines = ['t_s,crosshead_position_m,p_a_bar,p_b_bar,valve_command_v,reference_velocity_mps,differential_on,phase']
    for k in range(n_ok):
        lines.append(f'{k / 1000:.3f},{q[k]:.8f},{pa[k]:.6f},{pb[k]:.6f},{u[k]:.6f},{vref[k]:.6f},'
                     f'{int(diff[k] > 0.5)},{topics.PHASE_NAMES[int(phase[k])]}')
    sc = _sidecar()
    sc.update(recording_id=rid, file=f'{rid}.csv', machine_id=sp.MACHINE_ID,
              machine='stand-in of tests/standin/standin_plant.py (not the twin): split-A twin with deviations '
                      'and a seal leak A<->B',
              description=f'full cycle, mold {mold_kg / 1000:g} t, clamp {clamp_percent:g} %, sidecar stock '
                          'controller and profile (M01\'s), recorded in simulation',
              mold_mass_kg=mold_kg, clamp_percent=clamp_percent,
              clamp_force_setpoint_kN=12000.0 * clamp_percent / 100.0, n_samples=n_ok, duration_s=(n_ok - 1) / 1000)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in ((f'{rid}.csv', '\n'.join(lines) + '\n'), (f'{rid}.json', json.dumps(sc, indent=2) + '\n')):
        tmp = folder / f'.{name}.tmp'
        tmp.write_text(text)
        tmp.replace(folder / name)
    return {'csv': str(folder / f'{rid}.csv'), 'rows': n_ok}


def stage_record(out: Path, conditions, scenario: str = 'cycle', dev=None, folder: str = 'recordings',
                 reference: dict | None = None) -> dict:
    """The stock controller's runs on the stand-in as recordings (``reference``: profile values on top of the
    sidecar's, e.g. a shorter hold for a short test)."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    machine = sp.StandinMachine(out / 'machine', dev or sp.NOMINAL)
    rows = {}
    for i, (rid, mold, clamp) in enumerate(conditions):
        ov = stock_overrides()
        ov['reference'].update(reference or {})
        ov['io_rack'] = {'position_noise_m': POSITION_NOISE_M, 'fault_seed': 100 + i}
        opts = RunOptions(actuator='hydraulic', mold_mass_kg=mold, clamp_percent=clamp, overrides=ov,
                          max_duration_s=12.0)
        t0 = time.perf_counter()
        plant = machine.plant(mold, clamp)
        result = run_in_process(scenario, opts, plant=plant)
        s = measure(result, None)
        rec = write_recording(out / folder, rid, mold, clamp, result)
        rows[rid] = {'mold_mass_kg': mold, 'clamp_percent': clamp, 'stock_duration_s': s['duration_s'],
                     'stock_closing_s': s.get('closing_duration_s'), 'failure': result.failure,
                     'stock_violations': s['limit_violations'], 'stock_margins_m': s['margins_m'],
                     'stock_judged': judge(s, clamp), 'leak_volume_l': 1e3 * plant.leak_volume_m3,
                     'trace': _trace(result), 'wall_s': time.perf_counter() - t0, **phase_times(result), **rec}
        log(f'  record {rid} ({mold / 1000:g} t, {clamp:g} %): stock cycle {s["duration_s"]:.4f} s, violations '
            f'{len(s["limit_violations"])}, leak {1e3 * plant.leak_volume_m3:.2f} l, {rows[rid]["wall_s"]:.0f} s wall')
    return {'recordings': rows, 'machine_model_file': str(machine.model_file), 'deviations': machine.dev.__dict__}


def stage_stock_standin(out: Path, mold: float) -> dict:
    """The stand-in's stock cycle (the sidecar stock controller and profile) with the reference's contact position
    set to the stand-in's own (the recordings ran with the nominal spec's, ~10 mm early: see the report)."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    machine = sp.StandinMachine(out / 'machine')
    ov = stock_overrides()
    ov['reference']['q_contact'] = machine.contact_position_m(mold, 100.0)
    result = run_in_process('cycle', RunOptions(actuator='hydraulic', mold_mass_kg=mold, overrides=ov,
                                                max_duration_s=12.0), plant=machine.plant(mold, 100.0))
    s = measure(result, None)
    log(f'  stand-in stock {mold / 1000:g} t (own contact {ov["reference"]["q_contact"]:.4f} m): {s["duration_s"]:.4f} s, '
        f'violations {len(s["limit_violations"])}')
    return {'mold_mass_kg': mold, 'q_contact_m': ov['reference']['q_contact'], 'duration_s': s['duration_s'],
            'violations': s['limit_violations'], 'margins_m': s['margins_m'], 'judged': judge(s, 100.0),
            'trace': _trace(result), 'failure': result.failure, **phase_times(result)}


def _cli(args: list[str], what: str) -> dict:
    """Run `clamp ARGS` as a user would; its progress (stderr) is passed on line by line."""
    log(f'  $ clamp {" ".join(args)}')
    t0 = time.perf_counter()
    proc = subprocess.Popen([CLAMP, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    err = []
    for line in proc.stderr:                  # stdout is small (the summary): read after stderr closes
        err.append(line)
        log(f'    | {line.rstrip()[:220]}')
    stdout = proc.stdout.read()
    proc.wait()
    wall = time.perf_counter() - t0
    tail = (stdout.strip().splitlines() or [''])[-1]
    log(f'    exit {proc.returncode} in {wall:.0f} s: {tail[:200]}')
    if proc.returncode not in (0, 1):
        raise RuntimeError(f'{what}: clamp exited {proc.returncode}: {"".join(err).strip()[-500:]}')
    return {'command': 'clamp ' + ' '.join(args), 'exit': proc.returncode, 'wall_s': wall, 'last_line': tail,
            'stderr_tail': ''.join(err)[-3000:],
            # the hydraulic candidate search as logged (each round's trial value and gains of every candidate)
            'hydraulic_search_log': [x.strip() for x in err if 'hydraulic candidate' in x or 'added hydraulic' in x]}


def _rel(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def stage_validate(out: Path, conditions, quick: bool, folder: str = 'recordings', report_name: str = 'val') -> dict:
    rec = out / folder
    ids = [c[0] for c in conditions]
    hold = [] if quick else ['S02']
    fit = [r for r in ids if r not in hold]
    report = out / report_name
    args = ['validate', *[_rel(rec / f'{r}.csv') for r in fit]]
    if hold:
        args += ['--holdout', *[_rel(rec / f'{r}.csv') for r in hold]]
    args += ['--report', _rel(report), '--force', '--result', _rel(out / 'stages' / f'{report_name}_result.json')]
    run = _cli(args, 'validate')
    summary = json.loads((report / 'summary.json').read_text())
    model = json.loads((report / 'fitted_model.json').read_text())
    return {'run': run, 'fit': fit, 'holdout': hold, 'fitted_model': str((report / 'fitted_model.json').resolve()),
            'effects': [{k: e.get(k) for k in ('name', 'channel', 'category', 'actuator', 'parameters',
                                               'spec_changes', 'hydraulic_parameters')} for e in model['effects']],
            'effects_added': [{k: e.get(k) for k in ('name', 'category', 'channel', 'actuator_model', 'parameters',
                                                     'cv_gain', 'alternatives')} for e in summary.get('effects_added', [])],
            'holdout': summary.get('holdout'), 'hydraulic_pressures': summary.get('hydraulic_pressures'),
            'summary_keys': sorted(summary)}


def stage_twin_stock(out: Path, molds, model: str) -> dict:
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    rows = {}
    for mold in molds:
        ov = stock_overrides()
        ov['plant'] = {'fitted_model': model}
        result = run_in_process('cycle', RunOptions(actuator='hydraulic', mold_mass_kg=mold, overrides=ov,
                                                    max_duration_s=12.0))
        s = measure(result, None)
        rows[f'{mold:.0f}'] = {'duration_s': s['duration_s'], 'violations': s['limit_violations'],
                               'margins_m': s['margins_m'], **phase_times(result)}
        log(f'  twin stock {mold / 1000:g} t: {s["duration_s"]:.4f} s, violations {len(s["limit_violations"])}')
    return {'rows': rows}


def _tune_one(out: Path, mold: float, cycles: int, model: str) -> dict:
    tag = f'{mold / 1000:.0f}t'
    params = out / 'params' / f'cycle_{tag}.yaml'
    params.parent.mkdir(parents=True, exist_ok=True)
    result = out / 'stages' / f'tune_result_{tag}.json'
    run = _cli(['tune', 'cycle', '--actuator', 'hydraulic', '--fitted-model', _rel(Path(model)), '--mold-mass',
                f'{mold:g}', '--cycles', str(cycles), '--write-params', _rel(params), '--result', _rel(result),
                '--force'], f'tune {tag}')
    doc = json.loads(result.read_text()) if result.exists() else {}
    prov = None
    if params.exists():
        import yaml
        prov = yaml.safe_load(params.read_text())['tuning_provenance']['ros__parameters']
    return {'run': run, 'params_file': str(params) if params.exists() else None, 'provenance': prov,
            'tuning': {k: doc.get(k) for k in ('converged', 'violations', 'cycles', 'complete')}}


def stage_deploy(out: Path, mold: float, params_file: str, online_cycles: int) -> dict:
    """Load the written params file on the stand-in; online C2C (band corners on the twin) for online_cycles."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions, node_values
    from clamp_harness.tune import NO_VARIATION, tune
    machine = sp.StandinMachine(out / 'machine')
    opts = RunOptions(params_file=params_file, max_duration_s=12.0)
    values = node_values('cycle', opts)         # the loader's checks (provenance, machine, model digest)
    loaded = {'reference_points_m': {k: values['reference'][k] for k in ('q_dec1', 'q_dec2', 'q_open_dec')},
              'controller_actuator': values['controller']['actuator'], 'plant_actuator': values['plant']['actuator'],
              'mold_mass_kg': values['plant']['mold_mass_kg'], 'ff_model_file': values['controller']['ff_model_file']}
    traces = []

    def on_standin(run_opts):
        v = node_values('cycle', run_opts)
        return machine.plant(v['plant']['mold_mass_kg'], v['plant']['clamp_percent'])
    # the first deployed cycle once more with its trace (the same points, no variation: the figure's run)
    from clamp_harness.tune import measure
    first = run_in_process('cycle', opts, plant=on_standin(opts))
    s_first = measure(first, None)
    traces.append(_trace(first))
    summary = tune('cycle', opts, online_cycles, log=lambda m: log(f'  [online {mold / 1000:g} t] {m}'),
                   variation=NO_VARIATION, plant_factory=on_standin)
    clamp = values['plant']['clamp_percent']
    cycles = []
    for r in summary['cycles']:
        j = judge({**r, 'limit_violations': r['violation_details']}, clamp)
        cycles.append({'cycle': r['cycle'], 'duration_s': r['duration_s'], 'decel_points_m': r['decel_points_m'],
                       'margins_m': r['margins_m'], 'robust_margins_m': r['robust_margins_m'],
                       'violations': r['violation_details'], **j})
    return {'loaded': loaded, 'first_run': {'duration_s': s_first['duration_s'], **judge(s_first, clamp),
                                            'violations': s_first['limit_violations'], 'margins_m': s_first['margins_m'],
                                            **phase_times(first)},
            'trace_first': traces[0], 'online': cycles, 'converged': summary.get('converged'),
            'interrupted': summary.get('interrupted', False)}


def twin_trace(params_file: str) -> dict:
    from clamp_harness.loop import run_in_process
    from clamp_harness.scenarios import RunOptions
    from clamp_harness.tune import measure
    result = run_in_process('cycle', RunOptions(params_file=params_file, max_duration_s=12.0))
    s = measure(result, None)
    return {**_trace(result), **phase_times(result), 'duration_s': s['duration_s'],
            'violations': s['limit_violations']}


# ----------------------------------------------------------------------------------------------- main
MOLD_STAGES = ('twin_stock', 'stock_standin', 'tune', 'twin_trace', 'deploy')
CONTROL_STAGES = ('record_no_play', 'validate_no_play', 'directions')


def _workers(a, out: Path, jobs: list[list[str]], n: int) -> None:
    """Run the job argument lists as worker invocations of this script, n at a time (their progress prefixed)."""
    import threading
    base = [sys.executable, str(Path(__file__).resolve()), '--out', str(out)]
    for flag, val in (('--tune-cycles', a.tune_cycles), ('--online-cycles', a.online_cycles)):
        if val:
            base += [flag, str(val)]
    if a.quick:
        base.append('--quick')
    if a.fresh:
        base.append('--fresh')
    pending, running = list(jobs), []

    def pump(proc, tag):
        for line in proc.stderr:
            print(f'[{tag}] {line.rstrip()}', file=sys.stderr, flush=True)
    try:
        while pending or running:
            while pending and len(running) < n:
                job = pending.pop(0)
                tag = ' '.join(job)
                log(f'worker start: {tag}')
                proc = subprocess.Popen(base + job + ['--no-report'], stderr=subprocess.PIPE,
                                        stdout=subprocess.DEVNULL, text=True)
                th = threading.Thread(target=pump, args=(proc, tag[-40:]), daemon=True)
                th.start()
                running.append((proc, th, tag))
            for item in list(running):
                if item[0].poll() is not None:
                    item[1].join()
                    log(f'worker done (exit {item[0].returncode}): {item[2]}')
                    running.remove(item)
            time.sleep(0.5)
    except KeyboardInterrupt:
        log('interrupted: waiting for the workers to keep their finished stages')
        for proc, th, _ in running:        # the workers got the same SIGINT (one process group): wait for them
            proc.wait()
            th.join()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one mold (0 t), 2 recordings, 1 tuning and 1 online cycle')
    ap.add_argument('--out', type=Path, default=None, help='default reports/standin (reports/standin/quick with --quick)')
    ap.add_argument('--fresh', action='store_true', help='redo every stage')
    ap.add_argument('--tune-cycles', type=int, default=None, help='C2C cycles of clamp tune (default 6; quick 4)')
    ap.add_argument('--online-cycles', type=int, default=None, help='online C2C cycles on the stand-in (3; quick 1)')
    ap.add_argument('--molds', type=float, nargs='+', default=None, help='molds to tune and deploy [kg]')
    ap.add_argument('--stages', nargs='+', default=None, help='run only these stages (the others must exist)')
    ap.add_argument('--jobs', type=int, default=1, help='worker processes for the per-mold chains (default 1)')
    ap.add_argument('--no-report', action='store_true', help=argparse.SUPPRESS)     # a worker of --jobs
    a = ap.parse_args(argv)
    if a.jobs < 1:
        ap.error(f'--jobs must be >= 1, got {a.jobs}')
    out = (a.out or (ROOT / 'reports' / 'standin' / ('quick' if a.quick else ''))).resolve()
    conditions = QUICK_CONDITIONS if a.quick else FULL_CONDITIONS
    molds = tuple(a.molds) if a.molds else ((0.0,) if a.quick else FULL_MOLDS)
    tune_cycles = a.tune_cycles or (4 if a.quick else 6)
    online_cycles = a.online_cycles or (1 if a.quick else 3)
    st = out / 'stages'
    st.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    load_before = os.getloadavg()
    res: dict = {}
    want = lambda name: a.stages is None or name in a.stages   # noqa: E731
    reused, redone, stale_used = [], [], []

    def stage(name, fn, key: str):
        """Run stage ``name`` unless its file is complete with the same input digest ``key``."""
        path = st / f'{name}.json'
        done = None if (a.fresh and want(name)) else _done(path, False)
        stale = done is not None and done.get('inputs_digest') != key
        if stale:
            if want(name):
                log(f'stage {name}: its inputs changed since it ran (digest {done.get("inputs_digest")} -> {key}): '
                    'redone')
                done = None
            else:
                log(f'stage {name}: STALE (its inputs changed; not among --stages): used as it is')
        marker = st / f'{name}.running'
        if done is None and want(name) and _running_elsewhere(marker):
            log(f'stage {name}: running in another process ({marker.read_text().strip()}); skipped here')
        elif done is None and want(name):
            log(f'stage {name} ...')
            marker.write_text(str(os.getpid()))
            t0 = time.perf_counter()
            try:
                done = fn()
            finally:
                marker.unlink(missing_ok=True)
            done['stage_wall_s'] = time.perf_counter() - t0
            done['inputs_digest'] = key
            done['ran_at_utc'] = time.strftime('%Y-%m-%d %H:%M', time.gmtime())
            done['load_average'] = os.getloadavg()
            done['command'] = 'benchmarks/standin_deploy.py ' + ' '.join(sys.argv[1:] if argv is None else argv)
            _write(path, done, True)
            redone.append(name)
            log(f'stage {name}: done in {done["stage_wall_s"]:.0f} s -> {_rel(path)}')
        elif done is not None and not stale:
            reused.append(name)
            log(f'stage {name}: done before, inputs unchanged ({_rel(path)})')
        elif done is not None:
            stale_used.append(name)
        res[name] = done
        return done

    def recordings_key(folder: str) -> str:
        rec = out / folder
        return _digest(sorted(str(x.name) for x in rec.glob('S0*')) if rec.exists() else [],
                       *[x for x in sorted(rec.glob('S0*'))] if rec.exists() else [],
                       src_digest('clamp_analysis', 'clamp_plant', standin=False))   # the machine: in the bytes

    dev = sp.NOMINAL.__dict__
    record_key = lambda d: _digest(d, conditions, POSITION_NOISE_M, SIDECAR, src_digest())   # noqa: E731
    complete = True
    try:
        stage('record', lambda: stage_record(out, conditions), record_key(dev))
        val = stage('validate', lambda: stage_validate(out, conditions, a.quick), recordings_key('recordings'))
        model = val['fitted_model'] if val else None
        model_key = _digest(Path(model)) if model else None
        jobs = []
        for mold in molds:
            tag = f'{mold / 1000:.0f}t'
            mold_stages = [f'{n}_{tag}' for n in MOLD_STAGES]
            if a.jobs > 1 and any(want(n) for n in mold_stages):
                jobs.append(['--molds', f'{mold:g}', '--stages', *[n for n in mold_stages if want(n)]])
                continue
            if model is None:
                break
            stage(f'twin_stock_{tag}', lambda: stage_twin_stock(out, (mold,), model),
                  _digest(model_key, mold, SIDECAR, src_digest()))
            stage(f'stock_standin_{tag}', lambda: stage_stock_standin(out, mold), _digest(dev, mold, SIDECAR,
                                                                                           src_digest()))
            tuned = stage(f'tune_{tag}', lambda: _tune_one(out, mold, tune_cycles, model),
                          _digest(model_key, mold, tune_cycles, src_digest()))
            if not tuned or not tuned.get('params_file'):
                log(f'  no params file written at {tag}: nothing to deploy')
                continue
            params_key = _digest(Path(tuned['params_file']), src_digest())
            stage(f'twin_trace_{tag}', lambda: twin_trace(tuned['params_file']), params_key)
            stage(f'deploy_{tag}', lambda: stage_deploy(out, mold, tuned['params_file'], online_cycles),
                  _digest(params_key, dev, online_cycles))
        if not a.quick:
            # control: the same stand-in without the spool play, recorded and fitted the same way (what the
            # hysteresis does to the fit: the fitted parameters with and without it)
            no_play = dataclasses.replace(sp.NOMINAL, spool_play=0.0)
            if a.jobs > 1 and any(want(n) for n in CONTROL_STAGES):
                jobs.append(['--molds', *[f'{m:g}' for m in molds], '--stages',      # after the molds: the
                             *[n for n in CONTROL_STAGES if want(n)]])                # tunings are the long part
            else:
                stage('record_no_play', lambda: stage_record(out, conditions, dev=no_play, folder='recordings_no_play'),
                      record_key(no_play.__dict__))
                stage('validate_no_play', lambda: stage_validate(out, conditions, False, 'recordings_no_play',
                                                                 'val_no_play'), recordings_key('recordings_no_play'))
                stage('directions', lambda: stage_directions(out / 'machine'), _digest(dev, src_digest()))
        if jobs:
            _workers(a, out, jobs, a.jobs)
            a.stages, a.jobs, a.fresh = ['report'], 1, False     # read what the workers wrote (no stage runs)
            return main_report(a, out, conditions, molds, tune_cycles, online_cycles, load_before, t_start, argv)
    except KeyboardInterrupt:
        log('interrupted: the finished stages are kept; the report holds what exists')
        complete = False
    if a.no_report:
        return 0 if complete else 1
    log(f'stages reused: {", ".join(reused) or "none"}; run here: {", ".join(redone) or "none"}'
        + (f'; STALE, used as they are: {", ".join(stale_used)}' if stale_used else ''))
    from standin_report import write_report
    meta = {'quick': a.quick, 'tune_cycles': tune_cycles, 'online_cycles': online_cycles, 'load_before': load_before,
            'load_after': os.getloadavg(), 'wall_s': time.perf_counter() - t_start, 'stale_stages': stale_used,
            'command': 'nice .venv/bin/python benchmarks/standin_deploy.py '
                       + ' '.join(sys.argv[1:] if argv is None else argv)}
    run_meta = os.environ.pop('STANDIN_RUN_META', None)
    if run_meta:                                   # after --jobs: the whole run's
        meta.update(json.loads(run_meta))
    elif a.stages == ['report'] and not redone:    # only the report redrawn: keep the run that made the stages
        try:
            before = json.loads((out / 'report.json').read_text())['meta']
        except (OSError, ValueError, KeyError):
            before = None
        if before:
            meta = {**before, 'stale_stages': stale_used,
                    'regenerated_by': meta['command'], 'regenerated_at_utc': time.strftime('%Y-%m-%d %H:%M',
                                                                                           time.gmtime())}
    ok = write_report(out, res, molds, conditions, meta, complete)
    return 0 if ok and complete else 1


def main_report(a, out, conditions, molds, tune_cycles, online_cycles, load_before, t_start, argv) -> int:
    """After the workers: every stage file read back (none run), the report written with the whole run's wall."""
    args = ['--out', str(out), '--stages', 'report', '--molds', *[f'{m:g}' for m in molds]]
    if a.quick:
        args.append('--quick')
    for flag, val in (('--tune-cycles', tune_cycles), ('--online-cycles', online_cycles)):
        args += [flag, str(val)]
    os.environ['STANDIN_RUN_META'] = json.dumps({'load_before': load_before, 'wall_s': time.perf_counter() - t_start,
                                                 'command': 'nice .venv/bin/python benchmarks/standin_deploy.py '
                                                            + ' '.join(sys.argv[1:] if argv is None else argv)})
    return main(args)


if __name__ == '__main__':
    sys.exit(main())
