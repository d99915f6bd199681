"""Cycle-to-cycle (C2C) tuning of the deceleration points (thesis section 4.7.1), automatic.

The thesis's engineer starts from a safe deceleration point, looks where the lower speed was reached
and moves the point so that next cycle it is reached a little later, "until the specified velocity
is reached within a safe margin before the configured start of a safety zone". Here:

* points and margins (sign convention DESIGN.md; margins clamp_reference.margins, from the TRUE
  plant q, v -- the same signals the limit violations are judged on):
    closing ``q_dec1`` -> mold-protection margin (0.68 m/s reached before 0.41 m), target 30 mm;
    closing ``q_dec2`` -> die-kiss margin (0.24 m/s reached before 0.27 m), target 20 mm;
    opening ``q_open_dec`` -> opening margin: |v| <= ``open_limit_mps`` (default 1.5 v_open_low)
    reached before the final positioning starts at q_open - d_pos_open, target 20 mm (the thesis
    names no opening limit speed: "the lower velocity is reached 145 mm too early", tuned to 45 mm;
    1.5 v_open_low lies on the steep part of the S-curve: at 1.25 v_open_low the crossing scattered
    +-3 mm from cycle to cycle under +-5 % friction, at 1.5 v_open_low +-0.3 mm).
* "later" = towards the zone: q_dec1/q_dec2 down, q_open_dec up. Local model per point from the
  last two cycles: margin(d) = m_last - s d, d = displacement towards the zone, s > 0 the margin
  lost per metre (prior ``StepRule.prior_slope`` until two distinct points exist; clamped to
  [min_slope, max_slope] against noise). Step d = (m_last - target) / s, at most ``max_step_m``.
* several points (closing: q_dec1, q_dec2; cycle: + q_open_dec) take one coupled step (``CoupledLP``): a linear
  programme in a per-point trust region on a Broyden-learned dm/dd (``lp_step``: as late as possible in time subject
  to every predicted margin >= its target and every pessimistic one >= the guard), each step judged against its
  prediction on the band corners before it runs and on the cycle after (jumps backed off; docs/tuning.md). The
  scalar rule below is the single point's (opening).
* never unsafe (``is_step_safe``): a step is taken only if the PESSIMISTIC prediction
  m_last - s (1 + slope_uncertainty) d - k_sigma sigma stays >= ``guard_m`` (sigma: the cycle-to-cycle
  scatter of the margin, at least ``sigma_floor_m``); else the step is shortened to the largest safe
  one or refused. A measured margin below the guard moves the point back (earlier).
* a moved profile is re-validated (ProfileParams: zones, ramp distances); a step the profile
  refuses is halved until it is accepted. A profile with the zone rules waived (reference parameter
  ``allow_zone_violation``) is refused.
* stop when every margin is within ``tol_m`` (2 mm) of its target: the last cycle's margin, or when
  the point has not moved, the mean over the cycles at that point (cycle-to-cycle scatter).
* robust by construction (``RobustBand``): every candidate point is first run on the digital twin
  at the corners of the variation band the tuned points must survive (default the Monte-Carlo
  band: friction +-10 %, LSP+mold mass +-5 %, supply/gain +-2 %); a candidate whose corner runs
  violate a limit or leave a margin below ``guard_m`` is shortened (halved) or refused before the
  machine ever runs it. The tuned quantity is the ROBUST margin, min(measured margin of the cycle,
  margins of the corner runs at the same points): the tuner steers the worst case of the band to
  the target, so every plant inside the band keeps at least ~target (the margin is monotone in
  friction, mass and gain over the band; the Monte-Carlo run checks that).
* cycle-to-cycle variation (``CycleVariation``): per cycle seeded +-5 % friction (plant
  friction_scale), +-2 % supply/gain (gain_scale), Gaussian position-sensor noise (io_rack
  position_noise_m, own seed per cycle).
"""
from __future__ import annotations

import copy
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from clamp_reference.margins import MARGIN_DEFINITIONS, MarginDefinition, opening_margin
from clamp_reference.params import profile_values
from clamp_reference.profile import ProfileParams

from .errors import ConfigError
from .loop import run_in_process
from .scenarios import RunOptions, node_values, resolved_options
from .summary import run_summary, run_trace

#: point -> (margin key, sign of dq for "later" (towards the zone))
POINTS = {'q_dec1': ('mold_protection', -1.0), 'q_dec2': ('die_kiss', -1.0), 'q_open_dec': ('opening', +1.0)}
#: the margin definition every tuning uses unless told (clamp_reference.margins: one definition, named variants)
PROJECT_MARGINS = MARGIN_DEFINITIONS['project']
OPEN_LIMIT_FACTOR = PROJECT_MARGINS.opening_limit_factor
SCENARIO_POINTS = {'closing': ('q_dec1', 'q_dec2'), 'opening': ('q_open_dec',),
                   'cycle': ('q_dec1', 'q_dec2', 'q_open_dec')}


