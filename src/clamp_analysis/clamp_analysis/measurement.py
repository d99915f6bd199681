"""Strict loader of a measurement (CSV at 1 kHz + JSON sidecar) into SI arrays, and its run-layout topics.

The CSV boundary is the only place with bar; everything in `Measurement` is SI (Pa, N, m, s, V).
Every check raises `MeasurementError` naming the row (0-based data row and file line) and the column.

Columns (see ../shared/measurements/README.md): t_s, crosshead_position_m, p_a_bar, p_b_bar,
valve_command_v, reference_velocity_mps, differential_on, phase. A recording without chamber
pressures may instead carry `cylinder_force_n` (N) -- e.g. from the thesis actuator, which has none.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MeasurementError

BAR_PA = 1.0e5
PHASES = ('idle', 'closing', 'clamping', 'hold', 'easing', 'opening')
NUMERIC_COLUMNS = ('t_s', 'crosshead_position_m', 'p_a_bar', 'p_b_bar', 'valve_command_v',
                   'reference_velocity_mps', 'differential_on', 'cylinder_force_n')
REQUIRED_COLUMNS = ('t_s', 'crosshead_position_m', 'valve_command_v', 'reference_velocity_mps',
                    'differential_on', 'phase')
KNOWN_COLUMNS = NUMERIC_COLUMNS + ('phase',)
AREA_TOLERANCE = 0.005        # relative, sidecar areas vs machine spec
TIME_TOLERANCE = 0.01         # fraction of the sample period
# the unit each column is read in (its name says it); a sidecar declaring another unit is refused: two
# declarations of one column disagree, and reading it either way could be silently wrong
COLUMN_UNITS = {'t_s': ('s',), 'crosshead_position_m': ('m',), 'p_a_bar': ('bar', 'bar (gauge)', 'barg', 'bar(g)'),
                'p_b_bar': ('bar', 'bar (gauge)', 'barg', 'bar(g)'), 'valve_command_v': ('v',),
                'reference_velocity_mps': ('m/s', 'mps'), 'differential_on': ('1', '-', ''),
                'cylinder_force_n': ('n',), 'phase': ('-', '', '1')}
# excitation: a recording identifies the valve/actuator parameters only when the valve moved it
MIN_VALVE_EXCITATION_V = 0.05          # RMS of the valve command over the moving samples
MIN_TRAVEL_M = 0.01                    # crosshead travel above which a silent valve is a contradiction


@dataclass
class Measurement:
    """One recording in SI units; arrays have n_samples entries, row k at t_s[k]."""

    recording_id: str
    path: str
    sidecar: dict
    t_s: np.ndarray
    crosshead_position_m: np.ndarray
    valve_command_v: np.ndarray
    reference_velocity_mps: np.ndarray
    differential_on: np.ndarray           # bool
    phase: np.ndarray                     # str
    p_a_pa: np.ndarray | None
    p_b_pa: np.ndarray | None
    cylinder_force_n: np.ndarray          # F = p_A A_A - p_B A_B (eq. 2.5) or the recorded force
    mold_mass_kg: float
    clamp_percent: float
    area_a_m2: float
    area_b_m2: float
    sample_rate_hz: float
    output_delay_periods: int = 1
    input_delay_periods: int = 1
    extra: dict = field(default_factory=dict)
    # True: row k's force is the force held over the period [t_{k-1}, t_k] (a force-source actuator's, as our plant
    # reports it: /plant/analog tick k is the output after the step that ends at t_k), centred half a period before
    # the position sample it sits beside; `residuals.prepare` then takes the motion at t_k - dt / 2. False: the force
    # (or the chamber pressures it is made of) is sampled at t_k like the position (load_measurement's recordings)
    force_is_period_mean: bool = False

    @property
    def n_samples(self) -> int:
        return int(self.t_s.size)

    @property
    def period_s(self) -> float:
        return 1.0 / self.sample_rate_hz


def _sidecar_path(csv_path: Path) -> Path:
    return csv_path.with_suffix('.json')


def _req(sc: dict, key: str, kind=(int, float)):
    if key not in sc:
        raise MeasurementError(f'sidecar: missing key {key!r}')
    value = sc[key]
    if kind in ((int, float), float) and (isinstance(value, bool) or not isinstance(value, (int, float))
                                          or not math.isfinite(value)):
        raise MeasurementError(f'sidecar: {key!r} must be a finite number, got {value!r}')
    return value


def _range(sc: dict, sensor: str, key: str):
    try:
        lo, hi = sc['sensors'][sensor][key]
        return float(lo), float(hi)
    except (KeyError, TypeError, ValueError):
        raise MeasurementError(f'sidecar: missing or bad key sensors.{sensor}.{key}') from None


def _check_unit(entry) -> None:
    """The sidecar's declared unit of a column must be the one its name says (COLUMN_UNITS)."""
    if not isinstance(entry, dict):
        raise MeasurementError('sidecar: every entry of columns must be an object')
    name = entry.get('name')
    if 'unit' not in entry:
        raise MeasurementError('sidecar declares no unit for the column', column=name)
    unit = entry['unit']
    allowed = COLUMN_UNITS.get(name)
    if allowed is None:
        return
    if not isinstance(unit, str) or unit.strip().lower() not in allowed:
        raise MeasurementError(f'sidecar declares unit {unit!r}, the column is read in {allowed[0]!r} '
                               '(convert the column or correct the sidecar)', column=name)


