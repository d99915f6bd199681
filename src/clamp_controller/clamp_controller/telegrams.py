"""Decoding / encoding of the controller's Float64MultiArray telegrams (pure, no rclpy).

Field layouts come from THE topic table ``clamp_io.topics`` (MEASUREMENT_FIELDS,
REFERENCE_FIELDS, COMMAND_FIELDS, PHASE_NAMES); nothing is hard-coded here except the
controller's own diagnostic values appended after COMMAND_FIELDS (the rack ignores extra
trailing values): :data:`COMMAND_DIAGNOSTIC_FIELDS`.

Cylinder force for the mold protection: F_cyl = p_A A_A - p_B A_B from the measured pressures,
or the telegram's ``cylinder_force_n`` when the pressures are NaN (thesis actuator).
The optional ``target_position_m`` of the reference is read if the table has that field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from clamp_io import topics

from clamp_controller.errors import TelegramLayoutError

COMMAND_DIAGNOSTIC_FIELDS = ('v_est_mps', 'u_pid_v', 'u_ff_v', 'v_set_mps', 'stopped')


@dataclass(frozen=True)
class Measurement:
    seq: int
    tick: int
    crosshead_position_m: float
    cylinder_force_n: float


@dataclass(frozen=True)
class ReferenceSample:
    """R_k in the duck-typed form Controller.step expects."""

    seq: int
    tick: int
    v_ref_mps: float
    a_ref_mps2: float
    phase: str
    differential_on: bool
    done: bool
    target_position_m: float | None = None


# field indices, looked up once in the topic table
_M = {n: i for i, n in enumerate(topics.MEASUREMENT_FIELDS)}
_M_LEN = len(topics.MEASUREMENT_FIELDS)
_R = {n: i for i, n in enumerate(topics.REFERENCE_FIELDS)}


def decode_measurement(data: Sequence[float], area_a_m2: float, area_b_m2: float) -> Measurement:
    if len(data) < _M_LEN:
        f = topics.MEASUREMENT_FIELDS
        raise TelegramLayoutError(f'/io/measurement telegram has {len(data)} values, expected {len(f)} {f}')
    p_a, p_b = data[_M['p_a_pa']], data[_M['p_b_pa']]
    if math.isfinite(p_a) and math.isfinite(p_b):
        force = p_a * area_a_m2 - p_b * area_b_m2
    else:
        force = data[_M['cylinder_force_n']]
    return Measurement(int(data[_M['seq']]), int(data[_M['tick']]), float(data[_M['crosshead_position_m']]),
                       float(force))


def decode_reference(data: Sequence[float]) -> ReferenceSample:
    f = topics.REFERENCE_FIELDS
    if len(data) < len(f):
        raise TelegramLayoutError(f'/reference/setpoint telegram has {len(data)} values, expected {len(f)} {f}')
    code = data[_R['phase_code']]
    try:
        phase = topics.phase_name(code)
    except ValueError as exc:
        raise TelegramLayoutError(f'/reference/setpoint: {exc}') from None
    value = float(data[_R['target_position_m']])
    target = value if math.isfinite(value) else None
    return ReferenceSample(int(data[_R['seq']]), int(data[_R['tick']]), float(data[_R['v_ref_mps']]),
                           float(data[_R['a_ref_mps2']]), phase, bool(data[_R['differential_on']]),
                           bool(data[_R['done']]), target)


def encode_command(tick: int, command) -> list[float]:
    """U_k: COMMAND_FIELDS (seq = tick) followed by COMMAND_DIAGNOSTIC_FIELDS."""
    base = {'seq': float(tick), 'tick': float(tick), 'valve_v': float(command.valve_v),
            'differential_on': 1.0 if command.differential_on else 0.0}
    diag = {'v_est_mps': command.v_est_mps, 'u_pid_v': command.u_pid_v, 'u_ff_v': command.u_ff_v,
            'v_set_mps': command.v_set_mps, 'stopped': 1.0 if command.stopped else 0.0}
    return [base[n] for n in topics.COMMAND_FIELDS] + [float(diag[n]) for n in COMMAND_DIAGNOSTIC_FIELDS]