def stderr_printer(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class TuneError(ConfigError):
    """Bad tuner input (the message names the argument)."""


# ------------------------------------------------------------------------------------------ rule
@dataclass(frozen=True)
class StepRule:
    """The C2C step rule (see the module docstring)."""

    max_step_m: float = 0.06
    prior_slope: float = 1.5          # margin lost per metre of "later" before it is measured (pessimistic)
    min_slope: float = 0.2
    max_slope: float = 4.0
    slope_uncertainty: float = 0.5    # pessimistic slope = s (1 + value)
    k_sigma: float = 2.0
    sigma_floor_m: float = 0.0015
    guard_m: float = 0.006            # the pessimistic predicted margin must stay >= this
    min_distinct_m: float = 0.001     # two points closer than this give no slope

    def __post_init__(self):
        for name in ('max_step_m', 'prior_slope', 'min_slope', 'max_slope', 'sigma_floor_m'):
            if not getattr(self, name) > 0.0:
                raise TuneError(f'StepRule.{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('slope_uncertainty', 'k_sigma', 'guard_m', 'min_distinct_m'):
            if not getattr(self, name) >= 0.0:
                raise TuneError(f'StepRule.{name} must be >= 0, got {getattr(self, name)!r}')
        if self.min_slope > self.max_slope:
            raise TuneError(f'StepRule.min_slope {self.min_slope} must not exceed max_slope {self.max_slope}')


@dataclass(frozen=True)
class Model:
    """Local linear model of one point: margin(d) = margin_m - slope d (d: metres towards the zone)."""

    margin_m: float
    slope: float
    sigma_m: float
    measured_slope: bool


def local_model(history: list[tuple[float, float]], later_sign: float, rule: StepRule) -> Model:
    """Model from the history [(point_m, margin_m), ...] of one point (last entry = last cycle)."""
    if not history:
        raise TuneError('history must hold at least one cycle')
    q_last, m_last = history[-1]
    slope, measured = rule.prior_slope, False
    for q_prev, m_prev in reversed(history[:-1]):          # the latest cycle with a distinct point
        dd = later_sign * (q_last - q_prev)
        if abs(dd) >= rule.min_distinct_m:
            s = -(m_last - m_prev) / dd
            slope, measured = (min(max(s, rule.min_slope), rule.max_slope) if s > 0 else rule.prior_slope), s > 0
            break
    # scatter: repeated points (same q) or residuals of the model over the last cycles
    res = [m - (m_last - slope * later_sign * (q - q_last)) for q, m in history[-4:-1]]
    sigma = max(rule.sigma_floor_m, float(np.std(res + [0.0])) if len(res) >= 2 else 0.0)
    return Model(margin_m=m_last, slope=slope, sigma_m=sigma, measured_slope=measured)


def pessimistic_margin(model: Model, d_m: float, rule: StepRule) -> float:
    """Lower bound of the next margin after moving d_m towards the zone (d_m < 0: away)."""
    s = model.slope * (1.0 + rule.slope_uncertainty) if d_m > 0 else model.slope / (1.0 + rule.slope_uncertainty)
    return model.margin_m - s * d_m - rule.k_sigma * model.sigma_m


def is_step_safe(model: Model, d_m: float, rule: StepRule) -> bool:
    """The step rule: a move towards the zone is allowed only if its pessimistic margin stays >= guard."""
    if d_m <= 0.0:
        return True            # moving away from the zone (earlier) only adds margin
    return pessimistic_margin(model, d_m, rule) >= rule.guard_m


@dataclass(frozen=True)
class Proposal:
    d_m: float                 # signed displacement towards the zone
    wanted_d_m: float          # before the safety/step limits
    limited_by: str            # '' | 'max_step' | 'safety' | 'refused' | 'back_off'
    predicted_margin_m: float  # nominal


def propose(model: Model, target_m: float, rule: StepRule) -> Proposal:
    """The step for one point (displacement towards the zone; never predicted unsafe)."""
    wanted = (model.margin_m - target_m) / model.slope
    d, why = wanted, ''
    if abs(d) > rule.max_step_m:
        d, why = math.copysign(rule.max_step_m, d), 'max_step'
    if model.margin_m < rule.guard_m:
        why = 'back_off'       # measured below the guard: back away (d < 0 since target > guard)
    elif d > 0.0 and not is_step_safe(model, d, rule):
        s_pess = model.slope * (1.0 + rule.slope_uncertainty)
        d_max = (model.margin_m - rule.k_sigma * model.sigma_m - rule.guard_m) / s_pess
        d, why = (d_max, 'safety') if d_max > 0.0 else (0.0, 'refused')
    return Proposal(d_m=d, wanted_d_m=wanted, limited_by=why, predicted_margin_m=model.margin_m - model.slope * d)


# ------------------------------------------------------------------------------------- variation
@dataclass(frozen=True)
class CycleVariation:
    """Seeded per-cycle variation: uniform +-friction/gain/mass fractions, Gaussian position noise."""

    friction_fraction: float = 0.05
    gain_fraction: float = 0.02
    mass_fraction: float = 0.0
    position_noise_m: float = 1e-4

    def draw(self, rng: np.random.Generator) -> dict:
        """Overrides {node: {param: value}} for one cycle."""
        u = rng.uniform(-1.0, 1.0, size=3)
        plant = {'friction_scale': 1.0 + self.friction_fraction * u[0],
                 'gain_scale': 1.0 + self.gain_fraction * u[1]}
        if self.mass_fraction > 0.0:
            plant['lsp_mass_scale'] = 1.0 + self.mass_fraction * u[2]
        rack = {'fault_seed': int(rng.integers(0, 2**31))}
        if self.position_noise_m > 0.0:
            rack['position_noise_m'] = self.position_noise_m
        return {'plant': plant, 'io_rack': rack}


NO_VARIATION = CycleVariation(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobustBand:
    """The band of plant variation the tuned points must survive: its corners are run in process.

    ``valve_flow_fraction`` (hydraulic actuator on a fitted twin only): the valve's flow scale, run as a varied copy
    of the twin's fitted-model file (varied_model_file; the controller keeps the file it was given)."""

    friction_fraction: float = 0.10
    mass_fraction: float = 0.05
    gain_fraction: float = 0.02
    valve_flow_fraction: float = 0.0

    def __post_init__(self):
        for name in ('friction_fraction', 'mass_fraction', 'gain_fraction', 'valve_flow_fraction'):
            if not 0.0 <= getattr(self, name) < 0.5:
                raise TuneError(f'RobustBand.{name} must be in [0, 0.5), got {getattr(self, name)!r}')

    def corners(self) -> list[dict]:
        """Plant overrides of every corner (2^k for the k nonzero fractions; ``valve_flow_scale`` is not a plant
        parameter: _corner_check turns it into a varied fitted-model file)."""
        axes = [(key, f) for key, f in (('friction_scale', self.friction_fraction),
                                         ('lsp_mass_scale', self.mass_fraction),
                                         ('gain_scale', self.gain_fraction),
                                         ('valve_flow_scale', self.valve_flow_fraction)) if f > 0.0]
        out = [{}]
        for key, f in axes:
            out = [{**c, key: 1.0 + sign * f} for c in out for sign in (-1.0, 1.0)]
        return out


def centred_mold_mass_kg(mold_mass_kg: float, mass_fraction: float) -> float:
    """Mold mass whose +mass_fraction corner stays within the plant's maximum mold mass."""
    if mass_fraction <= 0.0 or mold_mass_kg <= 0.0:
        return mold_mass_kg
    from clamp_plant.spec import MachineSpec
    max_kg = MachineSpec.load().bodies.mold_max_on_lsp_kg
    return min(mold_mass_kg, max_kg / (1.0 + mass_fraction))


def _merged(opts: RunOptions, extra: dict) -> RunOptions:
    ov = copy.deepcopy(opts.overrides)
    for node, d in extra.items():
        ov.setdefault(node, {}).update(d)
    return replace(opts, overrides=ov)


# ----------------------------------------------------------------------------------- one cycle
def measure(result, end_position_m: float | None, open_limit_mps: float | None = None,
            definition: MarginDefinition = PROJECT_MARGINS) -> dict:
    """Run summary of one cycle plus the opening margin (when the run opens); the opening's limit speed is the
    margin definition's (``open_limit_mps`` overrides it)."""
    kw = {} if end_position_m is None else {'end_position_m': end_position_m}
    s = run_summary(result, **kw)
    margins = dict(s.get('margins_m', {})) if result.scenario != 'opening' else {}
    violations = list(s['limit_violations'])
    if result.scenario in ('opening', 'cycle'):
        ref = result.values['reference']
        zone_m = ref['q_open'] - ref['d_pos_open']
        limit = open_limit_mps if open_limit_mps is not None else definition.opening_limit_mps(ref['v_open_low'])
        tr = run_trace(result)
        start = int(np.argmax(tr.phase == 'easing')) if np.any(tr.phase == 'easing') else 0
        try:
            m = opening_margin(tr.t_s[start:] + 1e-3, tr.q_m[start:], tr.v_mps[start:], zone_m, limit)
            margins['opening'] = m.margin_m
            if not math.isfinite(m.margin_m) or m.margin_m < 0.0:
                violations.append({'kind': 'opening_low_speed', 'position_m': zone_m,
                                   'speed_mps': m.speed_at_zone_mps, 'limit_mps': limit})
        except ValueError:
            margins['opening'] = math.nan
    if result.failure:
        violations.append({'kind': 'run_failed', 'detail': result.failure})
    s['margins_m'] = margins
    s['limit_violations'] = violations
    return s


def _profile(values: dict) -> ProfileParams:
    return ProfileParams.from_values(profile_values(values['reference']))


# ----------------------------------------------------------------------------------------- tune
def deceleration_time_s(mold_mass_kg: float) -> float:
    """Deceleration time v_fast -> v_mp the hydraulics can follow (reference t_dec1): 0.21 s up to 10 t; a
    15 t mold saturates the valve in a 0.21 s ramp (margins scatter 6..60 mm over the band corners; with
    0.25 s C2C still did not converge in 10 cycles), so 0.35 s: the valve stays below its limit."""
    return 0.21 if mold_mass_kg <= 10000.0 else 0.35


def tuning_profile(mold_mass_kg: float, actuator: str = 'thesis') -> dict:
    """Reference parameters the tuner works with: an unfinished ramp to v_mp keeps acting after q_dec2
    (dec1_overlap), and on the thesis actuator the deceleration time for the mold mass (the hydraulic actuator keeps
    the profile planned with its pump and circuit, scenarios.HYDRAULIC_PROFILE: its t_dec1 0.35 s for every mold)."""
    if actuator == 'hydraulic':
        return {'dec1_overlap': 1.0}
    return {'dec1_overlap': 1.0, 't_dec1': deceleration_time_s(mold_mass_kg)}


_BAND_OF_DEFINITION = object()


def tune(scenario: str, opts: RunOptions, cycles: int, log=stderr_printer, seed: int = 0,
         targets: tuple[float, float] | None = None, open_target_m: float | None = None, tol_m: float | None = None,
         rule: StepRule = StepRule(), variation: CycleVariation = CycleVariation(),
         end_position_m: float | None = None, open_limit_mps: float | None = None,
         start_points: dict | None = None, band: RobustBand | None = _BAND_OF_DEFINITION,
         definition: MarginDefinition = PROJECT_MARGINS, plant_factory=None) -> dict:
    """Tune the deceleration points of ``scenario`` over at most ``cycles`` cycles (cli-contract
    tuning summary). Starts from the profile's (stock, safe) points or ``start_points``; stops when
    every ROBUST margin (worst of the cycle and the ``band`` corner runs) is within ``tol_m`` of its
    target; ``band=None`` tunes on the measured margins alone. Targets, tolerance, the opening's limit speed and
    whether a band is run come from the margin ``definition`` (clamp_reference.margins; ``targets``,
    ``open_target_m``, ``tol_m``, ``open_limit_mps``, ``band`` override them). Ctrl-C returns the cycles finished
    so far. ``plant_factory`` (online C2C on a machine that is not the twin): called with each cycle's RunOptions,
    returns the object of the plant interface (clamp_plant.interface) the cycle runs on; the band corners and the
    step checks stay on the twin the options describe."""
    if scenario not in SCENARIO_POINTS:
        raise TuneError(f'scenario {scenario!r}: choose one of {", ".join(SCENARIO_POINTS)}')
    if not isinstance(cycles, int) or isinstance(cycles, bool) or cycles < 1:
        raise TuneError(f'cycles must be an integer >= 1, got {cycles!r}')
    names = SCENARIO_POINTS[scenario]
    if band is _BAND_OF_DEFINITION:
        band = RobustBand() if definition.robust else None
    if targets is not None:
        definition = definition.with_targets(mold_protection=targets[0], die_kiss=targets[1])
    if open_target_m is not None:
        definition = definition.with_targets(opening=open_target_m)
    tol_m = definition.tolerance_m if tol_m is None else tol_m
    opts = resolved_options(opts)          # the mold mass the run uses (option, params file or default)
    if band is not None and band.mass_fraction > 0.0:
        centre_kg = centred_mold_mass_kg(opts.mold_mass_kg, band.mass_fraction)
        if centre_kg != opts.mold_mass_kg:
            log(f'mold mass centred at {centre_kg:.0f} kg so that the +{100 * band.mass_fraction:.0f} % corner '
                f'stays within the machine limit')
            opts = replace(opts, mold_mass_kg=centre_kg)
    target = {n: definition.target(POINTS[n][0]) for n in POINTS}
    base_values = node_values(scenario, opts)
    if base_values['reference'].get('allow_zone_violation', 0.0) > 0.5:
        raise TuneError('reference parameter allow_zone_violation = 1 waives the zone rules; the tuner moves the '
                        'points only inside them (set it to 0)')
    if open_limit_mps is None:
        open_limit_mps = definition.opening_limit_mps(base_values['reference']['v_open_low'])
    profile = _profile(base_values)
    points = {n: profile.decel_points_m[n] for n in names}
    if start_points:
        points.update({n: float(v) for n, v in start_points.items() if n in names})
    _profile({'reference': {**base_values['reference'], **points}})   # the start must be a valid profile
    rng = np.random.default_rng(seed)
    history = {n: [] for n in names}
    rows, converged_at, interrupted = [], None, False
    coupled = CoupledLP(names, target, rule, time_weights(base_values['reference'], names), tol_m) \
        if len(names) > 1 else None
    corner = _corner_check(scenario, opts, points, band, end_position_m, open_limit_mps, names)
    if corner is not None and not corner['safe']:
        log(f'  the start points fail the band corners (worst margins {_mm(corner["margins_m"])}); '
            'tuning from them anyway, moving away from the zone')
    try:
        for c in range(cycles):
            run_opts = _merged(opts, {**variation.draw(rng), 'reference': dict(points)})
            result = run_in_process(scenario, run_opts,
                                    plant=None if plant_factory is None else plant_factory(run_opts))
            s = measure(result, end_position_m, open_limit_mps)
            measured = {n: s['margins_m'].get(POINTS[n][0], math.nan) for n in names}
            margins = dict(measured) if corner is None else \
                {n: min(measured[n], corner['margins_m'][POINTS[n][0]]) for n in names}
            row = {'cycle': c + 1, 'duration_s': s['duration_s'], 'decel_points_m': dict(points),
                   'margins_m': {POINTS[n][0]: measured[n] for n in names},
                   'robust_margins_m': {POINTS[n][0]: margins[n] for n in names},
                   'corner_violations': None if corner is None else corner['violations'],
                   'violations': len(s['limit_violations']), 'violation_details': s['limit_violations'],
                   'lock_position_m': s.get('lock_position_m', math.nan),
                   **{k: s.get(k, math.nan) for k in ('clamp_force_settled_n', 'peak_clamp_force_n',
                                                      'speed_at_mold_protection_mps', 'speed_at_die_kiss_mps')}}
            rows.append(row)
            log(f'cycle {c + 1}/{cycles}: {s["duration_s"]:.4f} s, '
                + ', '.join(f'{n} = {points[n]:.4f} m (margin {1e3 * measured[n]:.1f} mm, robust '
                            f'{1e3 * margins[n]:.1f} mm)' for n in names)
                + (f', VIOLATIONS {len(s["limit_violations"])}' if s['limit_violations'] else ''))
            if not all(math.isfinite(m) for m in margins.values()):
                log('  a margin could not be measured; tuning stopped')
                break
            for n in names:
                history[n].append((points[n], margins[n]))
            if all(abs(_settled_margin(history[n]) - target[n]) <= tol_m for n in names):
                converged_at = c + 1
                log(f'  converged: every margin within {1e3 * tol_m:.0f} mm of its target')
                break
            if c == cycles - 1:
                break
            back = coupled.judge(history, points) if coupled is not None else None
            if back is not None:            # the margin jumped: the last good points again, smaller trust region
                log(f'  {coupled.events[-1]}')
                points = back
                corner = _corner_check(scenario, opts, points, band, end_position_m, open_limit_mps, names)
                continue
            points, corner = _checked_step(scenario, opts, points, corner, history, target, rule, base_values,
                                           band, end_position_m, open_limit_mps, names, log, coupled)
    except KeyboardInterrupt:
        interrupted = True
        log('interrupted: returning the finished cycles')
    out = _summary(rows, converged_at, interrupted, names, target)
    out.update(margin_definition=definition.name, robust=band is not None, tolerance_m=tol_m,
               mold_mass_tuned_kg=opts.mold_mass_kg)
    return out


def _settled_margin(history: list[tuple[float, float]], n_max: int = 3) -> float:
    """The margin estimate of the current point: the mean of the last cycles (at most n_max) run at
    that same point (one cycle after a move), i.e. averaged over the cycle-to-cycle variation."""
    q_last = history[-1][0]
    same = []
    for q, m in reversed(history):
        if abs(q - q_last) > 1e-9 or len(same) == n_max:
            break
        same.append(m)
    return float(np.mean(same))


def _mm(margins: dict) -> str:
    return ', '.join(f'{k} {1e3 * v:.1f} mm' for k, v in margins.items())


def _corner_check(scenario, opts, points, band, end_position_m, open_limit_mps, names) -> dict | None:
    """Run ``points`` at every corner of ``band`` (no sensor noise): worst margin per zone, violations."""
    if band is None:
        return None
    worst = {POINTS[n][0]: math.inf for n in names}
    violations = 0
    import tempfile
    for plant in band.corners():
        plant = dict(plant)
        run_opts, folder = opts, None
        flow = plant.pop('valve_flow_scale', None)
        if flow is not None:             # a varied twin for the plant, the given one for the controller
            model = opts.fitted_model or node_values(scenario, opts)['plant']['fitted_model']
            if not model:
                raise TuneError('RobustBand.valve_flow_fraction needs a fitted twin (--fitted-model)')
            folder = tempfile.TemporaryDirectory(prefix='clamp-band-')
            plant['fitted_model'] = str(varied_model_file(model, {'valve_flow': flow, 'spool_lag': 1.0,
                                                                  'pump_flow': 1.0, 'bulk_modulus': 1.0},
                                                          Path(folder.name) / 'corner.json'))
            run_opts = _merged(replace(opts, fitted_model=None), {'controller': {'ff_model_file': str(model)}})
        try:
            s = measure(run_in_process(scenario, _merged(run_opts, {'plant': plant, 'reference': dict(points)})),
                        end_position_m, open_limit_mps)
        finally:
            if folder is not None:
                folder.cleanup()
        violations += len(s['limit_violations'])
        for n in names:
            m = s['margins_m'].get(POINTS[n][0], math.nan)
            key = POINTS[n][0]
            worst[key] = min(worst[key], m) if math.isfinite(m) else -math.inf
    return {'margins_m': worst, 'violations': violations, 'safe': violations == 0}


def _checked_step(scenario, opts, points, corner, history, target, rule, base_values, band, end_position_m,
                  open_limit_mps, names, log, coupled=None):
    """The next points: the step rule's proposal, checked at the band corners before it is taken;
    a step towards a zone whose corner runs violate or leave less than the guard is halved (3 times),
    then refused (the point stays). Moves away from the zones are always taken. With several points (``coupled``, a
    CoupledLP) the step is the linear programme in its trust region: a candidate the corners refuse, or whose corner
    margins jump below the goals (CoupledLP.judge_candidate), halves the trust region and is solved again."""
    proposal = _next_points(points, history, target, rule, base_values, log, coupled)
    if band is None:
        return proposal, None
    for attempt in range(4):
        if coupled is None:
            cand = {n: points[n] + (proposal[n] - points[n]) * 0.5 ** attempt for n in names}
        else:
            cand = proposal
        if attempt == 3:
            cand = {n: (proposal[n] if POINTS[n][1] * (proposal[n] - points[n]) < 0.0 else points[n])
                    for n in names}
        chk = _corner_check(scenario, opts, cand, band, end_position_m, open_limit_mps, names)
        later = [n for n in names if POINTS[n][1] * (cand[n] - points[n]) > 0.0]
        # every zone's corner margin, not only the moved point's own: a move can erode another zone (coupled step)
        ok = chk['safe'] and (not later or all(chk['margins_m'][POINTS[n][0]] >= rule.guard_m for n in names))
        if ok and later and coupled is not None and attempt < 3:
            ok = coupled.judge_candidate(history, chk['margins_m'])
            if not ok:
                log(f'  band corners: {coupled.events[-1]}')
        if ok or not later:
            if attempt:
                log(f'  band corners: step {"halved" if attempt < 3 else "refused"} '
                    f'(worst corner margins {_mm(chk["margins_m"])})')
            if coupled is not None:
                coupled.taken(points, cand)
            return cand, chk
        if coupled is not None and attempt < 2:     # solved again in the smaller trust region
            if not (chk['safe'] and all(chk['margins_m'][POINTS[n][0]] >= rule.guard_m for n in names)):
                failed = [POINTS[n][0] for n in names if not chk['margins_m'][POINTS[n][0]] >= rule.guard_m]
                coupled.shrink(failed)                       # (else judge_candidate did)
                log(f'  band corners: {chk["violations"]} violations, worst corner margins {_mm(chk["margins_m"])}: '
                    f'trust region {coupled.region()} mm')
            proposal = _next_points(points, history, target, rule, base_values, log, coupled)
    return cand, chk


def coupled_jacobian(history: dict, names, rule: StepRule, skip=()) -> np.ndarray:
    """dm/dd of the margins of ``names`` over their displacements towards the zones (d_j = later_j q_j), from the
    cycles so far: the prior -prior_slope on the diagonal, nothing across, then one Broyden update per pair of
    consecutive cycles whose points differ by at least min_distinct_m (diagonal clamped to [-max_slope,
    -min_slope], the cross terms to [-max_slope, 0]); the pairs (cycle indices i of the pair i-1 -> i) in ``skip``
    are left out (a judged jump of the margin: not a slope, CoupledLP). A point's move can change another zone's
    margin: on the hydraulic plant the differential goes off where the deceleration to v_dk starts (q_dec2), and the
    speed surge after it sets the mold-protection margin."""
    k = len(names)
    # prior: a point moved towards the zones lowers every margin of its motion (monotone: the crosshead arrives
    # faster), its own zone's by prior_slope, the other zones' by nothing until a cycle measures it (with a prior
    # cross term of 1/2 or 1/4 of the diagonal the programme moved q_dec2 alone on the split-A twin for cycles, q_dec1
    # waiting for the cross term it was blocked by to be learned; the learned ones came out ~0 there); the band corners
    # judge every candidate before it runs (a coupling that erodes another zone shows there); nothing across the
    # closing and the opening, ever (a closing point cannot move the opening's margin, nor back)
    same = np.array([[(a == 'q_open_dec') == (b == 'q_open_dec') for b in names] for a in names], float)
    jac = -rule.prior_slope * np.eye(k)
    d = np.array([[POINTS[n][1] * q for q, _ in history[n]] for n in names]).T       # cycles x k
    m = np.array([[mm for _, mm in history[n]] for n in names]).T
    for i in range(1, len(d)):
        dd, dm = d[i] - d[i - 1], m[i] - m[i - 1]
        if float(np.linalg.norm(dd)) < rule.min_distinct_m or i in skip:
            continue
        jac = jac + np.outer(dm - jac @ dd, dd) / float(dd @ dd)
        for a in range(k):
            for b in range(k):
                lo, hi = (-rule.max_slope, -rule.min_slope) if a == b else (-rule.max_slope * same[a, b], 0.0)
                jac[a, b] = min(max(jac[a, b], lo), hi)
    return jac


def coupled_scatter(history: dict, names, rule: StepRule) -> np.ndarray:
    """Cycle-to-cycle scatter of every zone's margin for the coupled step: the spread of the cycles run at the
    setting of the last cycle (every point the same; at most the last 4), at least sigma_floor_m. (The scalar rule's
    residuals of one point's model mean nothing when the other point moved.)"""
    last = [history[n][-1][0] for n in names]
    same = []
    for i in range(len(history[names[0]]) - 1, -1, -1):
        if any(abs(history[n][i][0] - q) > 1e-9 for n, q in zip(names, last)) or len(same) == 4:
            break
        same.append([history[n][i][1] for n in names])
    spread = np.std(np.array(same), axis=0) if len(same) >= 2 else np.zeros(len(names))
    return np.maximum(spread, rule.sigma_floor_m)


def time_weights(reference: dict, names) -> np.ndarray:
    """Seconds a point saves per metre it moves towards its zone: the stretch it moves over is run at the speed
    before the deceleration instead of the one after it (q_dec1: 1/v_mp - 1/v_fast, q_dec2: 1/v_dk - 1/v_mp,
    q_open_dec: 1/v_open_low - 1/v_open). The coupled step's objective: "as late as possible" in time, not in metres
    (per metre q_dec2 is worth ~5 x q_dec1 on the sidecar profile)."""
    r = reference
    per = {'q_dec1': 1.0 / r['v_mp'] - 1.0 / r['v_fast'], 'q_dec2': 1.0 / r['v_dk'] - 1.0 / r['v_mp'],
           'q_open_dec': 1.0 / r['v_open_low'] - 1.0 / r['v_open']}
    return np.array([max(per[n], 1e-3) for n in names])


def lp_step(margins_m, jac, goal_m, sigma_m, radius_m, rule: StepRule, weights=None,
            retreat_only: bool = False, may_retreat=None) -> tuple[np.ndarray, dict]:
    """The coupled step as a linear programme in a trust region (scipy.optimize.linprog): displacements d towards
    the zones (|d_j| <= radius_m) that maximise sum w_j d_j (as late as possible) subject to

      every predicted margin  m_i + sum_j J_ij d_j >= goal_i                       (nominal, the linear model)
      every pessimistic one   m_i + sum_j J_ij d_j f_ij - k_sigma sigma_i >= min(guard, m_i)
                              (f = 1 + slope_uncertainty on a term that lowers the margin, 1 / (1 + ...) on one
                               that raises it: d = p - n, p, n >= 0, split so the programme stays linear)

    A zone below its goal makes its first constraint pull the points away (the smallest weighted retreat that
    reaches it); where the trust region cannot reach a goal the shortfall is a slack variable with a large cost
    (the programme is always feasible; the slack says by how much it is missed). ``retreat_only`` (a zone below its
    goal less the tolerance, CoupledLP.step): no point moves towards its zone at all (p = 0); ``may_retreat`` (a bool
    per point; None: all): the points that may move away (n_j = 0 for the others; CoupledLP: only a point whose own
    zone is at its goal, within the tolerance, may be traded for another; the least-squares step of before moved
    q_dec2 away from the die-kiss zone while that margin was far above its target). Returns (d, info)."""
    from scipy.optimize import linprog
    m = np.asarray(margins_m, float)
    k = len(m)
    w = np.ones(k) if weights is None else np.asarray(weights, float)
    w = w / float(np.max(w))
    u = 1.0 + rule.slope_uncertainty
    jac = np.asarray(jac, float)
    big = 1e3
    # x = [p (k), n (k), s_nominal (k), s_pessimistic (k)]
    c = np.concatenate([-w, w, big * np.ones(k), big * np.ones(k)])
    a_nom = np.hstack([-jac, jac, -np.eye(k), np.zeros((k, k))])
    b_nom = m - np.asarray(goal_m, float)
    lo_terms, hi_terms = np.where(jac < 0.0, jac * u, jac / u), np.where(-jac < 0.0, -jac * u, -jac / u)
    a_pes = np.hstack([-lo_terms, -hi_terms, np.zeros((k, k)), -np.eye(k)])
    b_pes = m - rule.k_sigma * np.asarray(sigma_m, float) - np.minimum(rule.guard_m, m)
    away = np.ones(k, bool) if may_retreat is None else np.asarray(may_retreat, bool)
    r = np.broadcast_to(np.asarray(radius_m, float), (k,))
    bounds = [(0.0, 0.0 if retreat_only else float(x)) for x in r] + [(0.0, float(x) if a else 0.0)
                                                                       for x, a in zip(r, away)] \
        + [(0.0, None)] * (2 * k)
    res = linprog(c, A_ub=np.vstack([a_nom, a_pes]), b_ub=np.concatenate([b_nom, b_pes]), bounds=bounds,
                  method='highs')
    if res.status != 0:                      # should not happen (slack keeps it feasible): no step
        return np.zeros(k), {'status': res.message, 'slack_m': np.full(k, math.nan)}
    x = res.x
    d = x[:k] - x[k:2 * k]
    return d, {'status': 'ok', 'slack_m': x[2 * k:3 * k], 'predicted_m': m + jac @ d}


class CoupledLP:
    """The coupled step of several points (closing: q_dec1, q_dec2) and its trust region, judged cycle by cycle.

    * model: dm/dd learned by Broyden updates from the cycles (coupled_jacobian, monotone prior), the step lp_step;
    * the outcome of every step is judged against its prediction (``judge``): within ``agree_m`` + 30 % of the
      predicted change on every zone -> the trust region doubles (at most max_step_m); worse -> it halves; a JUMP
      (a zone that met its goal before the step falls below goal - tol although the step was predicted to keep it,
      and by more than ``jump_m`` below the prediction: the margin is discontinuous there, e.g. the surge after the
      differential switch crosses the zone limit or not) -> back off to the last points whose margins all met the
      goals, the trust region to half the step that jumped, and the pair left out of the Broyden updates;
    * a candidate is also judged before it is run (``judge_candidate``, on the twin's band corners): a corner margin
      that jumps below the goal less tol shrinks the trust region and the step is solved again (tune._checked_step),
      so the machine rarely runs a jump at all; a corner that violates or falls below the guard is refused as
      before (zero violations while tuning)."""

    def __init__(self, names, target: dict, rule: StepRule, weights, tol_m: float = 0.002, agree_m: float = 0.003,
                 jump_m: float = 0.010):
        self.names, self.rule, self.tol_m, self.agree_m, self.jump_m = list(names), rule, tol_m, agree_m, jump_m
        self.goal = np.array([target[n] for n in self.names])
        self.weights = np.asarray(weights, float)
        self.radius_m = np.full(len(self.names), rule.max_step_m)     # per point: a zone that fails shrinks its own
        self.skip: set[int] = set()          # Broyden pairs left out (cycle index of the pair's second cycle)
        self.pending = None                  # (index of the cycle the step started from, margins, predicted)
        self.good = None                     # (points, margins) of the last cycle whose margins met the goals
        self.events: list[str] = []

    def shrink(self, zones) -> None:
        """Halve the trust region of the points whose own zones ``zones`` failed (all points when none is named),
        and of every point whose pending move towards its zone was larger than the failed zone's own point's: the
        zone may have failed through it (a coupling; on the split-A twin at 15 t q_dec1 +60 mm took the die-kiss
        corner margin from 26 to -5 mm while q_dec2 moved 0.5 mm)."""
        mine = np.array([POINTS[n][0] in zones for n in self.names]) if zones else np.ones(len(self.names), bool)
        d = getattr(self, '_d', None)
        if d is not None and np.any(mine):
            own = float(np.min(np.where(mine, np.maximum(d, 0.0), np.inf)))
            mine = mine | (d > own + 1e-9)
        self.radius_m = np.where(mine, np.maximum(0.5 * self.radius_m, self.rule.min_distinct_m), self.radius_m)

    def region(self) -> str:
        return '/'.join(f'{1e3 * r:.1f}' for r in self.radius_m)

    def _met(self, m) -> bool:
        return bool(np.all(np.asarray(m) >= self.goal - self.tol_m))

    def judge(self, history: dict, points: dict) -> dict | None:
        """Judge the last cycle (the outcome of the last step). Returns the points to back off to, or None."""
        n_cyc = len(history[self.names[0]])
        m = np.array([history[n][-1][1] for n in self.names])
        back = None
        if self.pending is not None:
            m0, pred = self.pending
            change, pred_change = m - m0, pred - m0
            jumped = [i for i in range(len(m)) if m0[i] >= self.goal[i] - self.tol_m and
                      m[i] < self.goal[i] - self.tol_m and m[i] < pred[i] - self.jump_m]
            if jumped and self.good is not None:
                self.skip.update({n_cyc - 1, n_cyc})     # the jump and the way back: no slope
                step = np.array([abs(points[n] - self.good[0][n]) for n in self.names])
                mine = np.isin(np.arange(len(m)), jumped)
                self.radius_m = np.where(mine, np.maximum(np.minimum(self.radius_m, 0.5 * step),
                                                          self.rule.min_distinct_m), self.radius_m)
                back = dict(self.good[0])
                self.events.append(f'cycle {n_cyc}: jump on {[self.names[i] for i in jumped]} (margins '
                                   f'{_mm_list(m)} mm, predicted {_mm_list(pred)} mm): back to {_pts(back)}, trust '
                                   f'region {self.region()} mm')
            elif np.all(np.abs(change - pred_change) <= self.agree_m + 0.3 * np.abs(pred_change)):
                self.radius_m = np.minimum(2.0 * self.radius_m, self.rule.max_step_m)
            else:
                self.shrink([POINTS[n][0] for i, n in enumerate(self.names)
                             if abs(change[i] - pred_change[i]) > self.agree_m + 0.3 * abs(pred_change[i])])
            self.pending = None
        if self._met(m):
            self.good = (dict(points), m)
        return back

    def step(self, history: dict, log=None) -> dict:
        """The next step (signed dq per point) from the last cycle's margins."""
        jac = coupled_jacobian(history, self.names, self.rule, self.skip)
        m = np.array([history[n][-1][1] for n in self.names])
        sigma = coupled_scatter(history, self.names, self.rule)
        low = bool(np.any(m < self.goal - self.tol_m))
        d, info = lp_step(m, jac, self.goal, sigma, self.radius_m, self.rule, self.weights,
                          retreat_only=low, may_retreat=None if low else m <= self.goal + self.tol_m)
        probe = ''
        excess = m - self.goal
        if np.max(np.abs(d)) < self.rule.min_distinct_m and not np.any(excess < -self.tol_m) \
                and np.max(excess) > 3.0 * self.tol_m:
            d, probe = self._probe(m, jac, sigma, excess), ' (probe: the cross terms block every step)'
        self.pending = (m, m + jac @ d)
        self._jac, self._d = jac, d
        if log is not None and probe:
            log('  ' + probe.strip(' ()'))
        if log is not None:
            log('  coupled LP step ' + ', '.join(f'{n} {1e3 * x:+.1f} mm' for n, x in zip(self.names, d))
                + f' towards the zones (trust region {self.region()} mm; predicted margins '
                + _mm_list(m + jac @ d) + ' mm' + (f', short of the goals by {_mm_list(info["slack_m"])} mm'
                                                   if np.any(info['slack_m'] > 1e-6) else '')
                + '); dm/dd ' + np.array2string(jac, precision=2, suppress_small=True).replace('\n', ''))
        return {n: POINTS[n][1] * float(x) for n, x in zip(self.names, d)}

    def _probe(self, m, jac, sigma, excess) -> np.ndarray:
        """A stall: every zone at or above its goal, one well above it, and the programme takes no step because the
        learned (or prior) cross terms say any move would take a zone at its goal below it. The point of the zone
        with the most (time-weighted) excess moves towards its zone by half what its own slope allows, shortened so
        that every zone's pessimistic prediction keeps the guard; the cycle then measures the cross term (Broyden)
        and a zone that fell below its goal makes the next step a retreat. The band corners still judge it."""
        j = int(np.argmax(np.where(excess > 3.0 * self.tol_m, excess * self.weights, -np.inf)))
        x = min(self.radius_m[j], 0.5 * excess[j] / max(-jac[j, j], self.rule.min_slope))
        u = 1.0 + self.rule.slope_uncertainty
        for _ in range(12):
            d = np.zeros(len(m))
            d[j] = x
            pess = m + u * (jac @ d) - self.rule.k_sigma * sigma
            if np.all(pess >= np.minimum(self.rule.guard_m, m)):
                return d
            x *= 0.5
        return np.zeros(len(m))

    def taken(self, points: dict, cand: dict) -> None:
        """The step actually taken (the band corners may have shortened or refused the programme's): its prediction
        is what the next cycle is judged against."""
        if self.pending is not None:
            d = np.array([POINTS[n][1] * (cand[n] - points[n]) for n in self.names])
            self.pending = (self.pending[0], self.pending[0] + self._jac @ d)

    def judge_candidate(self, history: dict, cand_margins: dict) -> bool:
        """Before a step is run: False when a zone that meets its goal now falls below goal - tol at the band corners
        of the candidate and more than jump_m below the prediction (then the trust region is halved)."""
        if self.pending is None:
            return True
        m0, pred = self.pending
        mc = np.array([cand_margins[POINTS[n][0]] for n in self.names])
        bad = [i for i in range(len(mc)) if m0[i] >= self.goal[i] - self.tol_m and
               mc[i] < self.goal[i] - self.tol_m and mc[i] < pred[i] - self.jump_m]
        if bad:
            self.shrink([POINTS[self.names[i]][0] for i in bad])
            self.events.append(f'candidate: corner margins {_mm_list(mc)} mm against predicted {_mm_list(pred)} mm: '
                               f'trust region {self.region()} mm')
        return not bad


def coupled_moves(history: dict, names, target: dict, rule: StepRule, log=None, tol_m: float = 0.002,
                  reference: dict | None = None) -> dict:
    """One coupled step (signed dq per point) from ``history`` alone: a fresh CoupledLP (trust region max_step_m,
    the time weights of ``reference``, equal weights without it), the Jacobian learned from every cycle."""
    weights = time_weights(reference, names) if reference else np.ones(len(names))
    return CoupledLP(names, target, rule, weights, tol_m).step(history, log)


def _mm_list(x) -> str:
    return '/'.join(f'{1e3 * float(v):.1f}' for v in x)


def _pts(points: dict) -> str:
    return ', '.join(f'{n} {q:.4f}' for n, q in points.items())


def _next_points(points, history, target, rule, base_values, log, coupled=None) -> dict:
    moves = {}
    if len(points) > 1:                      # several points: one coupled step (CoupledLP, lp_step)
        if coupled is None:
            coupled = CoupledLP(list(points), target, rule, time_weights(base_values['reference'], list(points)))
        moves = coupled.step(history, log)
    for n, (_, later) in ((n, POINTS[n]) for n in (points if len(points) == 1 else ())):
        model = local_model(history[n], later, rule)
        p = propose(model, target[n], rule)
        moves[n] = later * p.d_m
        if p.limited_by:
            log(f'  {n}: step {1e3 * p.d_m:+.1f} mm towards the zone ({p.limited_by}; wanted '
                f'{1e3 * p.wanted_d_m:+.1f} mm, slope {model.slope:.2f})')
    new = dict(points)                       # the moved profile must be valid: bisect refused steps
    for n in moves:
        def valid(f, n=n):
            try:
                _profile({'reference': {**base_values['reference'], **new, n: points[n] + f * moves[n]}})
                return True
            except ValueError:
                return False
        if valid(1.0):
            new[n] = points[n] + moves[n]
            continue
        lo, hi = 0.0, 1.0
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if valid(mid) else (lo, mid)
        new[n] = points[n] + lo * moves[n]
        log(f'  {n}: the profile validation limits the step to {1e3 * lo * moves[n]:+.1f} mm '
            f'(of {1e3 * moves[n]:+.1f} mm)')
    return new


def _summary(rows, converged_at, interrupted, names, target) -> dict:
    base = rows[0]['duration_s'] if rows else math.nan
    final = rows[-1]['duration_s'] if rows else math.nan
    return {'cycles': rows, 'baseline_duration_s': base, 'final_duration_s': final,
            'reduction_percent': 100.0 * (base - final) / base if rows and base > 0 else math.nan,
            'violations': int(sum(r['violations'] for r in rows)),
            'converged': converged_at is not None, 'converged_cycle': converged_at, 'interrupted': interrupted,
            'final_decel_points_m': dict(rows[-1]['decel_points_m']) if rows else {},
            'targets_m': {POINTS[n][0]: target[n] for n in names}}


# ------------------------------------------------------------------------------------ Monte Carlo
def monte_carlo(scenario: str, opts: RunOptions, points: dict, n: int, seed: int = 0,
                variation: CycleVariation = CycleVariation(friction_fraction=0.10, gain_fraction=0.0,
                                                           mass_fraction=0.05, position_noise_m=1e-4),
                end_position_m: float | None = None, log=None) -> dict:
    """``n`` seeded cycles with fixed deceleration points and random variation: durations, violations,
    lock positions."""
    rng = np.random.default_rng(seed)
    durations, locks, margins, violations = [], [], [], 0
    opts = resolved_options(opts)
    centre_kg = opts.mold_mass_kg
    if variation.mass_fraction > 0.0 and opts.mold_mass_kg > 0.0:
        from clamp_plant.spec import MachineSpec
        max_kg = MachineSpec.load().bodies.mold_max_on_lsp_kg
        if opts.mold_mass_kg * (1.0 + variation.mass_fraction) > max_kg:   # the plant refuses > max mold
            centre_kg = max_kg / (1.0 + variation.mass_fraction)
            opts = replace(opts, mold_mass_kg=centre_kg)
            if log is not None:
                log(f'mold mass centred at {centre_kg:.0f} kg so that +{100 * variation.mass_fraction:.0f} % '
                    f'stays within the {max_kg:.0f} kg limit')
    for i in range(n):
        result = run_in_process(scenario, _merged(opts, {**variation.draw(rng), 'reference': dict(points)}))
        s = measure(result, end_position_m)
        durations.append(s['duration_s'])
        locks.append(s.get('lock_position_m', math.nan))
        margins.append(s['margins_m'])
        violations += len(s['limit_violations'])
        if log is not None:
            log(f'mc {i + 1}/{n}: {s["duration_s"]:.4f} s, violations {len(s["limit_violations"])}')
    d = np.array(durations)
    lk = np.array(locks, dtype=float)
    keys = sorted({k for m in margins for k in m})
    return {'n': n, 'mold_mass_centre_kg': centre_kg, 'violations': violations, 'duration_mean_s': float(d.mean()), 'duration_std_s': float(d.std()),
            'duration_min_s': float(d.min()), 'duration_max_s': float(d.max()),
            'lock_position_mean_m': float(np.nanmean(lk)) if np.isfinite(lk).any() else math.nan,
            'lock_position_min_m': float(np.nanmin(lk)) if np.isfinite(lk).any() else math.nan,
            'lock_position_max_m': float(np.nanmax(lk)) if np.isfinite(lk).any() else math.nan,
            'margin_min_m': {k: float(min(m.get(k, math.nan) for m in margins)) for k in keys}}


# ------------------------------------------------------------------------- the deliverable: a tuned params file
#: parameters a params file must not pin: they follow the scenario (its start position, its name) or the clamp
#: setting of the run (die-kiss contact), set by scenarios.node_values
SCENARIO_PARAMS = {'plant': ('initial_position_m',), 'reference': ('scenario', 'q_contact'),
                   'controller': ('clamp_contact_position_m',)}


def with_points(opts: RunOptions, points: dict) -> RunOptions:
    """The run options of a run at these deceleration points (what a load of the tuned file runs)."""
    return _merged(opts, {'reference': dict(points)})


def deployable_cycle(summary: dict, definition: MarginDefinition = PROJECT_MARGINS) -> dict | None:
    """The cycle whose points a tuning deploys: the last cycle without a violation whose tuned (robust) margins are
    all within the tolerance of the targets or above; None when no cycle is."""
    targets = summary['targets_m']
    for row in reversed(summary['cycles']):
        margins = row['robust_margins_m']
        if row['violations'] == 0 and not row.get('corner_violations') and \
                not definition.shortfalls(margins, targets) and margins:
            return row
    return None


def _commit() -> str:
    import subprocess
    from pathlib import Path
    try:
        out = subprocess.run(['git', '-C', str(Path(__file__).resolve().parent), 'rev-parse', 'HEAD'],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() if out.returncode == 0 else 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def tuned_params(scenario: str, opts: RunOptions, summary: dict, definition: MarginDefinition = PROJECT_MARGINS,
                 verify: bool = True) -> dict:
    """The tuned params file as a mapping {node: {ros__parameters: ...}, PROVENANCE_SECTION: {...}}: every node's
    parameters of the run with the deployed cycle's points (no cycle variation), and the provenance. ``verify``
    runs those values once (nominal, in process): the duration a load of the file reproduces.
    Raises TuneError when no cycle is deployable (margins below the targets or violations)."""
    import datetime
    from importlib import metadata
    from clamp_plant.build import die_kiss_position
    from .scenarios import NODES, PROVENANCE_SECTION, TUNED_FORMAT, TUNED_VERSION, fitted_model_identity, \
        run_spec_digest
    row = deployable_cycle(summary, definition)
    if row is None:
        raise TuneError('no tuned cycle reached the margin targets without a violation; nothing to deploy')
    run_opts = _merged(opts, {'reference': dict(row['decel_points_m'])})
    first = node_values(scenario, run_opts)
    values = node_values(scenario, run_opts, die_kiss_position(first['plant']))
    nominal = None
    if verify:
        s = measure(run_in_process(scenario, run_opts), None, definition=definition)
        nominal = {'duration_s': s['duration_s'], 'violations': len(s['limit_violations']),
                   'margins_m': s['margins_m']}
    model = values['plant'].get('fitted_model') or ''
    ident = fitted_model_identity(model) if model else None
    out = {}
    for n in NODES:
        params = {k: v for k, v in values[n].items() if k not in SCENARIO_PARAMS.get(n, ())}
        for key in ('fitted_model', 'ff_model_file', 'machine_spec'):
            if params.get(key):
                params[key] = str(Path(params[key]).resolve())
        out[n] = {'ros__parameters': params}
    try:
        version = metadata.version('clamp_harness')
    except metadata.PackageNotFoundError:
        version = 'unknown'
    prov = {'format': TUNED_FORMAT, 'version': TUNED_VERSION, 'scenario': scenario,
            'actuator': values['plant']['actuator'],
            'machine': {'spec_sha256': run_spec_digest(values), 'machine_id': ident['machine_id'] if ident else ''},
            'fitted_model': {'path': ident['path'], 'sha256': ident['sha256']} if ident else {'path': '', 'sha256': ''},
            'margin_definition': definition.name, 'robust': bool(summary.get('robust')),
            'margins_reached_m': dict(row['robust_margins_m']), 'margins_measured_m': dict(row['margins_m']),
            'targets_m': dict(summary['targets_m']), 'tolerance_m': float(summary.get('tolerance_m',
                                                                                        definition.tolerance_m)),
            'decel_points_m': dict(row['decel_points_m']), 'deployed_cycle': int(row['cycle']),
            'tuned_cycle_duration_s': float(row['duration_s']), 'cycles_run': len(summary['cycles']),
            'converged': bool(summary['converged']), 'violations_while_tuning': int(summary['violations']),
            'mold_mass_kg': float(values['plant']['mold_mass_kg']),
            'clamp_percent': float(values['plant']['clamp_percent']),
            'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
            'clamp_version': version, 'clamp_commit': _commit(),
            'complete': not summary.get('interrupted')}
    if nominal is not None:
        prov.update(nominal_duration_s=float(nominal['duration_s']), nominal_violations=nominal['violations'])
    out[PROVENANCE_SECTION] = {'ros__parameters': prov}
    return out


def relative_file_paths(doc: dict, folder: Path) -> dict:
    """``doc`` (tuned_params) with every file it names (scenarios.FILE_PATH_PARAMS, the provenance's fitted-model
    path) relative to ``folder``, the written file's: the loader (scenarios._file_values) resolves them against the
    file's folder, so a file and the model it names load from any clone or copy of both; the model's identity is its
    digest (provenance ``fitted_model.sha256``), not its path."""
    import os
    from .scenarios import FILE_PATH_PARAMS, PROVENANCE_SECTION

    def rel(p):
        return os.path.relpath(Path(p).resolve(), folder) if isinstance(p, str) and p else p
    out = {}
    for node, section in doc.items():
        params = dict(section.get('ros__parameters', {}))
        if node == PROVENANCE_SECTION:
            if isinstance(params.get('fitted_model'), dict):
                params['fitted_model'] = {**params['fitted_model'], 'path': rel(params['fitted_model'].get('path'))}
        else:
            for key in FILE_PATH_PARAMS:
                if key in params:
                    params[key] = rel(params[key])
        out[node] = {**section, 'ros__parameters': params}
    return out


def write_tuned_params(path, doc: dict, force: bool = False, what: str = '--write-params') -> Path:
    """Write ``doc`` (tuned_params) as YAML, staged (temporary name, then one rename; clamp_harness.outputs); its
    provenance's ``complete`` says whether the tuning ran to its end."""
    import yaml
    from .jsonout import plain
    from .outputs import staged
    doc = relative_file_paths(doc, Path(path).resolve().parent)
    with staged(path, force, what) as tmp:
        tmp.write_text('# clamp tune: tuned parameters of every node; provenance in tuning_provenance '
                       '(docs/tuning.md)\n' + yaml.safe_dump(plain(doc), sort_keys=False))
    return Path(path)


# ------------------------------------------------------------------ hydraulic variation (Monte-Carlo on the twin)
@dataclass(frozen=True)
class HydraulicVariation:
    """Seeded per-cycle variation of the hydraulic actuator of a fitted twin (issue 13 must-show 4): uniform
    valve flow +-``valve_flow_fraction``, spool time constant +-``spool_lag_fraction``, pump flow
    +-``pump_flow_fraction``, bulk modulus in [1 + low, 1 + high] x the twin's. Applied as a varied copy of the
    fitted-model file the plant runs (an appended hydraulic-channel entry: ``spec_changes`` valve_flow_scale /
    pump_max_flow_m3s, ``hydraulic_parameters`` spool_time_constant_s / bulk_modulus_pa); the controller keeps the
    nominal file (it does not know the variation)."""

    valve_flow_fraction: float = 0.10
    spool_lag_fraction: float = 0.30
    pump_flow_fraction: float = 0.05
    bulk_modulus_range: tuple = (-0.30, 0.20)

    def draw(self, rng: np.random.Generator) -> dict:
        """Scale factors of one cycle."""
        u = rng.uniform(-1.0, 1.0, size=3)
        lo, hi = self.bulk_modulus_range
        return {'valve_flow': 1.0 + self.valve_flow_fraction * u[0], 'spool_lag': 1.0 + self.spool_lag_fraction * u[1],
                'pump_flow': 1.0 + self.pump_flow_fraction * u[2], 'bulk_modulus': 1.0 + float(rng.uniform(lo, hi))}


def varied_model_file(model_path, scales: dict, out_path) -> Path:
    """A copy of the fitted-model file ``model_path`` with the hydraulic actuator scaled by ``scales``
    (HydraulicVariation.draw) relative to the twin's fitted values, written to ``out_path``."""
    import json
    from clamp_plant.build import load_machine
    from clamp_plant.hydraulics import HydraulicParams
    from clamp_plant.model_file import hydraulic_params
    spec, _, meta = load_machine({'fitted_model': str(model_path), 'machine_spec': '', 'mold_mass_kg': 0.0,
                                  'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'})
    params = hydraulic_params(meta) if meta.get('hydraulic_parameters') else HydraulicParams()
    flow_scale = float(meta.get('spec_changes', {}).get('hydraulics.valve_flow_scale', 1.0))
    doc = json.loads(Path(model_path).read_text())
    doc['effects'].append({
        'name': 'monte_carlo_variation', 'class': None, 'category': 'valve_pressure_flow', 'channel': 'actuator',
        'actuator': 'hydraulic', 'parameters': {}, 'uncertainty': {},
        'spec_changes': {'hydraulics.valve_flow_scale': flow_scale * scales['valve_flow'],
                         'hydraulics.pump_max_flow_m3s': spec.hydraulics.pump_max_flow_m3s * scales['pump_flow']},
        'hydraulic_parameters': {'spool_time_constant_s': params.spool_time_constant_s * scales['spool_lag'],
                                 'bulk_modulus_pa': params.bulk_modulus_pa * scales['bulk_modulus']}})
    out_path = Path(out_path)
    out_path.write_text(json.dumps(doc))
    return out_path
