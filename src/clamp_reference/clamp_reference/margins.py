"""Safety-zone margins of a recorded closing movement (section 4.7.1 / 4.8, for the C2C tuner).

Margin of a zone = position where the crosshead speed came down to the zone's limit minus the
zone start (sign convention DESIGN.md: q decreasing while closing). A positive margin means the
lower speed was reached that far before the zone (thesis 4.8: "reached 120 mm too early"; the
tuned target is 30 / 20 mm); a negative margin means the crosshead entered the zone too fast.

"Reached" is the position from which on |v| stays <= the limit up to the zone start: for a
monotone deceleration this is where |v| first gets <= the limit; an overshoot back above the
limit before the zone moves the point later (safe side for the tuner). The crossing is
interpolated linearly between samples. Only the closing stroke is used: samples up to the first
minimum of the position.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import MarginError


@dataclass(frozen=True)
class ZoneMargin:
    """Result for one zone."""

    zone_start_m: float
    speed_limit_mps: float
    reached_position_m: float   # where |v| <= limit from then on (nan if never within the stroke)
    margin_m: float             # reached_position_m - zone_start_m (nan if never reached)
    speed_at_zone_mps: float    # |v| when the zone start is crossed (interpolated; nan if not crossed)
    max_speed_in_zone_mps: float   # highest |v| from the zone start to the next zone / end of the stroke
    violated: bool              # speed above the limit at the zone start


@dataclass(frozen=True)
class Margins:
    mold_protection: ZoneMargin
    die_kiss: ZoneMargin

    @property
    def margin_mp_m(self) -> float:
        return self.mold_protection.margin_m

    @property
    def margin_dk_m(self) -> float:
        return self.die_kiss.margin_m


def _as_array(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise MarginError(f'{name} must be a 1-D array, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise MarginError(f'{name} holds non-finite values')
    return a


def _crossing(q: np.ndarray, s: np.ndarray, i: int, level: float) -> float:
    """Position where s crosses ``level`` between samples i-1 and i (linear interpolation)."""
    if i == 0 or s[i - 1] == s[i]:
        return float(q[i])
    f = (s[i - 1] - level) / (s[i - 1] - s[i])
    return float(q[i - 1] + f * (q[i] - q[i - 1]))


def zone_margin(position_m: np.ndarray, speed_mps: np.ndarray, zone_start_m: float, speed_limit_mps: float,
                zone_end_m: float = -math.inf) -> ZoneMargin:
    """Margin of one zone on a closing stroke (q decreasing); ``speed_mps`` = |v|."""
    q, s = position_m, speed_mps
    inside = np.nonzero(q <= zone_start_m)[0]
    i_zone = int(inside[0]) if inside.size else len(q)        # first sample in the zone
    if i_zone < len(q):
        speed_at_zone = float(np.interp(zone_start_m, [q[i_zone], q[i_zone - 1]], [s[i_zone], s[i_zone - 1]])) \
            if i_zone > 0 else float(s[0])
        in_zone = (q <= zone_start_m) & (q > zone_end_m)
        in_zone[:i_zone] = False
        max_in_zone = float(s[in_zone].max()) if in_zone.any() else speed_at_zone
    else:
        speed_at_zone = max_in_zone = math.nan
    above_before = np.nonzero(s[:i_zone] > speed_limit_mps)[0]
    if above_before.size == 0:          # never faster than the limit before the zone: reached at the start
        reached = float(q[0])
    elif above_before[-1] + 1 < i_zone:   # came down before the zone and stayed down
        i = int(above_before[-1]) + 1
        reached = _crossing(q, s, i, speed_limit_mps)
    else:                                 # still too fast at the zone start: first sample down inside
        down = np.nonzero(s[i_zone:] <= speed_limit_mps)[0]
        reached = _crossing(q, s, i_zone + int(down[0]), speed_limit_mps) if down.size else math.nan
    margin = reached - zone_start_m if math.isfinite(reached) else math.nan
    violated = bool(math.isfinite(speed_at_zone) and speed_at_zone > speed_limit_mps) or \
        bool(math.isfinite(margin) and margin < 0.0) or not math.isfinite(margin)
    return ZoneMargin(zone_start_m=zone_start_m, speed_limit_mps=speed_limit_mps, reached_position_m=reached,
                      margin_m=margin, speed_at_zone_mps=speed_at_zone, max_speed_in_zone_mps=max_in_zone,
                      violated=violated)


def _recorded_run(t_s, position_m, velocity_mps):
    """The (t, q, v) arrays of a recorded run, checked: equal lengths, at least two samples."""
    t = _as_array('t_s', t_s)
    q = _as_array('position_m', position_m)
    v = _as_array('velocity_mps', velocity_mps)
    if not (len(t) == len(q) == len(v)):
        raise MarginError(f't_s, position_m, velocity_mps must have equal lengths, got {len(t)}, {len(q)}, {len(v)}')
    if len(t) < 2:
        raise MarginError('a recorded run needs at least 2 samples')
    return t, q, v


def closing_margins(t_s, position_m, velocity_mps, x_mp_m: float = 0.41, v_mp_limit_mps: float = 0.68,
                    x_dk_m: float = 0.27, v_dk_limit_mps: float = 0.24) -> Margins:
    """Margins of the mold-protection and die-kiss zones from a recorded run (true q and v arrays).

    ``t_s`` must be increasing (it orders the samples); pass the zone data of the machine spec
    (``MachineLimits``: x_mp_m, v_mp_limit_mps, x_dk_m, v_dk_limit_mps) for other machines.
    """
    t, q, v = _recorded_run(t_s, position_m, velocity_mps)
    if np.any(np.diff(t) <= 0.0):
        raise MarginError('t_s must be strictly increasing')
    if not x_dk_m < x_mp_m:
        raise MarginError(f'x_dk_m ({x_dk_m}) must be below x_mp_m ({x_mp_m})')
    end = int(np.argmin(q)) + 1          # closing stroke: up to the first minimum of the position
    q, s = q[:end], np.abs(v[:end])
    return Margins(mold_protection=zone_margin(q, s, x_mp_m, v_mp_limit_mps, zone_end_m=x_dk_m),
                   die_kiss=zone_margin(q, s, x_dk_m, v_dk_limit_mps))


def opening_margin(t_s, position_m, velocity_mps, zone_start_m: float, speed_limit_mps: float) -> ZoneMargin:
    """Margin of the opening movement (q increasing): the crosshead must be down to ``speed_limit_mps``
    before the final positioning starts at ``zone_start_m`` (q_open - d_pos_open). Mirror image of
    :func:`zone_margin` (q -> -q): margin = zone_start_m - position where |v| <= limit from then on;
    positive = the low speed was reached that far before the final positioning (thesis 4.8.2: "the
    lower velocity is reached 145 mm too early"). Only the opening stroke: samples up to the first
    maximum of the position."""
    t, q, v = _recorded_run(t_s, position_m, velocity_mps)
    end = int(np.argmax(q)) + 1
    m = zone_margin(-q[:end], np.abs(v[:end]), -zone_start_m, speed_limit_mps)
    return ZoneMargin(zone_start_m=zone_start_m, speed_limit_mps=speed_limit_mps,
                      reached_position_m=-m.reached_position_m, margin_m=m.margin_m,
                      speed_at_zone_mps=m.speed_at_zone_mps, max_speed_in_zone_mps=m.max_speed_in_zone_mps,
                      violated=m.violated)


# ----------------------------------------------------------------------------- the tuning definition
ZONES = ('mold_protection', 'die_kiss', 'opening')


@dataclass(frozen=True)
class MarginDefinition:
    """THE margin a tuning steers and a tuned setting is judged on (one definition, named variants).

    Every variant measures a zone's margin the same way: :func:`zone_margin` on the TRUE crosshead position
    and speed (the signals the limit violations are judged on) -- closing zones (mold protection 0.68 m/s
    before 0.41 m, die-kiss 0.24 m/s before 0.27 m: the machine spec's ``profile`` block) with
    :func:`closing_margins`, the opening with :func:`opening_margin`, the zone start q_open - d_pos_open
    and the limit speed ``opening_limit_factor`` v_open_low. The variants differ in the targets and in the
    runs the margin is taken over:

    * ``thesis``: section 4.8 -- 30 / 20 mm closing ("changed to respectively 30 mm and 20 mm"), 45 mm
      opening (4.8.2: "still reached 45 mm too early ... for extra safety"), the margin of the cycle run
      alone (the thesis tuned single simulation runs).
    * ``project``: the same closing targets (the machine spec's ``safety_margins_m``), 20 mm opening, the
      ROBUST margin: the worst of the cycle and of the runs at the corners of the tuner's variation band
      (clamp_harness.tune.RobustBand) at the same points, so every plant inside the band keeps ~ the target.

    ``tolerance_m``: the tuner stops within it of the targets; a tuned setting whose margin reached is
    below target - tolerance is not deployable (:meth:`shortfalls`).
    """

    name: str
    targets_m: tuple          # ((zone, metres), ...) over ZONES
    opening_limit_factor: float = 1.5
    robust: bool = True
    tolerance_m: float = 0.002
    source: str = ''

    def __post_init__(self):
        targets = dict(self.targets_m)
        if set(targets) != set(ZONES):
            raise MarginError(f'margin definition {self.name!r}: targets for {", ".join(ZONES)} needed, '
                              f'got {", ".join(targets)}')
        for zone, value in targets.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise MarginError(f'margin definition {self.name!r}: target {zone} must be > 0 m, got {value!r}')
        if not self.opening_limit_factor >= 1.0:
            raise MarginError(f'margin definition {self.name!r}: opening_limit_factor must be >= 1, '
                              f'got {self.opening_limit_factor!r}')
        if not self.tolerance_m >= 0.0:
            raise MarginError(f'margin definition {self.name!r}: tolerance_m must be >= 0, got {self.tolerance_m!r}')

    def target(self, zone: str) -> float:
        return float(dict(self.targets_m)[zone])

    def opening_limit_mps(self, v_open_low_mps: float) -> float:
        """The opening's limit speed: the crosshead must be down to it before the final positioning."""
        return self.opening_limit_factor * v_open_low_mps

    def with_targets(self, **targets_m: float) -> 'MarginDefinition':
        """The same definition with some targets changed (name kept: it says how margins are measured)."""
        unknown = set(targets_m) - set(ZONES)
        if unknown:
            raise MarginError(f'margin definition: unknown zone(s) {", ".join(sorted(unknown))}; zones are '
                              f'{", ".join(ZONES)}')
        merged = {**dict(self.targets_m), **targets_m}
        return MarginDefinition(self.name, tuple((z, float(merged[z])) for z in ZONES), self.opening_limit_factor,
                                self.robust, self.tolerance_m, self.source)

    def shortfalls(self, margins_m: dict, targets_m: dict | None = None) -> dict:
        """{zone: margin} of every zone in ``margins_m`` whose margin is below its target less the tolerance
        (or not finite); ``targets_m`` (default this definition's) for targets recorded elsewhere."""
        targets = dict(self.targets_m) if targets_m is None else dict(targets_m)
        out = {}
        for zone, m in margins_m.items():
            if zone not in targets:
                continue
            if not (isinstance(m, (int, float)) and math.isfinite(m)) or m < float(targets[zone]) - self.tolerance_m:
                out[zone] = m
        return out


MARGIN_DEFINITIONS = {
    'thesis': MarginDefinition('thesis', (('mold_protection', 0.030), ('die_kiss', 0.020), ('opening', 0.045)),
                               robust=False, source='thesis section 4.8.1 (30 / 20 mm), 4.8.2 (45 mm)'),
    'project': MarginDefinition('project', (('mold_protection', 0.030), ('die_kiss', 0.020), ('opening', 0.020)),
                                robust=True, source='machine spec profile.safety_margins_m (30 / 20 mm); opening '
                                                    '20 mm; worst of the cycle and the variation band corners'),
}


def margin_definition(name: str) -> MarginDefinition:
    """The named variant (``thesis`` | ``project``)."""
    try:
        return MARGIN_DEFINITIONS[name]
    except KeyError:
        raise MarginError(f'margin definition {name!r}: choose one of {", ".join(MARGIN_DEFINITIONS)}') from None
