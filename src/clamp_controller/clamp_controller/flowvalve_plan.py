"""The profile's plateaus planned within what the valve and the pump deliver (issue 13: "where the pump, not the
valve, limits the flow, say so and plan the profile with it"; docs/hydraulic_control.md, "Plateaus planned from
the model").

A constant-speed plateau of the reference is a steady motion of the hydraulic plant: a = 0 at the crosshead speed v,
the chamber and pump-line pressures steady. At a valve opening x the speed such a motion reaches is where the
cylinder force the pressures give equals the force the motion needs (eq. 4.2 at a = 0: 1/2 M'(q) v^2, the viscous
and the dry friction, the clamp load; the mold mass in M(q) and in the weight-proportional friction). The model is
the plant's own right-hand side (clamp_plant.plant.plant_rhs) built from the chain's model - the fitted-model file
the controller's feed-forward uses (``ff_model_file``, a ``clamp validate`` file: its fitted hydraulic parameters
and mechanics effects), else the machine spec - at the mold mass the controller is told:

* closing, differential on: P->A at the pump line, B -> pump line through the check valve; the pump delivers
  (A_A - A_B) v (its cap Q_max / (A_A - A_B) = 1.32 m/s nominal);
* closing, differential off: P->A, B->T; the pump delivers A_A v (cap Q_max / A_A = 0.66 m/s);
* opening: P->B, A->T; the pump delivers A_B v (cap Q_max / A_B).

For each speed the pressures are solved on plant_rhs (dp_A/dt = dp_B/dt = dp_P/dt = 0 at the spool opening
x = ``PLAN_VALVE_FRACTION``), and the speed is bisected on the sign of the acceleration the rhs gives: above the
deliverable speed the crosshead decelerates. At the pump's cap (0.999 of it) no steady pump line exists: a speed
still accelerating there is ``limited_by: pump``, else ``valve``. The deliverable speed of a plateau is the least
over its positions (the multiples of 0.02 m inside it: the toggle's M'(q) v^2 load is largest near its j maximum,
inside the fast plateaus).

The rule (one place, :func:`plan_profile`): a plateau speed is planned at min(requested, deliverable), the
deliverable taken at ``PLAN_VALVE_FRACTION`` of the full opening, so that ``1 - PLAN_VALVE_FRACTION`` of the valve
(0.5 V of 10 V) stays for the feedback along the whole plateau. The split-A twin at 15 t delivers 0.90 m/s at the
full opening near q = 1.1 m (0.85 at 0.95 of it); the stock 1.1 m/s left the loop saturated at 10 V for 0.4 s and
the kink of the reference at the ramp's end in the 5-30 Hz band (5.0 mm/s against 5). Planned plateaus: v_fast
(differential on), v_mp (differential on: the reference keeps it on to q_dec2), v_dk (off), v_open (opening).
Not planned here: the clamping's v_clamp and the easing's v_ease1 (they move against the building / releasing
clamp load, whose compressibility flow no steady motion has: HYDRAULIC_PROFILE's v_clamp 0.4 m/s is set from that
flow, clamp_harness.scenarios) and the acceleration ramp (not a plateau).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from clamp_controller.errors import ControllerError

#: the valve opening a planned plateau may need at most (1 - it stays for the feedback: 0.5 V of 10 V); the loop
#: analysis's valve-limited points use the same fraction (loop_analysis.feasible_speed)
PLAN_VALVE_FRACTION = 0.95
PLAN_GRID_M = 0.02           # the positions a plateau's deliverable speed is taken at (and both ends)
_SPEED_TOL_MPS = 2.0e-4      # the bisection ends within this
_PUMP_CAP_FRACTION = 0.999   # the highest speed tried: just below the pump's cap (no steady pump line above it)


class PlanError(ControllerError):
    """A plateau that the model cannot deliver at all, or a steady state the solver did not find."""


@dataclass(frozen=True)
class Plateau:
    """A constant-speed stretch of the reference: the profile parameter of its speed, direction, circuit and the
    positions it covers [q_low, q_high] (from the profile's own points and ramps)."""

    name: str
    closing: bool
    differential_on: bool
    q_low_m: float
    q_high_m: float


def plateaus(ref: Mapping[str, float]) -> tuple[Plateau, ...]:
    """The plateaus of the profile values ``ref`` (every reference parameter; clamp_reference.profile's zones):
    each ramp covers (v0 + v1) / 2 T."""
    r = ref
    out = [Plateau('v_fast', True, True, r['q_dec1'], r['q_open'] - 0.5 * r['v_fast'] * r['t_acc']),
           Plateau('v_mp', True, True, r['q_dec2'], r['q_dec1'] - 0.5 * (r['v_fast'] + r['v_mp']) * r['t_dec1']),
           Plateau('v_dk', True, False, r['q_contact'] + r['clamp_margin'],
                   r['q_dec2'] - 0.5 * (r['v_mp'] + r['v_dk']) * r['t_dec2']),
           Plateau('v_open', False, False,
                   r['q_contact'] + r['release_margin'] + 0.5 * (r['v_ease1'] + r['v_open']) * r['t_acc_open'],
                   r['q_open_dec'])]
    return tuple(p for p in out if p.q_high_m > p.q_low_m)


@dataclass(frozen=True)
class PlateauPlan:
    """One plateau planned: the speed asked for, the least the model delivers over the plateau at the planned valve
    fraction (where, and whether the valve or the pump limits it), the speed planned."""

    name: str
    differential_on: bool
    requested_mps: float
    deliverable_mps: float
    position_m: float
    limited_by: str
    planned_mps: float

    @property
    def lowered(self) -> bool:
        return self.planned_mps < self.requested_mps

    def note(self, valve_fraction: float) -> str:
        circuit = ('closing, differential on' if self.differential_on else 'closing, differential off') \
            if self.name != 'v_open' else 'opening'
        what = (f'{self.name} {self.requested_mps:.3f} m/s planned at {self.planned_mps:.3f} m/s'
                if self.lowered else f'{self.name} {self.planned_mps:.3f} m/s kept')
        return (f'{what}: the model delivers {self.deliverable_mps:.3f} m/s at {100 * valve_fraction:.0f} % of the '
                f'valve opening ({circuit}, least at q = {self.position_m:.2f} m, limited by the {self.limited_by})')


@dataclass(frozen=True)
class ProfilePlan:
    """The planned plateaus of a run and what they were planned from."""

    plateaus: tuple[PlateauPlan, ...]
    valve_fraction: float
    model: str                 # the fitted-model file or machine spec the plan used
    mold_mass_kg: float

    def planned_values(self) -> dict:
        """{reference parameter: planned speed} of the plateaus the plan lowered."""
        return {p.name: p.planned_mps for p in self.plateaus if p.lowered}

    def lines(self) -> list[str]:
        return [p.note(self.valve_fraction) for p in self.plateaus]

    def as_dict(self) -> dict:
        return {'rule': f'plateau speed <= the steady speed at {self.valve_fraction:g} of the full valve opening '
                        '(clamp_controller.flowvalve_plan)',
                'valve_fraction': self.valve_fraction, 'model': self.model, 'mold_mass_kg': self.mold_mass_kg,
                'plateaus': {p.name: {'requested_mps': p.requested_mps, 'deliverable_mps': p.deliverable_mps,
                                      'planned_mps': p.planned_mps, 'lowered': p.lowered,
                                      'position_m': p.position_m, 'limited_by': p.limited_by,
                                      'differential_on': p.differential_on} for p in self.plateaus},
                'notes': self.lines()}


class SteadySpeeds:
    """The speed of the steady motion at a valve opening, solved on the plant's right-hand side (module docstring);
    memoised per (position to 1 mm, circuit, direction, opening)."""

    def __init__(self, model):
        from clamp_plant.hydraulics import HydraulicActuator
        if not isinstance(model.actuator, HydraulicActuator):
            raise PlanError(f'plateau plan: the model has the {model.actuator.name} actuator, not the hydraulic one')
        self.model = model
        self._memo = {}

    def pump_cap_mps(self, closing: bool, differential_on: bool) -> float:
        a = self.model.actuator
        area = (a.area_a_m2 - a.area_b_m2 if differential_on else a.area_a_m2) if closing else a.area_b_m2
        return a.pump_max_flow_m3s / area

    def acceleration(self, q_m: float, speed_mps: float, opening: float, closing: bool, differential_on: bool):
        """(a [m/s^2] signed with the motion: > 0 the crosshead speeds up, the steady pressures (p_A, p_B, p_P)) of
        the motion at |v| = speed_mps with the pressures that make the chambers and the pump line steady; (-inf,
        None) where none exist (the speed cannot be held)."""
        from scipy.optimize import fsolve
        from clamp_plant.plant import plant_rhs
        m = self.model
        a = m.actuator
        nb = m.n_base
        sign = -1.0 if closing else 1.0
        v = sign * speed_mps
        ps, pt, band = a.supply_pressure_pa, a.tank_pressure_pa, a.params.compensator_band_pa
        dpc = a.params.check_valve_cracking_pa
        # the start: each turbulent edge passing its chamber's flow, the pump line at the compensator's droop
        if closing:
            q_pump = (a.area_a_m2 - (a.area_b_m2 if differential_on else 0.0)) * speed_mps
            p_p = ps - band * min(1.0, q_pump / a.pump_max_flow_m3s)
            p_a = p_p - (a.area_a_m2 * speed_mps / (a.k_pa * opening)) ** 2
            p_b = (p_p + dpc if differential_on else pt) + (a.area_b_m2 * speed_mps / (a.k_bt * opening)) ** 2
        else:
            p_p = ps - band * min(1.0, a.area_b_m2 * speed_mps / a.pump_max_flow_m3s)
            p_b = p_p - (a.area_b_m2 * speed_mps / (a.k_pb * opening)) ** 2
            p_a = pt + (a.area_a_m2 * speed_mps / (a.k_at * opening)) ** 2
        spool = opening if closing else -opening        # closing: x > 0 (P->A, B->T), opening x < 0
        head = [q_m, v, m.tables.at(q_m).x_lsp_m, 0.0, 0.0, 0.0] + [0.0] * (nb - 6)
        tail = [0.0] * (m.n_states - nb - a.n_states)
        changeover = 1.0 if differential_on else 0.0
        u = (spool * a.full_opening_v, differential_on)
        scale = 1.0e7

        def state(z):
            return head + [spool, z[0] * scale, z[1] * scale, z[2] * scale, 0.0, changeover] + tail

        def res(z):
            d = plant_rhs(0.0, state(z), u, m)
            return [d[nb + 1] * 1e-9, d[nb + 2] * 1e-9, d[nb + 3] * 1e-9]

        z, _, ier, msg = fsolve(res, [p_a / scale, p_b / scale, p_p / scale], full_output=True, xtol=1e-12)
        if max(abs(r) for r in res(z)) > 1e-6:
            # no steady pressures: the drops the speed needs are more than the circuit has (the meter-in chamber
            # below its cavitation floor): the motion cannot be held, the crosshead slows
            return -math.inf, None
        d = plant_rhs(0.0, state(z), u, m)
        return sign * d[1], (z[0] * scale, z[1] * scale, z[2] * scale)

    def speed(self, q_m: float, opening: float, closing: bool, differential_on: bool) -> tuple[float, str]:
        """(the largest |v| of a steady motion at q and the opening, 'valve' | 'pump')."""
        key = (round(q_m, 3), bool(closing), bool(differential_on), round(opening, 6))
        if key in self._memo:
            return self._memo[key]
        q = key[0]
        hi = _PUMP_CAP_FRACTION * self.pump_cap_mps(closing, differential_on)
        if self.acceleration(q, hi, opening, closing, differential_on)[0] >= 0.0:
            out = (hi, 'pump')
        else:
            lo = 0.0
            while hi - lo > _SPEED_TOL_MPS:
                mid = 0.5 * (lo + hi)
                if self.acceleration(q, mid, opening, closing, differential_on)[0] > 0.0:
                    lo = mid
                else:
                    hi = mid
            if lo <= _SPEED_TOL_MPS:
                raise PlanError(f'plateau plan: no steady motion at q = {q:.3f} m at {100 * opening:.0f} % of the '
                                f'valve opening ({"closing" if closing else "opening"})')
            out = (lo, 'valve')
        self._memo[key] = out
        return out

    def least(self, plateau: Plateau, opening: float) -> tuple[float, float, str]:
        """(speed, position, limited by) of the least steady speed over the plateau's positions: the multiples of
        PLAN_GRID_M inside it (a fixed grid: a plateau whose ends move a little - the tuner's deceleration points, the
        acceleration's end at another v_fast - is judged at the same positions, so that a planned speed planned
        again is itself), or its middle when it is shorter than one step."""
        k0 = int(math.ceil(plateau.q_low_m / PLAN_GRID_M - 1e-9))
        k1 = int(math.floor(plateau.q_high_m / PLAN_GRID_M + 1e-9))
        qs = [k * PLAN_GRID_M for k in range(k0, k1 + 1)] or [0.5 * (plateau.q_low_m + plateau.q_high_m)]
        best = None
        for q in qs:
            v, why = self.speed(q, opening, plateau.closing, plateau.differential_on)
            if best is None or v < best[0]:
                best = (v, q, why)
        return best


def plan_profile(ref: Mapping[str, float], speeds: SteadySpeeds, model_name: str, mold_mass_kg: float,
                 valve_fraction: float = PLAN_VALVE_FRACTION) -> ProfilePlan:
    """The plateaus of ``ref`` (every reference parameter) planned within the steady speeds ``speeds`` delivers at
    ``valve_fraction`` of the full opening: planned = min(requested, deliverable). A plateau that would fall to or
    below the next slower one (v_fast <= v_mp, v_mp <= v_dk) cannot be planned: PlanError names it."""
    if not 0.0 < valve_fraction <= 1.0:
        raise PlanError(f'plateau plan: valve_fraction must be in (0, 1], got {valve_fraction!r}')
    out = []
    for p in plateaus(ref):
        v, q, why = speeds.least(p, valve_fraction)
        requested = float(ref[p.name])
        out.append(PlateauPlan(p.name, p.differential_on, requested, v, q, why, min(requested, v)))
    planned = {p.name: p.planned_mps for p in out}
    for fast, slow in (('v_fast', 'v_mp'), ('v_mp', 'v_dk')):
        v_fast = planned.get(fast, ref[fast])
        if v_fast <= planned.get(slow, ref[slow]):
            raise PlanError(f'plateau plan: {fast} planned at {v_fast:.3f} m/s (what {model_name} delivers) is not '
                            f'above {slow} {planned.get(slow, ref[slow]):.3f} m/s')
    return ProfilePlan(tuple(out), float(valve_fraction), model_name, float(mold_mass_kg))
