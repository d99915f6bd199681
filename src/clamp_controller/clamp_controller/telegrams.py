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

COMMAND_DIAGNOSTIC_FIELDS = topics.COMMAND_DIAGNOSTIC_FIELDS     # the topic table's names of the terms encoded below


@dataclass(slots=True)
class Measurement:
    """M_k as the controller uses it (a value: built per telegram, never changed; slots, not frozen, because a
    frozen dataclass costs ~0.5 us more per construction on the 1 kHz path)."""

    seq: int
    tick: int
    crosshead_position_m: float
    cylinder_force_n: float
    p_a_pa: float = math.nan          # measured chamber pressures (NaN: the plant has none, thesis actuator)
    p_b_pa: float = math.nan


@dataclass(slots=True)
class ReferenceSample:
    """R_k in the duck-typed form Controller.step expects (a value, as Measurement)."""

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
_M_SEQ, _M_TICK, _M_POS, _M_PA, _M_PB, _M_F = (_M[n] for n in ('seq', 'tick', 'crosshead_position_m', 'p_a_pa', 'p_b_pa',
                                                               'cylinder_force_n'))
_R_LEN = len(topics.REFERENCE_FIELDS)
_R_SEQ, _R_TICK, _R_V, _R_A, _R_PHASE, _R_DIFF, _R_DONE, _R_TARGET = (
    _R[n] for n in ('seq', 'tick', 'v_ref_mps', 'a_ref_mps2', 'phase_code', 'differential_on', 'done', 'target_position_m'))
# encode_command writes the command telegram in this layout directly (as clamp_plant.telemetry does)
assert topics.COMMAND_FIELDS == ('seq', 'tick', 'valve_v', 'differential_on')
assert COMMAND_DIAGNOSTIC_FIELDS == ('feedback_mps', 'pid_term_v', 'feedforward_term_v', 'setpoint_mps', 'stopped', 'hold_request')


def decode_measurement(data: Sequence[float], area_a_m2: float, area_b_m2: float) -> Measurement:
    if len(data) < _M_LEN:
        f = topics.MEASUREMENT_FIELDS
        raise TelegramLayoutError(f'/io/measurement telegram has {len(data)} values, expected {len(f)} {f}')
    p_a, p_b = data[_M_PA], data[_M_PB]
    if math.isfinite(p_a) and math.isfinite(p_b):
        force = p_a * area_a_m2 - p_b * area_b_m2
    else:
        force = data[_M_F]
    return Measurement(int(data[_M_SEQ]), int(data[_M_TICK]), float(data[_M_POS]), float(force), float(p_a),
                       float(p_b))


def decode_reference(data: Sequence[float]) -> ReferenceSample:
    if len(data) < _R_LEN:
        f = topics.REFERENCE_FIELDS
        raise TelegramLayoutError(f'/reference/setpoint telegram has {len(data)} values, expected {len(f)} {f}')
    try:
        phase = topics.phase_name(data[_R_PHASE])
    except ValueError as exc:
        raise TelegramLayoutError(f'/reference/setpoint: {exc}') from None
    value = float(data[_R_TARGET])
    target = value if math.isfinite(value) else None
    return ReferenceSample(int(data[_R_SEQ]), int(data[_R_TICK]), float(data[_R_V]), float(data[_R_A]), phase,
                           bool(data[_R_DIFF]), bool(data[_R_DONE]), target)


def encode_command(tick: int, command) -> list[float]:
    """U_k: COMMAND_FIELDS (seq = tick) followed by COMMAND_DIAGNOSTIC_FIELDS."""
    return [float(tick), float(tick), float(command.valve_v), 1.0 if command.differential_on else 0.0,
            float(command.v_est_mps), float(command.u_pid_v), float(command.u_ff_v), float(command.v_set_mps),
            1.0 if command.stopped else 0.0, 1.0 if command.hold_request else 0.0]