def _machine_range(sc: dict, sensor: str, key: str, machine: tuple, scale: float, unit: str):
    """The sidecar's sensor range, refused when it reaches outside the machine's I/O range (spec `io`, in SI;
    `scale` converts the sidecar's unit to SI): a widened range would let any value through."""
    lo, hi = _range(sc, sensor, key)
    m_lo, m_hi = machine[0] / scale, machine[1] / scale
    eps = 1e-9 * max(1.0, abs(m_hi - m_lo))
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise MeasurementError(f'sidecar: sensors.{sensor}.{key} = [{lo:g}, {hi:g}] is not a range')
    if lo < m_lo - eps or hi > m_hi + eps:
        raise MeasurementError(f'sidecar: sensors.{sensor}.{key} = [{lo:g}, {hi:g}] {unit} reaches outside the '
                               f"machine's I/O range [{m_lo:g}, {m_hi:g}] {unit} (machine spec io)")
    return lo, hi


def machine_identity(meas: 'Measurement') -> str | None:
    """The sidecar's `machine_id` (None when it declares none)."""
    value = meas.sidecar.get('machine_id')
    return None if value is None else str(value)


def check_same_machine(recordings) -> str | None:
    """Recordings fitted together must come from one machine: their `machine_id` values must agree (a
    recording without one is refused next to one with one). Returns the machine id."""
    ids = {m.recording_id: machine_identity(m) for m in recordings}
    distinct = set(ids.values())
    if len(distinct) > 1:
        listing = ', '.join(f'{r}: {i if i is not None else "none"}' for r, i in ids.items())
        raise MeasurementError(f'recordings of different machines cannot be fitted together (machine_id {listing})')
    return distinct.pop() if distinct else None


def excitation(meas: 'Measurement') -> dict:
    """What the recording can identify: the crosshead travel and the valve command's RMS while moving.
    `valve_identifiable` False: the valve did not move the crosshead (all zeros or constant while it travels),
    so no valve or actuator parameter can be fitted from it."""
    q = meas.crosshead_position_m
    travel = float(np.max(q) - np.min(q)) if q.size else 0.0
    moving = np.abs(np.gradient(q, meas.t_s)) > 1e-3 if q.size > 1 else np.zeros(q.size, bool)
    u = meas.valve_command_v[moving] if moving.any() else meas.valve_command_v
    u_rms = float(np.sqrt(np.mean((u - np.mean(u)) ** 2) + np.mean(u) ** 2)) if u.size else 0.0
    u_var = float(np.std(meas.valve_command_v)) if q.size else 0.0
    return {'travel_m': travel, 'valve_rms_v': u_rms, 'valve_std_v': u_var,
            'valve_identifiable': bool(u_rms >= MIN_VALVE_EXCITATION_V and u_var >= MIN_VALVE_EXCITATION_V)}


