"""Run summary of a recorded run (cli-contract "Run summary"), from the TRUE plant signals.

True values come from /plant/state (q, dq/dt at t_{k+1}) and /plant/forces (clamp force at
t_{k+1}); the reference from /reference/setpoint (R_k at t_k); the controller's diagnostics from
/controller/command (clamp_controller.telegrams.COMMAND_DIAGNOSTIC_FIELDS). Definitions:

* ``duration_s``: closing -- from the closing command (first tick with v_ref != 0) until the true
  crosshead position first reaches ``end_position_m`` (default 0.002 m, linear interpolation
  between samples); opening -- from the first easing tick until the crosshead is within 0.002 m
  of the open position; cycle -- from the closing command until that opening arrival.
* speeds: highest true |v| on the closing stroke in 0.27 m <= q <= 0.41 m
  (``speed_at_mold_protection_mps``) and from q < 0.27 m until die-kiss contact (first sample
  with a clamp force > 0) (``speed_at_die_kiss_mps``); a speed above the zone limit is a
  ``limit_violations`` entry, one per excursion: kind, position and time of its first sample,
  its peak speed and the limit.
* ``lock_position_m`` / ``clamp_force_settled_n``: mean true q / clamp force over the last
  ``settle_window_s`` of the lock hold (phase hold, or the end of a closing run).
* ``rms_velocity_error_mps`` / ``max_velocity_error_mps``: v_true(t_k) - v_ref,k over the ticks of
  the duration window whose phase is a movement phase (closing, opening).
* ``margins_m``: clamp_reference.margins of the closing stroke (true q, v).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clamp_io import topics

from .scenarios import CLOSING_END_M, OPENING_END_TOL_M

MOVEMENT_PHASES = ('closing', 'opening')
_REF = topics.REFERENCE_FIELDS


@dataclass
class RunTrace:
    """Arrays per tick k (index k): reference R_k, command U_k, true state at t_k (v_at_tick) and at t_{k+1}."""

    t_s: np.ndarray            # t_k
    q_m: np.ndarray            # true q(t_{k+1})
    v_mps: np.ndarray          # true v(t_{k+1})
    q_at_tick_m: np.ndarray    # true q(t_k)
    v_at_tick_mps: np.ndarray  # true v(t_k)
    clamp_force_n: np.ndarray  # true F_clamp(t_{k+1})
    cylinder_force_n: np.ndarray
    v_ref_mps: np.ndarray
    phase: np.ndarray          # phase names per tick ('done' where the done flag is set)
    valve_v: np.ndarray
    u_pid_v: np.ndarray
    u_ff_v: np.ndarray
    v_est_mps: np.ndarray
    events: list

    @property
    def n(self) -> int:
        return len(self.t_s)


def _col(rows, i, n, default=math.nan):
    out = np.full(n, default)
    for k, (_, p) in enumerate(rows[:n]):
        if i < len(p):
            out[k] = p[i]
    return out


def run_trace(result) -> RunTrace:
    """The aligned arrays of an in-process RunResult (clamp_harness.loop.run_in_process)."""
    from clamp_controller.telegrams import COMMAND_DIAGNOSTIC_FIELDS
    rows = result.recording.rows
    st = rows[topics.PLANT_STATE.name]
    sp = rows[topics.REFERENCE_SETPOINT.name]
    cm = rows[topics.CONTROLLER_COMMAND.name]
    n = min(len(st), len(sp), len(cm))
    q = np.array([p[0][0] for _, p in st[:n]])
    v = np.array([p[1][0] for _, p in st[:n]])
    fcyl = np.array([p[2][0] for _, p in st[:n]])
    fr = rows.get(topics.PLANT_FORCES.name, [])
    fclamp = _col(fr, topics.FORCES_FIELDS.index('clamp_force_n'), n) if fr else \
        np.array([p[2][1] for _, p in st[:n]])
    analog = rows[topics.PLANT_ANALOG.name]
    q0 = float(analog[0][1][topics.ANALOG_FIELDS.index('crosshead_position_m')]) if analog else float(q[0])
    codes = _col(sp, _REF.index('phase_code'), n, 0.0)
    done = _col(sp, _REF.index('done'), n, 0.0)
    phase = np.array(['done' if d > 0.5 else topics.PHASE_NAMES[int(c)] for c, d in zip(codes, done)])
    base = len(topics.COMMAND_FIELDS)
    diag = {name: _col(cm, base + i, n) for i, name in enumerate(COMMAND_DIAGNOSTIC_FIELDS)}
    events = [p for _, p in rows.get(topics.SUPERVISOR_EVENTS.name, [])]
    return RunTrace(t_s=np.arange(n) * 1e-3, q_m=q, v_mps=v, q_at_tick_m=np.concatenate([[q0], q[:-1]]),
                    v_at_tick_mps=np.concatenate([[0.0], v[:-1]]), clamp_force_n=fclamp, cylinder_force_n=fcyl,
                    v_ref_mps=_col(sp, _REF.index('v_ref_mps'), n, 0.0), phase=phase,
                    valve_v=_col(cm, topics.COMMAND_FIELDS.index('valve_v'), n, 0.0),
                    u_pid_v=diag['pid_term_v'], u_ff_v=diag['feedforward_term_v'], v_est_mps=diag['feedback_mps'],
                    events=events)


def _first_crossing(t, x, level, below: bool, start: int = 0):
    """Interpolated time where x first gets <= level (below) / >= level, from index start; nan if never."""
    hit = np.nonzero(x[start:] <= level if below else x[start:] >= level)[0]
    if not hit.size:
        return math.nan, None
    i = start + int(hit[0])
    if i == 0 or x[i] == x[i - 1]:
        return float(t[i]), i
    f = (level - x[i - 1]) / (x[i] - x[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1])), i


def _excursions(kind, mask, q, t, speed, limit):
    out = []
    i, n = 0, len(mask)
    while i < n:
        if mask[i] and speed[i] > limit:
            j = i
            while j < n and mask[j] and speed[j] > limit:
                j += 1
            out.append({'kind': kind, 'position_m': float(q[i]), 't_s': float(t[i]),
                        'speed_mps': float(speed[i:j].max()), 'limit_mps': float(limit)})
            i = j
        else:
            i += 1
    return out


def run_summary(result, end_position_m: float = CLOSING_END_M, open_position_m: float | None = None,
                x_mp_m: float = 0.41, v_mp_limit_mps: float = 0.68, x_dk_m: float = 0.27,
                v_dk_limit_mps: float = 0.24, settle_window_s: float = 0.1) -> dict:
    """The contract's run-summary keys (plus extras) of a RunResult; ``bag`` is left to the caller."""
    from clamp_reference.margins import closing_margins
    tr = run_trace(result)
    scenario = result.scenario
    values = getattr(result, 'values', {}) or {}
    if open_position_m is None:
        open_position_m = float(values.get('reference', {}).get('q_open', 1.62))
    t_state = tr.t_s + 1e-3
    t, q, v, speed = t_state, tr.q_m, tr.v_mps, np.abs(tr.v_mps)
    moving = np.nonzero(np.abs(tr.v_ref_mps) > 0.0)[0]
    t_cmd = float(tr.t_s[moving[0]]) if moving.size else 0.0

    # closing stroke: from the start until die-kiss contact (first clamp force > 0)
    summary = {'scenario': scenario, 'failure': getattr(result, 'failure', None)}
    i_contact = die_kiss_contact_index(tr.clamp_force_n)
    has_closing = scenario in ('closing', 'cycle')
    violations = []
    if has_closing:
        stroke = np.zeros(tr.n, bool)
        stroke[:i_contact] = True
        stroke &= v < 0.0               # the limits apply to the closing movement
        in_mp = stroke & (q <= x_mp_m) & (q >= x_dk_m)
        in_dk = stroke & (q < x_dk_m)
        summary['speed_at_mold_protection_mps'] = float(speed[in_mp].max()) if in_mp.any() else math.nan
        summary['speed_at_die_kiss_mps'] = float(speed[in_dk].max()) if in_dk.any() else math.nan
        violations += _excursions('mold_protection', in_mp, q, t, speed, v_mp_limit_mps)
        violations += _excursions('die_kiss', in_dk, q, t, speed, v_dk_limit_mps)
        try:
            end = min(i_contact + 1, tr.n)
            m = closing_margins(t[:end], q[:end], v[:end], x_mp_m, v_mp_limit_mps, x_dk_m, v_dk_limit_mps)
            summary['margins_m'] = {'mold_protection': m.margin_mp_m, 'die_kiss': m.margin_dk_m}
        except ValueError:
            summary['margins_m'] = {'mold_protection': math.nan, 'die_kiss': math.nan}
    else:
        summary['speed_at_mold_protection_mps'] = math.nan
        summary['speed_at_die_kiss_mps'] = math.nan
    summary['limit_violations'] = violations

    # duration
    t_close, i_close = _first_crossing(t, q, end_position_m, below=True) if has_closing else (math.nan, None)
    if scenario == 'closing':
        t_end, window_start = t_close, int(round(t_cmd * 1e3))
        t0 = t_cmd
    else:
        ease = np.nonzero(tr.phase == 'easing')[0]
        i_ease = int(ease[0]) if ease.size else 0
        t_open, _ = _first_crossing(t, q, open_position_m - OPENING_END_TOL_M, below=False, start=i_ease)
        if not ease.size:        # a run stopped before easing (interrupted, failed) never reached the open end
            t_open = math.nan
        t0 = float(tr.t_s[i_ease]) if scenario == 'opening' else t_cmd
        t_end, window_start = t_open, int(round(t0 * 1e3))
    summary['duration_s'] = float(t_end - t0) if math.isfinite(t_end) else math.nan
    if has_closing:
        summary['closing_duration_s'] = float(t_close - t_cmd) if math.isfinite(t_close) else math.nan

    # clamp force and lock position
    summary['peak_clamp_force_n'] = float(tr.clamp_force_n.max()) if tr.n else math.nan
    hold = np.nonzero(np.isin(tr.phase, ('hold', 'done')) & (np.arange(tr.n) < _first_index(tr.phase, 'easing')))[0]
    if has_closing and hold.size:
        last = hold[-1]
        w = hold[hold > last - settle_window_s * 1e3]
        summary['lock_position_m'] = float(q[w].mean())
        summary['lock_position_range_m'] = [float(q[w].min()), float(q[w].max())]
        summary['clamp_force_settled_n'] = float(tr.clamp_force_n[w].mean())
    else:
        summary['lock_position_m'] = math.nan
        summary['clamp_force_settled_n'] = math.nan

    # velocity tracking in the movement phases of the duration window
    i_end = tr.n if not math.isfinite(t_end) else min(tr.n, int(math.ceil(t_end * 1e3)))
    sel = np.zeros(tr.n, bool)
    sel[window_start:i_end] = True
    sel &= np.isin(tr.phase, MOVEMENT_PHASES)
    err = tr.v_at_tick_mps[sel] - tr.v_ref_mps[sel]
    summary['rms_velocity_error_mps'] = float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan
    summary['max_velocity_error_mps'] = float(np.max(np.abs(err))) if err.size else math.nan
    summary['rms_pid_v'] = float(np.sqrt(np.nanmean(tr.u_pid_v[sel] ** 2))) if sel.any() else math.nan
    summary['rms_ff_v'] = float(np.sqrt(np.nanmean(tr.u_ff_v[sel] ** 2))) if sel.any() else math.nan
    summary['rms_valve_v'] = float(np.sqrt(np.mean(tr.valve_v[sel] ** 2))) if sel.any() else math.nan
    summary['controller_events'] = sorted({e.get('event') for e in tr.events if e.get('source') == 'controller'})
    summary['stopped'] = 'obstacle' in summary['controller_events'] or 'sensor_fault' in summary['controller_events']
    summary['bag'] = None
    return summary


def _first_index(phase, name) -> int:
    idx = np.nonzero(phase == name)[0]
    return int(idx[0]) if idx.size else len(phase)


def die_kiss_contact_index(clamp_force_n: np.ndarray) -> int:
    """Die-kiss contact: the first sample with a clamp force > 0 (len when there is none); the die-kiss zone's
    speed limit applies from x_dk until here (the one definition; the plots draw the limit to it too)."""
    contact = np.nonzero(np.asarray(clamp_force_n) > 0.0)[0]
    return int(contact[0]) if contact.size else int(np.asarray(clamp_force_n).size)
