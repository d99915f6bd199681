"""Tracking and rest criteria of a run (issue 13 must-show 3), from the TRUE plant signals of a RunTrace.

* constant-reference stretches: maximal runs of ticks in a movement or hold phase whose reference velocity
  does not change (|v_ref,k - v_ref,k-1| <= ``tol_mps``) and which last at least ``min_s`` (100 ms);
* band RMS: the 5-30 Hz content of v_true - v_ref over a stretch: a zero-phase 4th-order Butterworth band pass
  (scipy.signal.sosfiltfilt) of the error over the whole run, its RMS over the stretch (the stretch's first and
  last 20 ms, where the filter sees the ramps around it, excluded);
* rest after a stop: from the first tick at which the controller reports ``stopped``, the first time from which
  |v_true| < ``rest_mps`` (1 mm/s) to the end of the run; the criterion is that this is within 0.2 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .summary import run_trace

BAND_HZ = (5.0, 30.0)
STRETCH_PHASES = ('closing', 'clamping', 'opening', 'hold', 'easing')


@dataclass(frozen=True)
class Stretch:
    start_s: float
    end_s: float
    v_ref_mps: float
    phase: str
    band_rms_mps: float


def constant_reference_stretches(trace, min_s: float = 0.1, tol_mps: float = 1e-9, band_hz=BAND_HZ,
                                 edge_s: float = 0.02, period_s: float = 1e-3) -> list[Stretch]:
    from scipy.signal import butter, sosfiltfilt
    n = trace.n
    if n < 50:
        return []
    err = trace.v_at_tick_mps - trace.v_ref_mps
    sos = butter(4, band_hz, btype='bandpass', fs=1.0 / period_s, output='sos')
    band = sosfiltfilt(sos, err)
    out = []
    i = 0
    vr = trace.v_ref_mps
    ph = trace.phase
    while i < n:
        j = i + 1
        while j < n and abs(vr[j] - vr[j - 1]) <= tol_mps and ph[j] == ph[i]:
            j += 1
        if (j - i) * period_s >= min_s - 1e-12 and ph[i] in STRETCH_PHASES:
            e = int(round(edge_s / period_s))
            seg = band[i + e:j - e]
            out.append(Stretch(i * period_s, j * period_s, float(vr[i]), str(ph[i]),
                               float(np.sqrt(np.mean(seg ** 2))) if seg.size else math.nan))
        i = j
    return out


def rest_after_stop(trace, rest_mps: float = 1e-3, period_s: float = 1e-3):
    """(t_stop, time to rest [s]) after the first 'stopped' tick; (nan, nan) without a stop; time to rest inf if
    the crosshead never comes to rest and stays there."""
    stopped = np.nonzero(np.nan_to_num(getattr(trace, 'stopped', np.zeros(trace.n))) > 0.5)[0]
    if not stopped.size:
        return math.nan, math.nan
    k0 = int(stopped[0])
    moving = np.nonzero(np.abs(trace.v_mps[k0:]) >= rest_mps)[0]
    if not moving.size:
        return k0 * period_s, 0.0
    last = int(moving[-1])
    if k0 + last >= trace.n - 1:
        return k0 * period_s, math.inf
    return k0 * period_s, (last + 1) * period_s


def tracking_report(result) -> dict:
    """The must-show-3 figures of an in-process RunResult (true speed, stretches, rest after a stop)."""
    tr = run_trace(result)
    from clamp_controller.telegrams import COMMAND_DIAGNOSTIC_FIELDS
    from clamp_io import topics
    cm = result.recording.rows[topics.CONTROLLER_COMMAND.name][:tr.n]
    i = len(topics.COMMAND_FIELDS) + COMMAND_DIAGNOSTIC_FIELDS.index('stopped')
    tr.stopped = np.array([p[i] if i < len(p) else 0.0 for _, p in cm])
    stretches = constant_reference_stretches(tr)
    worst = max(stretches, key=lambda s: s.band_rms_mps) if stretches else None
    t_stop, t_rest = rest_after_stop(tr)
    return {'stretches': len(stretches),
            'worst_band_rms_mps': worst.band_rms_mps if worst else math.nan,
            'worst_stretch': None if worst is None else {'start_s': worst.start_s, 'end_s': worst.end_s,
                                                          'v_ref_mps': worst.v_ref_mps, 'phase': worst.phase},
            'stop_t_s': t_stop, 'rest_after_stop_s': t_rest}