def check_excitation(meas: 'Measurement') -> dict:
    """Refuse a recording whose valve command contradicts its motion (the crosshead travels but the valve is
    silent: a dead or mislabelled column). Returns `excitation(meas)`."""
    ex = excitation(meas)
    if ex['travel_m'] > MIN_TRAVEL_M and not ex['valve_identifiable']:
        raise MeasurementError(f'{meas.recording_id}: the crosshead travels {ex["travel_m"]:.3f} m but the valve '
                               f'command is silent (RMS {ex["valve_rms_v"]:.3g} V, std {ex["valve_std_v"]:.3g} V): '
                               'the recording cannot identify the valve or actuator parameters', column='valve_command_v')
    return ex


def load_measurement(csv_path, spec=None, sidecar_path=None) -> Measurement:
    """Load and check CSV + sidecar (default: same stem, .json). `spec`: MachineSpec (default: shipped)."""
    from clamp_plant.spec import MachineSpec

    csv_path = Path(csv_path)
    spec = spec if spec is not None else MachineSpec.load()
    sc_path = Path(sidecar_path) if sidecar_path is not None else _sidecar_path(csv_path)
    if not csv_path.is_file():
        raise MeasurementError(f'measurement file {str(csv_path)!r} not found')
    if not sc_path.is_file():
        raise MeasurementError(f'sidecar {str(sc_path)!r} not found')
    try:
        sc = json.loads(sc_path.read_text())
    except json.JSONDecodeError as exc:
        raise MeasurementError(f'sidecar {sc_path.name}: not valid JSON ({exc})') from None
    if not isinstance(sc, dict):
        raise MeasurementError(f'sidecar {sc_path.name}: top level must be an object')
    with csv_path.open(newline='') as fh:
        rows = list(csv.reader(fh))
    if not rows or not any(c.strip() for c in rows[0]):
        raise MeasurementError(f'{csv_path.name}: empty file (no header)')
    header = [c.strip() for c in rows[0]]
    body = rows[1:]
    if not body:
        raise MeasurementError(f'{csv_path.name}: no data rows')
    seen = set()
    for name in header:
        if name in seen:
            raise MeasurementError('duplicate column', column=name)
        seen.add(name)
        if name not in KNOWN_COLUMNS:
            raise MeasurementError(f'unknown column (known: {", ".join(KNOWN_COLUMNS)})', column=name)
    for name in REQUIRED_COLUMNS:
        if name not in seen:
            raise MeasurementError('missing column', column=name)
    has_p = 'p_a_bar' in seen or 'p_b_bar' in seen
    for name in ('p_a_bar', 'p_b_bar'):
        if has_p and name not in seen:
            raise MeasurementError('missing column (both chamber pressures are needed)', column=name)
    if not has_p and 'cylinder_force_n' not in seen:
        raise MeasurementError('missing column (need p_a_bar/p_b_bar or cylinder_force_n)', column='p_a_bar')
    sc_cols = sc.get('columns')
    if not isinstance(sc_cols, list):
        raise MeasurementError('sidecar: missing key \'columns\'')
    sc_names = [c.get('name') if isinstance(c, dict) else None for c in sc_cols]
    for name in header:
        if name not in sc_names:
            raise MeasurementError('column not described in the sidecar', column=name)
    for name in sc_names:
        if name not in seen:
            raise MeasurementError('sidecar describes a column the CSV lacks', column=name)
    for entry in sc_cols:
        _check_unit(entry)

    n = len(body)
    data = {name: np.empty(n) for name in header if name != 'phase'}
    phase = np.empty(n, dtype=object)
    col = {name: i for i, name in enumerate(header)}
    for r, row in enumerate(body):
        if len(row) != len(header):
            raise MeasurementError(f'{len(row)} fields, header has {len(header)}', row=r)
        for name, i in col.items():
            text = row[i].strip()
            if name == 'phase':
                if text not in PHASES:
                    raise MeasurementError(f'unknown phase label {text!r} (known: {", ".join(PHASES)})',
                                           row=r, column=name)
                phase[r] = text
                continue
            try:
                value = float(text)
            except ValueError:
                raise MeasurementError(f'not a number: {text!r}', row=r, column=name) from None
            if not math.isfinite(value):
                raise MeasurementError(f'non-finite value {text!r}', row=r, column=name)
            data[name][r] = value

    # --- sidecar consistency -------------------------------------------------------------------
    fname = _req(sc, 'file', str)
    if fname != csv_path.name:
        raise MeasurementError(f'sidecar: file {fname!r} does not match the CSV name {csv_path.name!r}')
    n_side = _req(sc, 'n_samples')
    if int(n_side) != n:
        raise MeasurementError(f'sidecar: n_samples {n_side} but the CSV has {n} data rows')
    fs = float(_req(sc, 'sample_rate_hz'))
    if fs <= 0.0:
        raise MeasurementError(f'sidecar: sample_rate_hz must be > 0, got {fs}')
    if abs(fs - spec.io.sample_rate_hz) > 1e-9 * fs:
        raise MeasurementError(f'sidecar: sample_rate_hz {fs} differs from the machine spec '
                               f'{spec.io.sample_rate_hz}')
    mold = float(_req(sc, 'mold_mass_kg'))
    if not 0.0 <= mold <= spec.bodies.mold_max_on_lsp_kg:
        raise MeasurementError(f'sidecar: mold_mass_kg {mold} outside [0, {spec.bodies.mold_max_on_lsp_kg:g}] kg '
                               '(machine spec bodies.mold.max_on_lsp)')
    clamp = float(_req(sc, 'clamp_percent'))
    if not 0.0 < clamp <= 100.0:
        raise MeasurementError(f'sidecar: clamp_percent {clamp} outside (0, 100]')
    cyl = sc.get('cylinder', {})
    areas = []
    for key, ref in (('area_A_m2', spec.cylinder.area_a_m2), ('area_B_m2', spec.cylinder.area_b_m2)):
        a = cyl.get(key, ref) if isinstance(cyl, dict) else ref
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or \
                abs(a - ref) > AREA_TOLERANCE * ref:
            raise MeasurementError(f'sidecar: cylinder.{key} = {a!r} differs from the machine spec {ref:.6g} m^2 '
                                   f'by more than {AREA_TOLERANCE:.1%}')
        areas.append(float(a))
    timing = sc.get('io_timing', {})
    out_delay = int(timing.get('output_delay_periods', 1)) if isinstance(timing, dict) else 1
    in_delay = int(timing.get('input_delay_periods', 1)) if isinstance(timing, dict) else 1

    # --- time base ------------------------------------------------------------------------------
    t = data['t_s']
    dt = np.diff(t)
    period = 1.0 / fs
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        raise MeasurementError(f'time not increasing ({t[bad[0]]} -> {t[bad[0] + 1]})', row=int(bad[0]) + 1,
                               column='t_s')
    bad = np.flatnonzero(np.abs(dt - period) > TIME_TOLERANCE * period)
    if bad.size:
        raise MeasurementError(f'irregular time step {dt[bad[0]]:.6g} s (sample_rate_hz {fs} -> {period:g} s)',
                               row=int(bad[0]) + 1, column='t_s')

    # --- sensor ranges --------------------------------------------------------------------------
    checks = [('crosshead_position_m', _machine_range(sc, 'position', 'range_m', spec.io.position_range_m, 1.0, 'm')),
              ('valve_command_v', _machine_range(sc, 'valve_dac', 'range_v', spec.io.valve_range_v, 1.0, 'V'))]
    if has_p:
        checks += [(name, _machine_range(sc, sensor, 'range_bar', spec.io.pressure_range_pa, BAR_PA, 'bar'))
                   for name, sensor in (('p_a_bar', 'pressure_A'), ('p_b_bar', 'pressure_B'))]
    for name, (lo, hi) in checks:
        x = data[name]
        eps = 1e-9 * max(1.0, abs(hi - lo))
        bad = np.flatnonzero((x < lo - eps) | (x > hi + eps))
        if bad.size:
            raise MeasurementError(f'value {x[bad[0]]} outside the sensor range [{lo:g}, {hi:g}] of the sidecar',
                                   row=int(bad[0]), column=name)
    d = data['differential_on']
    bad = np.flatnonzero((d != 0.0) & (d != 1.0))
    if bad.size:
        raise MeasurementError(f'differential_on must be 0 or 1, got {d[bad[0]]}', row=int(bad[0]),
                               column='differential_on')

    if has_p:
        p_a = data['p_a_bar'] * BAR_PA
        p_b = data['p_b_bar'] * BAR_PA
        force = p_a * areas[0] - p_b * areas[1]            # eq. 2.5, > 0 closing
    else:
        p_a = p_b = None
        force = data['cylinder_force_n']
    return Measurement(
        recording_id=str(sc.get('recording_id', csv_path.stem)), path=str(csv_path), sidecar=sc,
        t_s=t, crosshead_position_m=data['crosshead_position_m'], valve_command_v=data['valve_command_v'],
        reference_velocity_mps=data['reference_velocity_mps'], differential_on=d > 0.5,
        phase=phase.astype(str), p_a_pa=p_a, p_b_pa=p_b, cylinder_force_n=force, mold_mass_kg=mold,
        clamp_percent=clamp, area_a_m2=areas[0], area_b_m2=areas[1], sample_rate_hz=fs,
        output_delay_periods=out_delay, input_delay_periods=in_delay)


