"""Transport side of the reference, pure (no rclpy): setpoint layout and the lockstep tick rule.

DESIGN tick schedule, step 3: R_k = ref(M_{k-1}, t_k); a controller's hold request on its command telegram
U_j (the sidecar stock replica's own hold trigger) is followed at the next setpoint (:meth:`ReferenceStepper.
on_command`). :class:`ReferenceStepper` receives clock
ticks and measurement telegrams in any order and emits R_k as soon as M_{k-1} is known. A
measurement telegram with seq >= k proves M_{k-1} lost (in-order reliable transport); then the
newest older measurement is used and ``stale_ticks`` counts it. A telegram whose position is not
finite (the rack's lockstep lost marker, all values NaN, or a corrupted telegram, counted in
``rejected_nonfinite``) proves M_seq unusable the same way: never propagated into the profile. Tick 0
(no M_{-1}) uses the scenario's start position.
"""
from __future__ import annotations

import math
from typing import Sequence

from clamp_io import topics

from .errors import ReferenceError
from .profile import PHASES, ProfileGenerator, Reference

#: /reference/setpoint payload: the topic table's layout, plus target_position_m (NaN = none)
SETPOINT_FIELDS = topics.REFERENCE_FIELDS if 'target_position_m' in topics.REFERENCE_FIELDS \
    else topics.REFERENCE_FIELDS + ('target_position_m',)

_POSITION_INDEX = topics.field_index(topics.MEASUREMENT_FIELDS, 'crosshead_position_m')
_SEQ_INDEX = topics.field_index(topics.MEASUREMENT_FIELDS, 'seq')
_COMMAND_LAYOUT = topics.COMMAND_FIELDS + topics.COMMAND_DIAGNOSTIC_FIELDS
_COMMAND_TICK = topics.field_index(_COMMAND_LAYOUT, 'tick')
_HOLD_REQUEST = topics.field_index(_COMMAND_LAYOUT, 'hold_request')
_TRANSPORT_CODES = {name: float(code) for code, name in enumerate(topics.PHASE_NAMES)}   # transport_phase_code
_IDLE_CODE = _TRANSPORT_CODES['idle']
# pack_setpoint writes the payload in this layout directly (as clamp_plant.telemetry does)
assert SETPOINT_FIELDS == ('seq', 'tick', 'v_ref_mps', 'a_ref_mps2', 'phase_code', 'differential_on', 'done',
                           'target_position_m')


def phases_agree_with_topic_table() -> bool:
    """PHASES must extend clamp_io.topics.PHASE_NAMES (append only)."""
    return PHASES[:len(topics.PHASE_NAMES)] == tuple(topics.PHASE_NAMES)


def transport_phase_code(phase: str) -> int:
    """phase_code on the wire: index in clamp_io.topics.PHASE_NAMES. A phase the topic table does not
    (yet) know -- 'done' -- goes as 'idle' (the mechanism at rest); the ``done`` field carries it."""
    return int(_TRANSPORT_CODES.get(phase, _IDLE_CODE))


def pack_setpoint(seq: int, tick: int, ref: Reference) -> list[float]:
    """R_k -> Float64MultiArray.data in :data:`SETPOINT_FIELDS` order."""
    return [float(seq), float(tick), ref.v_ref_mps, ref.a_ref_mps2,
            _TRANSPORT_CODES.get(ref.phase, _IDLE_CODE),                  # transport_phase_code, as float
            1.0 if ref.differential_on else 0.0, 1.0 if ref.done else 0.0,
            math.nan if ref.target_position_m is None else ref.target_position_m]


