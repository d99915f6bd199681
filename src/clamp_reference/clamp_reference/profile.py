"""Position-triggered zoned velocity reference of the clamp (thesis sections 2.2, 4.3, 4.7).

Sign convention: docs/DESIGN.md -- q [m] crosshead position (0 closed, 1.62 open), v = dq/dt
(negative while closing). Speeds in :class:`ProfileParams` are magnitudes; the generator applies
the sign of the movement.

Closing (A -> B -> C -> D, section 2.2.2)::

    closing : 0 -> -v_fast in t_acc (cycloid in time, differential on), constant,
              at q <= q_dec1: -> -v_mp in t_dec1 (cycloid); at q <= q_dec2: -> -v_dk in t_dec2
              (cycloid, differential off; off at q <= q_diff_off at the latest)
    clamping: at q <= q_contact + clamp_margin (or a contact flag): -> -v_clamp in t_clamp_acc
              (cycloid), then lock approach |v| = min(v_clamp, k_lock (q - q_lock))
    hold    : at q - q_lock <= d_pos_lock: v = 0, target_position_m = q_lock (the controller's PI
              position loop finishes the stroke), for t_hold; with ``d_lock_law_end`` > 0 the lock law
              goes on in the hold, v = -k_lock (q - q_lock) (no step at the switch), until q - q_lock <=
              d_lock_law_end, then as above (the lock declared at d_pos_lock, the approach unchanged); or when the
              controller asks for it
              (:meth:`ProfileGenerator.request_hold`, the command telegram's hold_request: the sidecar stock
              replica's lock lead trigger), the hold time then counted from the controller's tick; with
              ``hold_by_controller`` = 1 only then (the position trigger kept as a fallback at q <= q_lock)
Opening (D -> C -> A, section 2.2.3)::

    easing  : v_ease0 -> v_ease1 in t_ease (linear in time: releases the clamp force), constant
    opening : at q >= q_contact + release_margin: -> v_open in t_acc_open (cycloid), constant,
              at q >= q_open_dec: S-curve IN POSITION -> v_open_low, reached at q_open - d_pos_open;
              then v = min(v_open_low, k_open_pos (q_open - q)) with target_position_m = q_open
              (k_open_pos = 0: v_open_low / d_pos_open, the linear law from q_open - d_pos_open);
              at q >= q_open - pos_tolerance: v = 0 for t_settle
    done    : v = 0, the last target kept

Every trigger compares the measured position handed to :meth:`ProfileGenerator.step` (at tick k
the caller passes M_{k-1}, DESIGN tick schedule); a ramp triggered at t_k starts at t_k from the
reference value at t_k, so a new ramp may interrupt an unfinished one (as the stock controller does);
with ``dec1_overlap`` = 1 (default 0 = stock): when q_dec2 interrupts an unfinished dec1 ramp, dec1 keeps acting and the reference is the
slower of both (dec2 restarts with zero slope and would stall the deceleration at the zone).

Cycloidal (modified-sine) ramp, derived here (not from the thesis, which gives the shape only in
figures 2-4 .. 2-6): with x = tau/T in [0, 1] and dv = v1 - v0,
    v(tau) = v0 + dv (x - sin(2 pi x) / (2 pi))
    a(tau) = dv / T (1 - cos(2 pi x))          (= dv/dtau exactly; a = 0 at both ends, peak 2 dv/T)
S-curve in position: the same shape with x = (q - q_open_dec) / L, L = q_open - d_pos_open - q_open_dec;
its time derivative is a = dv/dq * dq/dt, evaluated along the reference (dq/dt = v_ref). The lock and
final-positioning laws v = -k (q - q_target) likewise give a = -k v_ref.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Mapping

from .errors import ProfileError, ReferenceError, ScenarioError
from .params import SCENARIOS

#: phase names; phase_code = index (transport). Prefix = clamp_io.topics.PHASE_NAMES (append only).
PHASES = ('idle', 'closing', 'clamping', 'hold', 'easing', 'opening', 'done')

_TIME_EPS_S = 1e-9   # tolerance when comparing elapsed times built from sums of 1 ms ticks
# segment label once its time ramp has finished (ProfileGenerator._output)
_AFTER_RAMP = {'acc': 'fast', 'dec1': 'mp', 'dec2': 'dk', 'clamp_acc': 'clamp', 'ease': 'release'}


def phase_code(phase: str) -> int:
    """Integer code of a phase for transport (index in :data:`PHASES`)."""
    try:
        return PHASES.index(phase)
    except ValueError:
        raise ReferenceError(f'unknown phase {phase!r}; known: {", ".join(PHASES)}') from None


# --------------------------------------------------------------------------------------------
# machine limits (from the machine spec)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MachineLimits:
    """What the machine and the safety zones allow (from the machine spec, never hard-coded)."""

    open_position_m: float
    stroke_m: float
    x_mp_m: float               # mold protection zone start
    v_mp_limit_mps: float       # speed limit from x_mp on
    x_dk_m: float               # die-kiss position
    v_dk_limit_mps: float       # speed limit at die-kiss
    max_speed_differential_mps: float   # closing, differential on: Q / (A_A - A_B)
    max_speed_closing_mps: float        # closing, differential off: Q / A_A
    max_speed_opening_mps: float        # opening (pump into B): Q / A_B

    @classmethod
    def from_spec(cls, spec) -> 'MachineLimits':
        """From a ``clamp_plant.spec.MachineSpec``: pump flow over the effective area per circuit."""
        flow_m3s = spec.hydraulics.pump_max_flow_m3s
        area_a_m2 = spec.cylinder.area_a_m2
        area_b_m2 = spec.cylinder.area_b_m2
        # differential circuit (section 2.5.3): B oil is fed into A, the pump supplies A_A - A_B per m
        return cls(open_position_m=spec.profile.open_position_m, stroke_m=spec.cylinder.stroke_m,
                   x_mp_m=spec.profile.mold_protection_start_m, v_mp_limit_mps=spec.profile.mold_protection_speed_mps,
                   x_dk_m=spec.profile.die_kiss_position_m, v_dk_limit_mps=spec.profile.die_kiss_speed_mps,
                   max_speed_differential_mps=flow_m3s / (area_a_m2 - area_b_m2),
                   max_speed_closing_mps=flow_m3s / area_a_m2,
                   max_speed_opening_mps=flow_m3s / area_b_m2)

    @classmethod
    def load(cls, path=None) -> 'MachineLimits':
        """From a machine spec YAML (default: the spec shipped with clamp_plant)."""
        from clamp_plant.spec import MachineSpec
        return cls.from_spec(MachineSpec.load(path))


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------
_TIMES = ('t_acc', 't_dec1', 't_dec2', 't_clamp_acc', 't_hold', 't_ease', 't_acc_open', 't_settle')
_SPEEDS = ('v_fast', 'v_mp', 'v_dk', 'v_clamp', 'v_ease1', 'v_open', 'v_open_low')
_POSITIVE = ('k_lock', 'd_pos_lock', 'd_pos_open', 'q_contact', 'q_open', 'pos_tolerance')
_NONNEGATIVE = ('v_ease0', 'q_lock', 'clamp_margin', 'release_margin', 'dec1_overlap', 'hold_by_controller',
                'allow_zone_violation', 'd_lock_law_end', 'k_open_pos')


@dataclass(frozen=True)
class ProfileParams:
    """Stock profile settings (defaults: M01 sidecar ``profile``), validated against ``limits``.

    Speeds are magnitudes [m/s], positions crosshead q [m], times [s]. Construction raises
    :class:`ProfileError` naming the parameter when the profile cannot be met. ``limits=None``
    loads the machine spec shipped with clamp_plant.

    The zone rules (each zone's deceleration point before the zone it protects, the reference down to the zone's
    limit speed where the zone starts: :meth:`_check_zone_rules`) are one rule for both zones; they are waived only
    with ``allow_zone_violation`` = 1, the explicit override for running a deliberately bad profile (the thesis's
    Table 4-1 run 3, whose violation the supervisor and the run summary then show). Every other check (pump flow,
    ordering, geometry, the ramps fitting before the next trigger) stays.
    """

    v_fast: float = 1.25
    t_acc: float = 0.25     # the machine's maximum acceleration: the valve just saturates (see params.py)
    q_dec1: float = 0.75
    v_mp: float = 0.64      # 0.04 m/s below the 0.68 limit (sidecar 0.66; see params.py)
    t_dec1: float = 0.21    # see params.py (sidecar 0.25)
    q_diff_off: float = 0.45
    q_dec2: float = 0.5
    v_dk: float = 0.225
    t_dec2: float = 0.36
    q_contact: float = 0.1751
    clamp_margin: float = 0.003
    v_clamp: float = 0.6
    t_clamp_acc: float = 0.1
    k_lock: float = 20.0
    q_lock: float = 0.001
    d_pos_lock: float = 0.003
    t_hold: float = 1.0
    v_ease0: float = 0.02
    v_ease1: float = 0.5
    t_ease: float = 0.35
    release_margin: float = 0.01
    v_open: float = 1.0
    t_acc_open: float = 0.3
    q_open_dec: float = 1.35
    v_open_low: float = 0.2
    d_pos_open: float = 0.012
    q_open: float = 1.62
    pos_tolerance: float = 0.0002
    t_settle: float = 0.3
    dec1_overlap: float = 0.0   # 1: an unfinished dec1 keeps acting after q_dec2 (params.py)
    hold_by_controller: float = 0.0   # 1: hold at the controller's request only (fallback q <= q_lock; params.py)
    allow_zone_violation: float = 0.0   # 1: the zone rules are waived (a deliberately bad profile; params.py)
    d_lock_law_end: float = 0.0   # > 0: the lock law goes on in the hold down to this distance from q_lock (params.py)
    k_open_pos: float = 0.0     # final opening positioning gain [1/s]; 0: v_open_low / d_pos_open (params.py)
    limits: MachineLimits | None = None

    def __post_init__(self):
        if self.limits is None:
            object.__setattr__(self, 'limits', MachineLimits.load())
        for f in fields(self):
            if f.name == 'limits':
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ProfileError(f.name, f'must be a finite number, got {value!r}')
            object.__setattr__(self, f.name, float(value))
        self._check_signs()
        self._check_zones()
        self._check_speeds()
        self._check_distances()

    # ---- validation (each raises ProfileError naming the parameter) ----
    def _check_signs(self):
        for name in _TIMES:
            if getattr(self, name) <= 0.0:
                raise ProfileError(name, f'time must be > 0 s, got {getattr(self, name)}')
        for name in _SPEEDS + _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ProfileError(name, f'must be > 0, got {getattr(self, name)}')
        for name in _NONNEGATIVE:
            if getattr(self, name) < 0.0:
                raise ProfileError(name, f'must be >= 0, got {getattr(self, name)}')

    def _check_zones(self):
        lim = self.limits
        if self.q_open > lim.stroke_m:
            raise ProfileError('q_open', f'{self.q_open} m is beyond the cylinder stroke {lim.stroke_m} m')
        if not self.q_dec1 < self.q_open:
            raise ProfileError('q_dec1', f'{self.q_dec1} m must be below the open position q_open = {self.q_open} m')
        if self.allow_zone_violation <= 0.5:       # the zone rules (with _check_zone_rules)
            if self.q_dec1 <= lim.x_mp_m:
                raise ProfileError('q_dec1', f'deceleration point {self.q_dec1} m lies inside the mold protection zone '
                                             f'it must protect (starts at {lim.x_mp_m} m)')
            if self.q_dec2 <= lim.x_dk_m:
                raise ProfileError('q_dec2', f'deceleration point {self.q_dec2} m lies at/after the die-kiss position '
                                             f'{lim.x_dk_m} m it must protect')
        if self.q_dec2 >= self.q_dec1:
            raise ProfileError('q_dec2', f'{self.q_dec2} m must be below q_dec1 = {self.q_dec1} m (closing order)')
        if self.q_diff_off < lim.x_mp_m:
            raise ProfileError('q_diff_off', f'{self.q_diff_off} m: the differential circuit must be off before the '
                                             f'mold protection zone ({lim.x_mp_m} m, section 2.5.3)')
        trigger_m = self.q_contact + self.clamp_margin
        if trigger_m >= lim.x_dk_m:
            raise ProfileError('q_contact', f'clamping trigger q_contact + clamp_margin = {trigger_m:.4f} m must be '
                                            f'below the die-kiss position {lim.x_dk_m} m')
        if self.q_contact <= self.q_lock + self.d_pos_lock:
            raise ProfileError('q_contact', f'{self.q_contact} m must be above q_lock + d_pos_lock = '
                                            f'{self.q_lock + self.d_pos_lock} m')
        if self.d_lock_law_end >= self.d_pos_lock:
            raise ProfileError('d_lock_law_end', f'{self.d_lock_law_end} m must be below d_pos_lock = {self.d_pos_lock} m '
                                                 f'(the lock law goes on in the hold from d_pos_lock down to it)')
        if self.pos_tolerance >= self.d_pos_open:
            raise ProfileError('pos_tolerance', f'{self.pos_tolerance} m must be below d_pos_open = {self.d_pos_open} m')
        if not self.q_open_dec < self.q_open - self.d_pos_open:
            raise ProfileError('q_open_dec', f'{self.q_open_dec} m: the opening deceleration must start before '
                                             f'q_open - d_pos_open = {self.q_open - self.d_pos_open} m')

    def _check_speeds(self):
        lim = self.limits
        if self.v_fast > lim.max_speed_differential_mps:
            raise ProfileError('v_fast', f'{self.v_fast} m/s exceeds what the pump flow allows with the differential '
                                         f'circuit, {lim.max_speed_differential_mps:.4f} m/s')
        if self.v_mp > lim.v_mp_limit_mps:
            raise ProfileError('v_mp', f'{self.v_mp} m/s exceeds the mold protection limit {lim.v_mp_limit_mps} m/s')
        if self.v_mp > lim.max_speed_closing_mps:
            raise ProfileError('v_mp', f'{self.v_mp} m/s exceeds what the pump flow allows without the differential '
                                       f'circuit, {lim.max_speed_closing_mps:.4f} m/s')
        if self.v_mp >= self.v_fast:
            raise ProfileError('v_mp', f'{self.v_mp} m/s must be below v_fast = {self.v_fast} m/s')
        if self.v_dk > lim.v_dk_limit_mps:
            raise ProfileError('v_dk', f'{self.v_dk} m/s exceeds the die-kiss limit {lim.v_dk_limit_mps} m/s')
        if self.v_dk >= self.v_mp:
            raise ProfileError('v_dk', f'{self.v_dk} m/s must be below v_mp = {self.v_mp} m/s')
        if self.v_clamp > lim.max_speed_closing_mps:
            raise ProfileError('v_clamp', f'{self.v_clamp} m/s exceeds what the pump flow allows without the '
                                          f'differential circuit, {lim.max_speed_closing_mps:.4f} m/s')
        for name in ('v_ease1', 'v_open', 'v_open_low'):
            if getattr(self, name) > lim.max_speed_opening_mps:
                raise ProfileError(name, f'{getattr(self, name)} m/s exceeds what the pump flow allows when opening '
                                         f'(into A_B), {lim.max_speed_opening_mps:.4f} m/s')
        if self.v_ease0 > self.v_ease1:
            raise ProfileError('v_ease0', f'{self.v_ease0} m/s must not exceed v_ease1 = {self.v_ease1} m/s')
        if self.v_open_low >= self.v_open:
            raise ProfileError('v_open_low', f'{self.v_open_low} m/s must be below v_open = {self.v_open} m/s')

    def _check_distances(self):
        """Each ramp covers |v0 + v1| / 2 * T (true for the cycloid and the linear ramp alike)."""
        lim = self.limits
        checks = (
            ('t_acc', self.v_fast / 2.0 * self.t_acc, self.q_open - self.q_dec1,
             f'the acceleration to v_fast must end before q_dec1 = {self.q_dec1} m'),
            ('t_dec2', (self.v_mp + self.v_dk) / 2.0 * self.t_dec2,
             self.q_dec2 - (self.q_contact + self.clamp_margin),
             f'the deceleration to v_dk starting at q_dec2 = {self.q_dec2} m must end before the clamping trigger '
             f'q_contact + clamp_margin = {self.q_contact + self.clamp_margin:.4f} m'),
            ('t_clamp_acc', (self.v_dk + self.v_clamp) / 2.0 * self.t_clamp_acc,
             self.q_contact + self.clamp_margin - (self.q_lock + self.d_pos_lock),
             'the clamping acceleration must end before the lock band q_lock + d_pos_lock'),
            ('t_ease', (self.v_ease0 + self.v_ease1) / 2.0 * self.t_ease,
             self.q_contact + self.release_margin - self.q_lock,
             'the easing ramp must end before the release position q_contact + release_margin'),
            ('t_acc_open', (self.v_ease1 + self.v_open) / 2.0 * self.t_acc_open,
             self.q_open_dec - (self.q_contact + self.release_margin),
             f'the opening acceleration must end before q_open_dec = {self.q_open_dec} m'),
        )
        for name, needed_m, available_m, what in checks:
            if needed_m > available_m:
                raise ProfileError(name, f'{what}: the ramp needs {needed_m:.4f} m, only {available_m:.4f} m available')
        if self.allow_zone_violation <= 0.5:
            self._check_zone_rules()

    def _reference_speed_at_zone(self, interrupt: bool, zone_m: float | None = None, dt_s: float = 1e-3) -> float:
        """|v_ref| at the zone start ``zone_m`` (default the mold protection zone's) when the reference is
        followed ideally from q_dec1 at v_fast (q' = -v_ref(t), 1 ms steps); ``interrupt``: q_dec2 starts the
        ramp to v_dk from the current value, as the generator does."""
        lim = self.limits
        zone_m = lim.x_mp_m if zone_m is None else zone_m
        dec1 = TimeRamp(0.0, self.t_dec1, self.v_fast, self.v_mp)
        ramp, q_m, t_s, v = dec1, self.q_dec1, 0.0, self.v_fast
        while q_m > zone_m:
            if interrupt and ramp is dec1 and q_m <= self.q_dec2:
                ramp = TimeRamp(t_s, self.t_dec2, v, self.v_dk)
            v = ramp.at(t_s)[0]
            if ramp is not dec1 and self.dec1_overlap > 0.5:   # unfinished dec1 keeps pulling down
                v = min(v, dec1.at(t_s)[0])
            q_m -= v * dt_s
            t_s += dt_s
        return v

    def _check_zone_rules(self):
        """One rule for both zones: each deceleration point lies before the zone it protects (_check_zones), and
        the reference must be down to the zone's limit speed when the zone starts (the ramp to v_mp or v_dk may
        still be finishing there, between the target speed and the limit): the zone limits are speed limits from
        the zone's start (section 2.2.2; the supervisor judges the crosshead against the same limits). Mold
        protection: the ramp to v_mp alone, and with q_dec2 interrupting an unfinished dec1 ramp (the generator
        then ramps from the current value to v_dk, as the stock controller does). Die-kiss: the ramp to v_dk
        (until 2026-12-22 the rule was that it ENDS before x_dk, stricter than the zone's speed limit and than
        the mold protection rule; it kept the tuned die-kiss margin at 24 mm against the thesis's 20,
        reports/thesis). The ramps' fitting before the clamping trigger is checked with the distances."""
        lim = self.limits
        v = self._reference_speed_at_zone(interrupt=False)
        if v > lim.v_mp_limit_mps + 1e-9:
            raise ProfileError('t_dec1', f'the deceleration to v_mp starting at q_dec1 = {self.q_dec1} m leaves the '
                                         f'reference at {v:.4f} m/s > the limit {lim.v_mp_limit_mps} m/s at the mold '
                                         f'protection zone ({lim.x_mp_m} m)')
        if self.q_dec2 > lim.x_mp_m:
            v = self._reference_speed_at_zone(interrupt=True)
            if v > lim.v_mp_limit_mps + 1e-9:
                raise ProfileError('q_dec2', f'{self.q_dec2} m interrupts the deceleration to v_mp so early that the '
                                             f'reference is still {v:.4f} m/s > the limit {lim.v_mp_limit_mps} m/s at '
                                             f'the mold protection zone ({lim.x_mp_m} m)')
        v = self._reference_speed_at_zone(interrupt=True, zone_m=lim.x_dk_m)
        if v > lim.v_dk_limit_mps + 1e-9:
            raise ProfileError('t_dec2', f'the deceleration to v_dk starting at q_dec2 = {self.q_dec2} m leaves the '
                                         f'reference at {v:.4f} m/s > the limit {lim.v_dk_limit_mps} m/s at the die-kiss '
                                         f'zone ({lim.x_dk_m} m)')

    # ---- construction helpers ----
    @classmethod
    def from_values(cls, values: Mapping[str, float], limits: MachineLimits | None = None) -> 'ProfileParams':
        """From a name -> value mapping (e.g. ``params.profile_values(params.validate(...))``)."""
        known = {f.name for f in fields(cls)} - {'limits'}
        for key in values:
            if key not in known:
                raise ProfileError(key, 'unknown profile parameter')
        return cls(**dict(values), limits=limits)

    def with_decel_points(self, q_dec1: float | None = None, q_dec2: float | None = None,
                          q_open_dec: float | None = None) -> 'ProfileParams':
        """A copy with moved deceleration points (cycle-to-cycle tuning); re-validated."""
        changes = {k: v for k, v in (('q_dec1', q_dec1), ('q_dec2', q_dec2), ('q_open_dec', q_open_dec))
                   if v is not None}
        return replace(self, **changes)

    @property
    def decel_points_m(self) -> dict[str, float]:
        """The tunable deceleration points."""
        return {'q_dec1': self.q_dec1, 'q_dec2': self.q_dec2, 'q_open_dec': self.q_open_dec}

    def as_dict(self) -> dict[str, float]:
        """Every profile parameter (without the limits)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != 'limits'}


# --------------------------------------------------------------------------------------------
# ramp shapes
# --------------------------------------------------------------------------------------------
def cycloid(x: float) -> tuple[float, float]:
    """Modified-sine shape s(x) = x - sin(2 pi x)/(2 pi) and ds/dx = 1 - cos(2 pi x), x clipped to [0, 1]."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    w = 2.0 * math.pi * x
    return x - math.sin(w) / (2.0 * math.pi), 1.0 - math.cos(w)


@dataclass(frozen=True)
class TimeRamp:
    """Velocity ramp in time from v0 (at t0_s) to v1 over duration_s; holds v1 afterwards."""

    t0_s: float
    duration_s: float
    v0_mps: float
    v1_mps: float
    shape: str = 'cycloid'   # 'cycloid' | 'linear'

    def at(self, t_s: float) -> tuple[float, float]:
        """(v, a) at t_s; a is the exact time derivative of v."""
        x = (t_s - self.t0_s) / self.duration_s
        dv = self.v1_mps - self.v0_mps
        if self.shape == 'linear':
            if x >= 1.0:
                return self.v1_mps, 0.0
            if x <= 0.0:
                return self.v0_mps, 0.0
            return self.v0_mps + dv * x, dv / self.duration_s
        s, ds_dx = cycloid(x)
        return self.v0_mps + dv * s, dv / self.duration_s * ds_dx

    def finished(self, t_s: float) -> bool:
        return t_s - self.t0_s >= self.duration_s - _TIME_EPS_S


@dataclass(frozen=True)
class PositionSCurve:
    """Velocity as a cycloidal S-curve in position: v0 at q0_m, v1 at q0_m + length_m (either direction)."""

    q0_m: float
    length_m: float     # signed: > 0 when q grows along the curve
    v0_mps: float
    v1_mps: float

    def at(self, q_m: float) -> tuple[float, float]:
        """(v, a): a = dv/dq * dq/dt with dq/dt taken as the reference velocity itself."""
        s, ds_dx = cycloid((q_m - self.q0_m) / self.length_m)
        dv = self.v1_mps - self.v0_mps
        v = self.v0_mps + dv * s
        return v, dv * ds_dx / self.length_m * v


# --------------------------------------------------------------------------------------------
# generator
# --------------------------------------------------------------------------------------------
@dataclass(slots=True)
class Reference:
    """One reference sample R_k (a value: made once per tick, never changed; slots rather than frozen, which
    costs more per construction on the 1 kHz path)."""

    v_ref_mps: float
    a_ref_mps2: float
    phase: str
    differential_on: bool
    target_position_m: float | None   # set while the controller's PI position loop is to position
    done: bool
    segment: str = ''                 # finer label (acc, fast, dec1, mp, dec2, dk, clamp_acc, lock, ...)

    @property
    def phase_code(self) -> int:
        return phase_code(self.phase)


class ProfileGenerator:
    """Zoned, position-triggered velocity reference (see the module docstring for the zones).

    ``step(t_s, measured_position_m, die_kiss_contact=None)``: ``t_s`` is the tick time t_k and
    ``measured_position_m`` the measurement the caller has at tick k (M_{k-1}). ``die_kiss_contact``
    (optional) starts clamping when True, in addition to the position trigger.
    """

    def __init__(self, params: ProfileParams, scenario: str = 'cycle'):
        if not isinstance(params, ProfileParams):
            raise ReferenceError(f'params must be a ProfileParams, got {type(params).__name__}')
        if scenario not in SCENARIOS:
            raise ScenarioError(f'unknown scenario {scenario!r}; known: {", ".join(SCENARIOS)}')
        self.params = params
        self.scenario = scenario
        self.reset()

    def reset(self) -> None:
        """Back to the start of the scenario (the next step() starts the movement)."""
        self._started = False
        self._phase = 'idle'
        self._segment = ''
        self._ramp: TimeRamp | None = None
        self._pending_dec1: TimeRamp | None = None
        self._curve: PositionSCurve | None = None
        self._differential_on = False
        self._target_m: float | None = None
        self._t_phase_s = 0.0       # start of hold / settle timers
        self._t_last_s = -math.inf
        self._hold_request_s = math.inf   # earliest tick time at which the controller asked for the hold
        self._lock_law = False      # d_lock_law_end: the lock law still acts in the hold

    def request_hold(self, t_s: float) -> None:
        """The controller switched to hold at tick time ``t_s`` (its command telegram's hold_request): while
        clamping, the next step enters hold, the hold time counted from ``t_s``; ignored in any other phase."""
        if self._phase == 'clamping':
            self._hold_request_s = min(self._hold_request_s, float(t_s))

    @property
    def phase(self) -> str:
        return self._phase

    # ---- transitions ----
    def _start(self, t_s: float) -> None:
        p = self.params
        self._started = True
        if self.scenario == 'opening':
            self._enter_easing(t_s)
        else:
            self._phase, self._segment = 'closing', 'acc'
            self._differential_on = True
            self._ramp = TimeRamp(t_s, p.t_acc, 0.0, -p.v_fast)

    def _ramp_value(self, t_s: float) -> float:
        return self._ramp.at(t_s)[0] if self._ramp is not None else 0.0

    def _enter_easing(self, t_s: float) -> None:
        p = self.params
        self._phase, self._segment, self._target_m = 'easing', 'ease', None
        self._ramp = TimeRamp(t_s, p.t_ease, p.v_ease0, p.v_ease1, shape='linear')

    def _enter_done(self) -> None:
        self._phase, self._segment, self._ramp, self._curve = 'done', 'done', None, None

    def _transitions(self, t_s: float, q_m: float, contact: bool) -> None:
        """Apply every trigger of the current measurement (several may fire in one tick)."""
        p = self.params
        if self._phase == 'closing':
            if self._segment in ('acc', 'fast') and q_m <= p.q_dec1:
                self._ramp = TimeRamp(t_s, p.t_dec1, self._ramp_value(t_s), -p.v_mp)
                self._segment = 'dec1'
            if self._segment in ('acc', 'fast', 'dec1', 'mp') and q_m <= p.q_dec2:
                # an unfinished dec1 ramp keeps acting: the reference is the slower of both ramps
                # (dec2 restarts from the current value with zero slope; alone it would stall the
                # deceleration just before the mold protection zone)
                self._pending_dec1 = self._ramp if self._segment == 'dec1' and p.dec1_overlap > 0.5 else None
                self._ramp = TimeRamp(t_s, p.t_dec2, self._ramp_value(t_s), -p.v_dk)
                self._segment = 'dec2'
                self._differential_on = False   # stock: off when the deceleration to v_dk starts
            if q_m <= p.q_diff_off:
                self._differential_on = False
            if contact or q_m <= p.q_contact + p.clamp_margin:
                self._phase, self._segment = 'clamping', 'clamp_acc'
                self._differential_on = False
                self._ramp = TimeRamp(t_s, p.t_clamp_acc, self._ramp_value(t_s), -p.v_clamp)
        if self._phase == 'clamping':
            requested = self._hold_request_s <= t_s + _TIME_EPS_S
            distance_m = 0.0 if p.hold_by_controller > 0.5 else p.d_pos_lock
            if requested or q_m - p.q_lock <= distance_m:
                self._phase, self._segment, self._ramp = 'hold', 'hold', None
                self._target_m, self._t_phase_s = p.q_lock, min(t_s, self._hold_request_s)
                self._lock_law = p.d_lock_law_end > 0.0
        if self._phase != 'clamping':
            self._hold_request_s = math.inf
        if self._phase == 'hold':
            hold_s = p.t_settle if self.scenario == 'closing' else p.t_hold
            if t_s - self._t_phase_s >= hold_s - _TIME_EPS_S:
                if self.scenario == 'closing':
                    self._enter_done()
                else:
                    self._enter_easing(t_s)
        if self._phase == 'easing' and q_m >= p.q_contact + p.release_margin:
            self._phase, self._segment = 'opening', 'acc'
            self._ramp = TimeRamp(t_s, p.t_acc_open, self._ramp_value(t_s), p.v_open)
        if self._phase == 'opening':
            if self._segment in ('acc', 'fast') and q_m >= p.q_open_dec:
                v_from = self._ramp_value(t_s)
                self._curve = PositionSCurve(p.q_open_dec, p.q_open - p.d_pos_open - p.q_open_dec,
                                             v_from, p.v_open_low)
                self._segment, self._ramp = 'dec', None
            if self._segment == 'dec' and q_m >= p.q_open - p.d_pos_open:
                self._segment, self._target_m = 'position', p.q_open
            if self._segment == 'position' and q_m >= p.q_open - p.pos_tolerance:
                self._segment, self._t_phase_s = 'settle', t_s
            if self._segment == 'settle' and t_s - self._t_phase_s >= p.t_settle - _TIME_EPS_S:
                self._enter_done()

    # ---- output of the current state ----
    def _output(self, t_s: float, q_m: float) -> tuple[float, float]:
        p = self.params
        seg = self._segment
        if self._phase == 'hold' and self._lock_law:
            # the lock law goes on in the hold (d_lock_law_end) until the measurement is within d_lock_law_end
            if q_m - p.q_lock > p.d_lock_law_end:
                v_lock = -p.k_lock * (q_m - p.q_lock)
                return v_lock, -p.k_lock * v_lock
            self._lock_law = False
        if self._phase in ('hold', 'done', 'idle') or seg == 'settle':
            return 0.0, 0.0
        if seg == 'dec':
            return self._curve.at(q_m)
        if seg == 'position':
            gain = p.k_open_pos if p.k_open_pos > 0.0 else p.v_open_low / p.d_pos_open
            v = min(p.v_open_low, gain * max(p.q_open - q_m, 0.0))
            return v, (-gain * v if v < p.v_open_low else 0.0)
        v, a = self._ramp.at(t_s)
        if seg == 'dec2' and self._pending_dec1 is not None:
            v1, a1 = self._pending_dec1.at(t_s)
            if v1 > v:                  # closing: v < 0, the slower ramp has the larger value
                v, a = v1, a1
            elif self._pending_dec1.finished(t_s):
                self._pending_dec1 = None
        if self._phase == 'clamping':
            v_lock = -p.k_lock * max(q_m - p.q_lock, 0.0)
            if v_lock > v:          # lock approach slower than the clamping ramp: it takes over
                self._segment = 'lock'
                return v_lock, -p.k_lock * v_lock
        if self._ramp.finished(t_s):
            self._segment = _AFTER_RAMP.get(seg, seg)
        return v, a

    def step(self, t_s: float, measured_position_m: float, die_kiss_contact: bool | None = None) -> Reference:
        """Reference at tick time ``t_s`` from the measured crosshead position (see class doc)."""
        t_s = float(t_s)
        q_m = float(measured_position_m)
        if not math.isfinite(t_s):
            raise ReferenceError(f't_s must be finite, got {t_s!r}')
        if not math.isfinite(q_m):
            raise ReferenceError(f'measured_position_m must be finite, got {q_m!r}')
        if t_s < self._t_last_s:
            raise ReferenceError(f't_s went backwards: {t_s} s after {self._t_last_s} s')
        self._t_last_s = t_s
        if not self._started:
            self._start(t_s)
        self._transitions(t_s, q_m, bool(die_kiss_contact))
        v, a = self._output(t_s, q_m)
        return Reference(v, a, self._phase, self._differential_on, self._target_m, self._phase == 'done',
                         self._segment)   # positional: v_ref_mps, a_ref_mps2, phase, differential_on, target_position_m, done, segment