def measurement_topics(meas: Measurement) -> dict:
    """Per topic of the run layout, {field: array} for the harness to write as a bag (tick k = row k).

    Tick mapping (docs/DESIGN.md, tick schedule): CSV row k is the rack's sample at t_k = M_k, so
    /io/measurement tick k = row k and /plant/analog tick k (Y_k = y(t_k)) = row k as well; the command
    computed at row k is U_k (/controller/command tick k) and reaches the valve one tick later
    (/io/valve tick k = U_{k-1}); the reference of row k is R_k.
    """
    from clamp_io import topics as tp     # the project's topic table (layer below)
    n = meas.n_samples
    k = np.arange(n, dtype=float)
    nan = np.full(n, np.nan)
    p_a = meas.p_a_pa if meas.p_a_pa is not None else nan
    p_b = meas.p_b_pa if meas.p_b_pa is not None else nan
    f_meas = nan if meas.p_a_pa is not None else meas.cylinder_force_n
    diff = meas.differential_on.astype(float)
    u = meas.valve_command_v
    d = max(meas.output_delay_periods, 0)
    u_valve = np.concatenate([np.zeros(d), u[:n - d]]) if d else u.copy()
    diff_valve = np.concatenate([np.zeros(d), diff[:n - d]]) if d else diff.copy()
    a_ref = np.gradient(meas.reference_velocity_mps, meas.t_s)
    codes = np.array([float(tp.phase_code(p)) for p in meas.phase])

    out = {
        tp.IO_MEASUREMENT.name: dict(zip(tp.MEASUREMENT_FIELDS, (k, k, meas.crosshead_position_m, p_a, p_b, f_meas))),
        tp.PLANT_ANALOG.name: dict(zip(tp.ANALOG_FIELDS, (k, meas.crosshead_position_m, p_a, p_b,
                                                          meas.cylinder_force_n))),
        tp.CONTROLLER_COMMAND.name: dict(zip(tp.COMMAND_FIELDS, (k, k, u, diff))),
        tp.IO_VALVE.name: dict(zip(tp.VALVE_FIELDS, (k, k, u_valve, diff_valve))),
        tp.REFERENCE_SETPOINT.name: dict(zip(tp.REFERENCE_FIELDS, (k, k, meas.reference_velocity_mps, a_ref, codes,
                                                                   diff, np.zeros(n), nan))),
    }
    return out