class ReferenceStepper:
    """Lockstep wrapper of a ProfileGenerator: clock ticks + measurements in, packed setpoints out."""

    def __init__(self, generator: ProfileGenerator, period_s: float, start_position_m: float):
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ReferenceError(f'period_s must be > 0, got {period_s!r}')
        self.generator = generator
        self.period_s = float(period_s)
        self.start_position_m = float(start_position_m)
        self._positions: dict[int, float] = {}   # seq -> measured position
        self._newest_seq = -1
        self._pending: list[int] = []
        self._last_tick = -1
        self._last_position_m = self.start_position_m
        self.stale_ticks = 0
        self.rejected_nonfinite = 0               # corrupted telegrams (non-finite position, not a marker)
        self._unusable: set[int] = set()          # seqs known lost / rejected
        self._last_seq = -1                       # seq of the measurement used last
        self.last_reference: Reference | None = None

    def on_clock(self, k: int) -> list[list[float]]:
        """Clock tick k (`clamp_io.schedule.clock_tick`); returns the setpoints that can be computed now (usually
        this tick's)."""
        if k > self._last_tick and k not in self._pending:
            self._pending.append(k)
        return self._drain()

    def on_measurement(self, data: Sequence[float]) -> list[list[float]]:
        """A measurement telegram ([seq, tick, ...] in topics.MEASUREMENT_FIELDS order)."""
        if len(data) <= _POSITION_INDEX:
            raise ReferenceError(f'measurement telegram too short: {len(data)} values, need {_POSITION_INDEX + 1}')
        seq = int(data[_SEQ_INDEX])
        q = float(data[_POSITION_INDEX])
        if math.isfinite(q):
            self._positions[seq] = q
            if seq > self._newest_seq:
                self._newest_seq = seq
        else:
            if not all(math.isnan(v) for v in data[2:]):
                self.rejected_nonfinite += 1
            self._unusable.add(seq)
        return self._drain()

    def on_command(self, data: Sequence[float]) -> None:
        """A command telegram U_j (topics.COMMAND_FIELDS + COMMAND_DIAGNOSTIC_FIELDS): its hold_request, when set,
        goes to the generator (ProfileGenerator.request_hold at t_j); the next setpoint follows it. A telegram that
        ends after the prefix, carries no request or no finite tick changes nothing."""
        if len(data) > _HOLD_REQUEST and data[_HOLD_REQUEST] > 0.5 and math.isfinite(data[_COMMAND_TICK]):
            self.generator.request_hold(int(data[_COMMAND_TICK]) * self.period_s)

    def _position_for(self, k: int) -> float | None:
        """M_{k-1}, a stale stand-in when M_{k-1} is provably lost, or None (wait)."""
        if k == 0:
            return self.start_position_m
        if k - 1 in self._positions:
            self._last_seq = k - 1
            return self._positions[k - 1]
        if self._newest_seq >= k or k - 1 in self._unusable:   # M_{k-1} lost: the newest older one
            self.stale_ticks += 1
            older = [s for s in self._positions if s < k - 1 and s > self._last_seq]   # e.g. delayed by jitter
            if older:
                self._last_seq = max(older)
                return self._positions[self._last_seq]
            return self._last_position_m
        return None

    def _drain(self) -> list[list[float]]:
        out = []
        self._pending.sort()
        while self._pending:
            k = self._pending[0]
            q = self._position_for(k)
            if q is None:
                break
            self._pending.pop(0)
            self._last_tick = k
            self._last_position_m = q
            ref = self.generator.step(k * self.period_s, q)
            self.last_reference = ref
            out.append(pack_setpoint(k, k, ref))
            for s in [s for s in self._positions if s < k]:
                del self._positions[s]
            if self._unusable:
                self._unusable = {s for s in self._unusable if s >= k}
        return out


def build_stepper(values, spec=None) -> ReferenceStepper:
    """The reference core for validated parameter values (one mapping for node.py and the harness; ``spec``: the
    machine spec file they name, already loaded)."""
    from clamp_plant.spec import MachineSpec
    from .params import profile_values
    from .profile import MachineLimits, ProfileParams
    if spec is None:
        spec = MachineSpec.load(values['machine_spec'] or None)
    params = ProfileParams.from_values(profile_values(values), MachineLimits.from_spec(spec))
    scenario = values['scenario']
    start_m = params.q_lock if scenario == 'opening' else params.q_open
    return ReferenceStepper(ProfileGenerator(params, scenario), 1.0 / spec.io.sample_rate_hz, start_m)
