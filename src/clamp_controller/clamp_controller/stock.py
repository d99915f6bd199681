"""Replica of the sidecar stock controller: the machine's own controller that the recordings' sidecars describe
(``controller`` and ``profile`` blocks of ../shared/measurements/M0x.json), pure core, no rclpy.

Selected by the controller parameter ``control_law: sidecar_stock`` (lockstep.build_stepper); same
``step(t_s, measured_position_m, reference, measured_force_n) -> Command`` as :class:`Controller`.
Parameters: the ``stock_*`` block of clamp_controller/params.py; :func:`sidecar_values` reads a sidecar into it.
The rules below marked *inferred* are not stated by the sidecar; each was found from the recordings M01-M05
(evidence and figures: docs/stock_controller.md; benchmarks/stock_replica.py measures the replay).

Per tick (called at tick k with the ADC position of tick k-1 and the reference of the same tick)::

    v_est = Stork(q)             # stated: LP 40 Hz -> eq. F.9 moving difference (9 T, corrected) -> LP 40 Hz
    e     = v_est - v_ref        # valve axis: u > 0 pushes towards closing (q decreasing), as Controller
    u     = clip(Kp e + I + z, +-u_lim)      # PI, forward-Euler integral, back-calculation Tt (stated: PI, AW)
    I    += T (Kp / Ti e + (u - v) / Tt)     # inferred: parallel form, I in volts, Kp applied to e only
    DAC   = 12-bit, round to nearest (20/4096 V), codes -2048..2047 (+9.995 V max)   # inferred

Gain schedule (inferred; s = |v_ref| the magnitude of the reference, not of the estimate):

* closing, differential on:  Kp = min(Kp_diff, Kp_slow max(1, s / v_sched_lo)^diff_exp),  Ti = Ti_diff
* closing, differential off: Kp = min(Kp_max,      Kp_slow max(1, s / v_sched_lo)),        Ti = Ti_sched
* easing and opening:        Kp = min(Kp_max_open, Kp_slow max(1, s / v_sched_lo)),        Ti = Ti_sched
* clamping:                  Kp = Kp_clamp, Ti = Ti_clamp (no schedule)
  (i.e. Kp grows in proportion to the reference speed -- squared with the differential on -- from Kp_slow at
  v_sched_lo up to the segment's cap.)  Td = 0 in every recording (no D term implemented; Td > 0 is refused).

Differential switch (closing, on -> off; inferred): at the tick the differential goes off the integrator takes
the new gains bumplessly (output for the last error unchanged, pid.set_gains), then an offset z relaxes from 0
to -(1 - diff_switch_scale) I_switch with the time constant tau_switch (first order, exact discretisation).
The sidecar's diff_switch_scale 0.7 / tau_switch 0.06 s leave a 0.17-0.19 V RMS error over the 400 ms after the
switch; the values that reproduce the recordings are 0.754 / 0.051 s (fitted on either split, the table's
defaults; fit_switch_constants).

Closing cap (stated, never active in M01-M05: the closing command with the differential off stays <= 4.5 V):
with the differential off, closing is limited to +-u_max_closing (the anti-windup tracks that limit).

Phases (inferred):

* clamping continues the closing integrator (no reset);
* hold trigger (the sidecar names t_lock_lead only): in clamping, at the first tick with
  q + t_lock_lead v_est <= q_lock + d_lock_lead (q the ADC position of the tick before, v_est this tick's estimate,
  < 0 closing) the replica itself switches to hold (soft stop from this tick) and sets ``hold_request`` on its
  command until the reference's phase has left clamping: the hold is the machine controller's decision on its
  own estimate (clamp_reference follows the request, its parameter hold_by_controller; docs/stock_controller.md);
* hold: soft stop, u <- u exp(-T / tau_soft_stop) from the last command; the integrator is cleared;
* easing starts with an empty integrator (I = 0, z = 0);
* opening continues the easing integrator;
* final opening positioning, from the tick the position reaches q_open - d_pos_open: a PI position loop in
  volts, u = -Kp_slow kx_open ((q_open - q) + integral(q_open - q) dt / ti_pos_open) + b, its bias b starting
  at the last command minus the P term (bumpless) and decaying with tau_pos_bias;
* after the motion (opening with v_ref = 0 once it was non-zero, done, idle): soft stop as in hold.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

from clamp_io.converters import Dac

from clamp_controller.errors import ControllerParamError
from clamp_controller.estimators import Stork
from clamp_controller.pid import Pid, PidGains

#: sidecar ``controller.pid`` key -> controller parameter (the unit is the parameter's, see params.py)
SIDECAR_PID_KEYS = {
    'Kp_diff': 'stock_kp_diff', 'Ti_diff': 'stock_ti_diff_s', 'diff_exp': 'stock_diff_exp',
    'diff_switch_scale': 'stock_diff_switch_scale', 'tau_switch': 'stock_tau_switch_s', 'Kp_slow': 'stock_kp_slow',
    'v_sched_lo': 'stock_v_sched_lo_mps', 'Kp_max': 'stock_kp_max', 'Kp_max_open': 'stock_kp_max_open',
    'Ti_sched': 'stock_ti_sched_s', 'Kp_clamp': 'stock_kp_clamp', 'Ti_clamp': 'stock_ti_clamp_s', 'Td': 'stock_td_s',
    'beta': 'stock_beta', 'Tt': 'stock_tt_s', 'u_max': 'stock_u_max_v', 'u_max_closing': 'stock_u_max_closing_v',
}
#: sidecar ``profile`` keys the controller itself uses (the others belong to clamp_reference)
SIDECAR_PROFILE_KEYS = {
    'q_open': 'stock_q_open_m', 'd_pos_open': 'stock_d_pos_open_m', 'kx_open': 'stock_kx_open_per_s',
    'ti_pos_open': 'stock_ti_pos_open_s', 'tau_pos_bias': 'stock_tau_pos_bias_s',
    'tau_soft_stop': 'stock_tau_soft_stop_s', 't_lock_lead': 'stock_t_lock_lead_s', 'q_lock': 'stock_q_lock_m',
}
#: the switch constants whose sidecar values do not reproduce the recordings (module docstring)
FITTED_SWITCH_KEYS = ('diff_switch_scale', 'tau_switch')
_STATED_STRUCTURE = {   # sidecar text the replica's structure depends on (checked, not parsed for numbers)
    'velocity_estimate': ('40 Hz', '6-sample', 'F.9'),
    'velocity_loop': ('PI', 'anti-windup'),
}
_SOFT_STOP_PHASES = ('hold', 'idle', 'done')


def sidecar_values(sidecar: Mapping[str, Any] | str | Path, keep_sidecar_switch: bool = False) -> dict[str, Any]:
    """Controller parameter values (``control_law: sidecar_stock`` and the ``stock_*`` block) from a sidecar
    (the parsed JSON or its path). Every ``controller.pid`` key must be known and numeric; the estimator text,
    the I/O period and the valve DAC (range, bits) must be the ones the replica implements; the profile keys
    the controller uses are taken over. The switch constants keep the table's fitted values unless
    ``keep_sidecar_switch`` (module docstring). The result is checked by ControllerParams (names, ranges)."""
    if not isinstance(sidecar, Mapping):
        path = Path(sidecar)
        try:
            sidecar = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ControllerParamError(f'stock controller sidecar {str(path)!r}: cannot read JSON ({exc})') from None
    where = str(sidecar.get('recording_id', 'sidecar'))
    ctrl = _block(sidecar, 'controller', where)
    pid = _block(ctrl, 'pid', where + ' controller')
    profile = _block(sidecar, 'profile', where)
    unknown = sorted(set(pid) - set(SIDECAR_PID_KEYS))
    if unknown:
        raise ControllerParamError(f'{where}: controller.pid has unknown key(s) {unknown}; the replica knows '
                                   f'{sorted(SIDECAR_PID_KEYS)}')
    missing = sorted(set(SIDECAR_PID_KEYS) - set(pid))
    if missing:
        raise ControllerParamError(f'{where}: controller.pid lacks {missing}')
    for key, words in _STATED_STRUCTURE.items():
        text = str(ctrl.get(key, ''))
        if not all(w in text for w in words):
            raise ControllerParamError(f'{where}: controller.{key} = {text!r} is not the structure the replica '
                                       f'implements (expects {words})')
    period = sidecar.get('io_timing', {}).get('period_s')
    if period is not None and not math.isclose(float(period), 1e-3, rel_tol=1e-9):
        raise ControllerParamError(f'{where}: io_timing.period_s = {period!r} s; the replica runs at 0.001 s')
    dac = sidecar.get('sensors', {}).get('valve_dac')
    if dac is not None and (list(dac.get('range_v', [])) != [-10.0, 10.0] or int(dac.get('bits', 0)) != 12):
        raise ControllerParamError(f'{where}: sensors.valve_dac = {dac!r}; the replica has a 12-bit DAC over '
                                   '-10..10 V')
    values: dict[str, Any] = {'control_law': 'sidecar_stock'}
    for key, name in SIDECAR_PID_KEYS.items():
        if key in FITTED_SWITCH_KEYS and not keep_sidecar_switch:
            continue
        values[name] = _number(pid[key], f'{where}: controller.pid.{key}')
    for key, name in SIDECAR_PROFILE_KEYS.items():
        if key not in profile:
            raise ControllerParamError(f'{where}: profile lacks {key!r} (the stock controller uses it)')
        values[name] = _number(profile[key], f'{where}: profile.{key}')
    from clamp_controller.params import ControllerParams
    ControllerParams(values)                      # names and ranges checked now, naming the key
    return values


def _block(parent: Mapping, key: str, where: str) -> Mapping:
    block = parent.get(key)
    if not isinstance(block, Mapping):
        raise ControllerParamError(f'{where}: no {key!r} block (a JSON object) in the sidecar')
    return block


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ControllerParamError(f'{where} = {value!r} must be a finite number')
    return float(value)


class StockController:
    """The replica (module docstring). ``StockController(params)`` with a ControllerParams."""

    def __init__(self, params):
        p = params
        if p.stock_td_s != 0.0:
            raise ControllerParamError(f'stock_td_s = {p.stock_td_s}: the replica has no D term (every recording '
                                       'has Td = 0)')
        self.params = p
        self.dt = p.sample_time_s
        self.estimator = Stork(p.sample_time_s, p.stork_position_hz, p.stork_velocity_hz)
        aw = dict(tau_d=0.0, beta=p.stock_beta, anti_windup='back_calculation', tt=p.stock_tt_s)
        self._gains = {   # base gains per segment; Kp replaced per tick (with_kp)
            'diff': PidGains(p.stock_kp_diff, p.stock_ti_diff_s, u_max=p.stock_u_max_v, **aw),
            'closing': PidGains(p.stock_kp_max, p.stock_ti_sched_s, u_max=p.stock_u_max_closing_v, **aw),
            'opening': PidGains(p.stock_kp_max_open, p.stock_ti_sched_s, u_max=p.stock_u_max_v, **aw),
            'clamping': PidGains(p.stock_kp_clamp, p.stock_ti_clamp_s, u_max=p.stock_u_max_v, **aw),
        }
        kx = p.stock_kp_slow * p.stock_kx_open_per_s                      # V/m
        self._position_gains = PidGains(kx, p.stock_ti_pos_open_s, u_max=p.stock_u_max_v, **aw)
        self.pid = Pid(self._gains['diff'])
        self.position_pid = Pid(self._position_gains)
        self.dac = Dac(p.stock_dac_bits, -p.stock_u_max_v, p.stock_u_max_v, name='stock valve DAC')
        self._soft = math.exp(-self.dt / p.stock_tau_soft_stop_s)
        self._switch = math.exp(-self.dt / p.stock_tau_switch_s)
        self._bias_decay = math.exp(-self.dt / p.stock_tau_pos_bias_s)
        self._initialised = False
        self.reset_state()

    def reset_state(self):
        self._u = 0.0                      # last command (unquantised)
        self._z = 0.0                      # differential-switch offset and its target
        self._z_target = 0.0
        self._last_diff = None
        self._last_phase = None
        self._moved = False                # opening: the reference has been non-zero
        self._own_hold = False             # clamping: switched to hold by the lock lead trigger (hold_request)
        self._positioning = False
        self._bias = 0.0
        self.pid.set_gains(self._gains['diff'], bumpless=False)
        self.pid.reset()
        self.position_pid.reset()

    def reset(self, position_m: float):
        self.estimator.reset(float(position_m))
        self.reset_state()
        self._initialised = True

    @property
    def stopped(self) -> bool:
        return False                       # the replica has no supervisor of its own (see docs)

    def kp_schedule(self, phase: str, speed_mps: float, differential_on: bool) -> tuple[str, float]:
        """(segment, Kp) of the inferred gain schedule for a phase, |v_ref| and the differential command."""
        p = self.params
        if phase == 'clamping':
            return 'clamping', p.stock_kp_clamp
        ratio = max(1.0, speed_mps / p.stock_v_sched_lo_mps)
        if phase == 'closing':
            if differential_on:
                return 'diff', min(p.stock_kp_diff, p.stock_kp_slow * ratio ** p.stock_diff_exp)
            return 'closing', min(p.stock_kp_max, p.stock_kp_slow * ratio)
        return 'opening', min(p.stock_kp_max_open, p.stock_kp_slow * ratio)

    def lock_lead_reached(self, position_m: float, v_est_mps: float) -> bool:
        """The inferred hold trigger (module docstring): q + t_lock_lead v_est <= q_lock + d_lock_lead."""
        p = self.params
        return position_m + p.stock_t_lock_lead_s * v_est_mps <= p.stock_q_lock_m + p.stock_d_lock_lead_m

    def step(self, t_s: float, measured_position_m: float, reference, measured_force_n: float = math.nan):
        from clamp_controller.controller import Command
        p = self.params
        q = float(measured_position_m)
        if not math.isfinite(q):
            raise ControllerParamError(f'measured_position_m = {measured_position_m!r} must be finite')
        if not self._initialised:
            self.reset(q)
        phase = reference.phase
        v_ref = float(reference.v_ref_mps)
        diff = bool(getattr(reference, 'differential_on', False))
        v_est = self.estimator.step(q)
        if phase == 'opening' and v_ref != 0.0:
            self._moved = True
        elif phase != 'opening':
            self._moved = False
        if phase != 'clamping':
            self._own_hold = False
        elif not self._own_hold and self.lock_lead_reached(q, v_est):
            self._own_hold = True
        if self._own_hold:
            return self._soft_stop('hold', diff, v_est, hold_request=True)
        if phase in _SOFT_STOP_PHASES or (phase == 'opening' and v_ref == 0.0 and self._moved):
            return self._soft_stop(phase, diff, v_est)
        if self._last_phase in _SOFT_STOP_PHASES and phase != self._last_phase:
            self.pid.reset()               # easing (and any start after a soft stop): empty integrator
            self._z = self._z_target = 0.0
        self._last_phase = phase
        if phase == 'opening' and (self._positioning or q >= p.stock_q_open_m - p.stock_d_pos_open_m):
            return self._position_step(q, diff, v_est, v_ref)
        self._positioning = False
        error = v_est - v_ref
        segment, kp = self.kp_schedule(phase, abs(v_ref), diff)
        gains = self._gains[segment].with_kp(kp)
        if phase == 'closing' and self._last_diff and not diff:
            self.pid.set_gains(gains, bumpless=True)          # output for the last error kept
            self._z_target = -(1.0 - p.stock_diff_switch_scale) * self.pid.integral
        else:
            self.pid.set_gains(gains, bumpless=False)
        self._last_diff = diff
        self._z = self._z_target + (self._z - self._z_target) * self._switch
        out = self.pid.step(error, self.dt, u_offset=self._z)
        self._u = out.command
        return Command(self.dac.quantize(out.command), diff, v_est, out.command - self._z, self._z, (), v_ref,
                       segment, False)

    def _position_step(self, q, diff, v_est, v_ref):
        from clamp_controller.controller import Command
        p = self.params
        error = q - p.stock_q_open_m                           # valve axis: beyond the target -> closing force
        if not self._positioning:
            self._positioning = True
            self.position_pid.reset()
            self._bias = self._u - self._position_gains.kp * error
        else:
            self._bias *= self._bias_decay
        out = self.position_pid.step(error, self.dt, u_offset=self._bias)
        self._u = out.command
        return Command(self.dac.quantize(out.command), diff, v_est, out.command - self._bias, self._bias, (), v_ref,
                       'positioning', False)

    def _soft_stop(self, phase, diff, v_est, hold_request: bool = False):
        from clamp_controller.controller import Command
        self._u *= self._soft
        self.pid.reset()
        self._z = self._z_target = 0.0
        self._positioning = False
        self._last_phase = phase
        return Command(self.dac.quantize(self._u), diff, v_est, self._u, 0.0, (), 0.0, 'soft_stop', False,
                       hold_request)


REPLAY_PHASES = ('closing', 'clamping', 'hold', 'easing', 'opening')
#: the phases the differential-switch constants act on (the fit replays up to their end)
SWITCH_PHASES = ('closing', 'clamping')


def replay(params, position_m, v_ref_mps, phase, differential_on, stop: int | None = None):
    """The replica fed a recording's samples: row k's command from row k-1's position and row k's reference,
    phase and differential (the sidecar's io_timing; row 0 uses row 0's position). Returns the list of valve
    commands [V] (DAC-quantised), one a row (rows 0 .. stop-1 with ``stop``)."""
    from clamp_controller.telegrams import ReferenceSample
    ctrl = StockController(params)
    n = len(position_m) if stop is None else min(int(stop), len(position_m))
    out = []
    for k in range(n):
        ref = ReferenceSample(0, k, float(v_ref_mps[k]), 0.0, str(phase[k]), bool(differential_on[k]), False)
        q_prev = float(position_m[k - 1] if k > 0 else position_m[0])
        out.append(ctrl.step(k * params.sample_time_s, q_prev, ref).valve_v)
    return out


def phase_errors(recorded_v, replica_v, phase) -> dict[str, dict[str, float]]:
    """Per phase of REPLAY_PHASES present: {'rms_v', 'max_abs_v', 'samples'} of replica - recorded."""
    import numpy as np
    rec = np.asarray(recorded_v, dtype=float)
    rep = np.asarray(replica_v, dtype=float)
    ph = np.asarray(phase)[:rep.size]
    out = {}
    for name in REPLAY_PHASES:
        m = ph == name
        if m.any():
            r = rep[m] - rec[:rep.size][m]
            out[name] = {'rms_v': float(np.sqrt(np.mean(r * r))), 'max_abs_v': float(np.max(np.abs(r))),
                         'samples': int(m.sum())}
    return out


def fit_switch_constants(params, recordings, start=(0.7, 0.06)) -> dict[str, float]:
    """Fit stock_diff_switch_scale and stock_tau_switch_s (the two constants the sidecar's values do not
    reproduce) to recordings: least squares of the replica's valve command over their closing and clamping rows.
    ``recordings``: iterable of (position_m, v_ref_mps, phase, differential_on, valve_command_v) arrays.
    Returns {'stock_diff_switch_scale', 'stock_tau_switch_s', 'rms_v'} (rms over the fitted rows)."""
    import numpy as np
    from scipy.optimize import least_squares
    recs = []
    for q, v, ph, diff, u in recordings:
        ph = np.asarray(ph)
        rows = np.flatnonzero(np.isin(ph, SWITCH_PHASES))
        if rows.size == 0:
            raise ControllerParamError('fit_switch_constants: a recording has no closing / clamping rows')
        stop = int(rows[-1]) + 1
        recs.append((q, v, ph, diff, np.asarray(u, dtype=float)[:stop], rows, stop))

    def residuals(x):
        trial = params.replace(stock_diff_switch_scale=float(x[0]), stock_tau_switch_s=float(x[1]))
        parts = []
        for q, v, ph, diff, u, rows, stop in recs:
            parts.append((np.asarray(replay(trial, q, v, ph, diff, stop=stop)) - u)[rows])
        return np.concatenate(parts)

    fit = least_squares(residuals, list(start), bounds=([0.0, 1e-3], [2.0, 1.0]), diff_step=1e-3)
    return {'stock_diff_switch_scale': float(fit.x[0]), 'stock_tau_switch_s': float(fit.x[1]),
            'rms_v': float(np.sqrt(np.mean(fit.fun ** 2)))}


def lock_lead_values(params, position_m, phase):
    """The hold trigger's left side minus q_lock, q_{k-1} + t_lock_lead v_est,k - q_lock [m], for every row of a
    recording (the replica's estimator fed row k-1's ADC position, as replay), and the recorded (clamping start,
    hold start) rows."""
    import numpy as np
    q = np.asarray(position_m, dtype=float)
    ph = np.asarray(phase)
    ctrl = StockController(params)
    ctrl.reset(float(q[0]))
    q_prev = np.r_[q[0], q[:-1]]
    v_est = np.array([ctrl.estimator.step(float(x)) for x in q_prev])
    clamping, hold = np.flatnonzero(ph == 'clamping'), np.flatnonzero(ph == 'hold')
    if clamping.size == 0 or hold.size == 0:
        raise ControllerParamError('lock_lead_values: the recording has no clamping -> hold switch')
    return q_prev + params.stock_t_lock_lead_s * v_est - params.stock_q_lock_m, int(clamping[0]), int(hold[0])


def lock_lead_interval(params, recordings) -> tuple[float, float]:
    """The margins d [m] for which the hold trigger fires at the recorded hold row of every recording
    (``recordings``: iterable of (position_m, phase)): [lo, hi) -- the trigger's value at the hold row <= d <
    every value over the clamping rows before it. lo >= hi: no d fits them all."""
    lo, hi = -math.inf, math.inf
    for q, ph in recordings:
        value, clamping, hold = lock_lead_values(params, q, ph)
        lo = max(lo, float(value[hold]))
        hi = min(hi, float(value[clamping:hold].min()))
    return lo, hi


def fit_lock_lead(params, recordings) -> dict[str, float]:
    """stock_d_lock_lead_m fitted to recordings (t_lock_lead: the sidecar's, in ``params``): the middle of
    :func:`lock_lead_interval`. Returns {'stock_d_lock_lead_m', 'lo_m', 'hi_m'}; ControllerParamError when no
    margin fits every recording."""
    lo, hi = lock_lead_interval(params, list(recordings))
    if not lo < hi:
        raise ControllerParamError(f'fit_lock_lead: no margin fits every recording at t_lock_lead = '
                                   f'{params.stock_t_lock_lead_s} s (needs {lo * 1e3:.3f} <= d < {hi * 1e3:.3f} mm)')
    return {'stock_d_lock_lead_m': 0.5 * (lo + hi), 'lo_m': lo, 'hi_m': hi}


def predicted_hold_row(params, position_m, phase) -> int | None:
    """The first row from the recorded clamping start at which the replica's hold trigger fires (None: never)."""
    import numpy as np
    value, clamping, _ = lock_lead_values(params, position_m, phase)
    rows = np.flatnonzero(value[clamping:] <= params.stock_d_lock_lead_m)
    return int(clamping + rows[0]) if rows.size else None
