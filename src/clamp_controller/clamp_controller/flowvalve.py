"""The flow-valve controller: the velocity loop for the hydraulic actuator (issue 13; controller `actuator: hydraulic`).

The thesis controller (controller.py) treats the actuator as a force source, F_cyl = 31300 N/V u (Fig. 2-15).
The machine of the measurements has a proportional FLOW valve on a cylinder with compressible oil
(clamp_plant.hydraulics): the valve opening sets a flow, the flow sets the speed; the force follows from the
pressures. This controller keeps the thesis structure (estimator, PI velocity loop, feed-forward, supervisor,
position loop for the final positioning, Fig. 4-4 / 4-9) with three changes:

* Feed-forward (:class:`FlowFeedforward`): the valve command that delivers the flow the reference needs,
  A v_set plus the compressibility flow V / beta dp/dt of the planned chamber pressures, at the pressure drops
  across the metering edges computed from the MEASURED chamber pressures and the supply / tank pressures, with
  the differential circuit (B -> pump line). The orifice law and its parameters are clamp_plant.hydraulics'
  (`orifice_flow`, the HydraulicActuator built from the machine spec or the fitted model file): nothing is
  copied. Where the pump and not the valve limits the flow (Q > Q_max: v > Q_max / A_A = 0.66 m/s without the
  differential) the pump cannot fill the meter-in chamber: the meter-out edge alone sets the speed, the command is
  the one for its flow and the tick is flagged ``pump_limited``. The profile checks these caps itself
  (clamp_reference.profile, the pump-flow speed limits); for this actuator the harness plans it with them
  (clamp_harness.scenarios: the stock v_fast 1.1 m/s, differential off where the first deceleration starts, so
  that B brakes against the tank and not against the 140 bar pump line).
  Opening (v > 0): the chamber pressures planned by their own dynamics, both mass balances through one spool
  opening (:meth:`FlowFeedforward._opening_dynamic`; the easing's clamp-load hand-over decompresses chamber A
  faster than the motion moves oil), the clamp load taken where the set point is ``fv_clamp_load_lead_s`` later
  (the release at the contact planned, not extrapolated by the opening's lead). Closing: the plant's differential changeover modelled with its time constant
  (:meth:`FlowFeedforward.changeover`), and the differential kept on until the speed is below the pump's cap
  without it (:meth:`FlowValveController._differential`).
* Feedback designed on the linearised hydraulic plant (loop_analysis.HydraulicLoop, docs/hydraulic_control.md):
  a PI on the velocity error whose Kp is scheduled with the valve's flow gain at the operating point
  (Kp = fv_loop_gain x du/dv of the feed-forward: the loop gain stays fv_loop_gain over the stroke, mass and
  circuit; in the lock hold and wherever the reference stands at its position target ``fv_hold_loop_gain``; its integral follows the feed-forward's opening, a relative
  correction for a valve-flow error), and a high-passed force feedback -k_F s/(s + w_hp) F_meas that damps the oil-column mode actively
  (it acts as a leakage across the piston for the mode and not at all for the static load).
* Safety for this actuator: the velocity set point is clipped below the zone limits inside the zones; an obstacle
  stop brakes along a planned deceleration ramp to rest with the loop closed (0 V blocks the
  flow, but an instant 0 V leaves the oil-column mode ringing with friction as its only damping), then the
  valve decays to 0 V and the trapped oil holds the crosshead. A sensor-fault stop (position frozen, pressures
  valid) nulls the measured cylinder force against the static load (acceleration feedback on a flow valve: it
  brakes without a speed signal and at rest balances the chambers, refilling a cavity in A). A freeze below the
  supervisor's 0.3 m/s plausibility speed is found from the chambers' mass balances (:class:`MotionWitness`: the
  valve's flow less the oil's compression moved the piston, the reading did not). Without any usable
  measurement (the watchdog's safe state, lockstep.py) the last command ramps down to 0 V open loop over
  ``fv_open_loop_ramp_s``.

Sign conventions: DESIGN.md (positive valve -> P->A, B->T: closing; v < 0 closing; F_cyl = p_A A_A - p_B A_B).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clamp_plant.hydraulics import HydraulicActuator, orifice_flow

from clamp_controller.controller import _VALVE_ZERO_SNAP_V, _ZERO_VALVE_PHASES, Command, reference_terms, segment_for
from clamp_controller.errors import ControllerError, FeedforwardError
from clamp_controller.estimators import LowPass1, make_estimator
from clamp_controller.pid import Pid, PidGains
from clamp_controller.supervisor import Supervisor

_LEAD_FILTER_S = 0.003       # the dynamic plan's opening rate, low-passed: the 0.49 mm position steps in the clamp load
_FOLLOW_MIN_V = 0.3           # fv_integral_follows_ff: only while the feed-forward's opening is at least this
_FREEZE_SHOWN_FRACTION = 0.25  # MotionWitness: a reading that shows less than this of the pressures' displacement is frozen
_FAULT_VENT_MAX_S = 0.05     # the sensor-fault stop's venting (the valve wide open) lasts at most this
_WITNESS_MIN_WINDOW_S = 0.01  # MotionWitness: judged over at least this (a measurement lost for the watchdog's 5 ms
#                               reaches the controller as the last one held: a stale reading, the watchdog's to handle)
_WITNESS_SWITCH_OFF = 0.01    # MotionWitness judges once the changeover model is back at the tank to this
_MIN_DP_PA = 1.0e5            # a metering edge with less drop than this is taken as this (no division by ~0)


@dataclass(slots=True)
class FlowCommand:
    """One feed-forward evaluation: valve [V], its slope du/dv [V/(m/s)] (the inverse flow gain), flags."""

    valve_v: float
    du_dv: float
    pump_limited: bool


class FlowFeedforward:
    """Valve command for a crosshead speed from the hydraulic model (clamp_plant.hydraulics.HydraulicActuator).

    Closing (v < 0, spool x > 0): meter-in P->A, Q_PA = -A_A v + V_A/beta dp_A/dt; meter-out B->T (or B->P
    with the differential, through the check valve), Q_BT = -A_B v - V_B/beta dp_B/dt. Opening (v > 0, x < 0):
    meter-in P->B, Q_PB = A_B v + V_B/beta dp_B/dt; meter-out A->T, Q_AT = A_A v - V_A/beta dp_A/dt. Both
    edges share the opening |x|; with g_e = orifice_flow(K_e, 1, dp_e) at the measured drops the opening that
    passes the sum of both flows over the sum of both edges' conductances is

        |x| = (Q_in + Q_out) / (g_in + g_out)          (= each edge's own value in the steady state)

    so a drop that vanishes on one edge (a cavitating chamber) does not make the command infinite. The
    pump-line pressure is the supply setting less the compensator droop at the pump flow the motion needs
    (Q_in - Q_diff); above Q_max the flow is capped (``pump_limited``).
    """

    def __init__(self, actuator: HydraulicActuator, sample_time_s: float, compressibility: bool = True,
                 correction_hz: float = 1.0):
        if not isinstance(actuator, HydraulicActuator):
            raise FeedforwardError(f'flow feed-forward needs a clamp_plant HydraulicActuator, got '
                                   f'{type(actuator).__name__}')
        self.actuator = actuator
        self.sample_time_s = float(sample_time_s)
        self.compressibility = bool(compressibility)
        a = actuator
        self.area_a_m2, self.area_b_m2 = a.area_a_m2, a.area_b_m2
        self.u_full_v = a.full_opening_v
        self._planned = None        # planned (p_A, p_B) of the previous tick, for dp/dt
        self._comp = [0.0, 0.0]     # the compressibility flows, low-passed with the spool's time constant
        self._comp_gain = min(1.0, self.sample_time_s / a.params.spool_time_constant_s)
        self.correction = [LowPass1(correction_hz, sample_time_s), LowPass1(correction_hz, sample_time_s)]
        self._corrected = False     # the correction filters hold a value
        self.plan_lead_s = 0.0      # the dynamic plan's opening leads by this (flowvalve controller: fv_plan_lead_s)
        tc = a.params.differential_changeover_time_constant_s
        self._changeover_gain = min(1.0, self.sample_time_s / tc) if tc > 0.0 else 1.0
        self._switch = None         # the model of the plant's changeover state s (1: B into the pump line)
        self.dynamic_plan = False   # opening: the pressures planned by their own dynamics (:meth:`_opening_dynamic`)
        self._dyn = None            # its state (:meth:`_opening_dynamic`)
        self._dyn_gain = min(1.0, 2.0 * math.pi * correction_hz * self.sample_time_s)

    def reset(self):
        self._planned = None
        self._comp = [0.0, 0.0]
        self._corrected = False
        self._dyn = None
        self._switch = None

    def _g(self, k: float, dp: float) -> float:
        return orifice_flow(k, 1.0, max(dp, _MIN_DP_PA), self.actuator.dp_lam2)

    def planned_pressures(self, force_n: float, closing: bool, differential_on: bool):
        """Steady chamber pressures (p_A, p_B) [Pa] that give the cylinder force ``force_n`` while moving (turbulent
        edges, both passing the flow of their chamber): the pressures the compressibility flow is planned from."""
        a = self.actuator
        aa, ab = self.area_a_m2, self.area_b_m2
        ps, pt = a.supply_pressure_pa, a.tank_pressure_pa
        if closing:
            rho2 = ((aa / a.k_pa) / (ab / a.k_bt)) ** 2
            if differential_on:
                dpc = a.params.check_valve_cracking_pa
                dp_out = (ps * (aa - ab) - dpc * ab - force_n) / (rho2 * aa + ab)
                dp_out = max(dp_out, 0.0)
                return ps - rho2 * dp_out, ps + dpc + dp_out
            dp_out = max((ps * aa - pt * ab - force_n) / (rho2 * aa + ab), 0.0)
            return ps - rho2 * dp_out, pt + dp_out
        rho2 = ((ab / a.k_pb) / (aa / a.k_at)) ** 2
        dp_out = max((force_n - pt * aa + ps * ab) / (aa + rho2 * ab), 0.0)
        return pt + dp_out, ps - rho2 * dp_out

    def changeover(self, differential_on: bool) -> float:
        """One tick of the model of the plant's differential changeover s (clamp_plant.hydraulics: ds/dt =
        (differential_on - s) / tau_c, the actuator's ``differential_changeover_time_constant_s``; tau_c = 0: at once):
        1 = B discharges into the pump line, 0 = into the tank. The first call starts at the command."""
        target = 1.0 if differential_on else 0.0
        if self._switch is None:
            self._switch = target
        self._switch += self._changeover_gain * (target - self._switch)
        if abs(self._switch - target) < 1e-6:
            self._switch = target
        return self._switch

    def planned_at(self, force_n: float, closing: bool, switch: float):
        """:meth:`planned_pressures` with the changeover s between the two circuits: s-weighted (closing)."""
        if not closing or switch <= 0.0:
            return self.planned_pressures(force_n, closing, False)
        if switch >= 1.0:
            return self.planned_pressures(force_n, closing, True)
        on, off = self.planned_pressures(force_n, closing, True), self.planned_pressures(force_n, closing, False)
        return (switch * on[0] + (1.0 - switch) * off[0], switch * on[1] + (1.0 - switch) * off[1])

    def drop_pressures(self, v_mps: float, p_a_pa: float, p_b_pa: float, differential_on: bool,
                       force_n: float = math.nan, switch: float | None = None):
        """The chamber pressures the metering drops are computed from (one call per tick: it keeps the history).

        Without a load force: the measured ones. With one: the planned ones (:meth:`planned_pressures` of the force)
        plus the measured-minus-planned difference through a low pass at ``correction_hz``: the measurement corrects
        what the model lacks (an unmodelled load, a fitted-model error) without a fast loop through the valve (the
        measured pressures used directly met a load that builds fast, the clamp force, 12 ms late: 34 mm/s of 5-30
        Hz ripple in the clamping stretch against 12 with the model's). With the differential on: the planned ones
        alone. There both drops are differences
        of the unmeasured pump-line pressure and a chamber pressure near it, and the measured pressures close a
        feedback through the feed-forward whose gain margin the loop analysis finds at 0-1 dB over the fast stroke
        (an oscillation of about 2.5 Hz in the simulation); the planned ones close none."""
        if not math.isfinite(force_n):
            return p_a_pa, p_b_pa
        if switch is None:
            switch = 1.0 if differential_on else 0.0
        planned = self.planned_at(force_n, v_mps <= 0.0, switch)
        if switch >= 1.0 and v_mps <= 0.0:
            return planned
        da, db = p_a_pa - planned[0], p_b_pa - planned[1]
        lp_a, lp_b = self.correction
        if not self._corrected:
            lp_a.reset(da)
            lp_b.reset(db)
            self._corrected = True
        return planned[0] + lp_a.step(da), planned[1] + lp_b.step(db)

    def command(self, q_m: float, v_mps: float, p_a_pa: float, p_b_pa: float, differential_on: bool,
                force_n: float = math.nan) -> FlowCommand:
        """The valve command for speed ``v_mps`` at the measured pressures; ``force_n``: the cylinder force the
        motion needs (eq. 4.3 model), for the compressibility flow (NaN: none)."""
        a = self.actuator
        aa, ab = self.area_a_m2, self.area_b_m2
        closing = v_mps < 0.0
        if self.dynamic_plan and v_mps > 0.0 and math.isfinite(force_n):
            self._planned = None
            return self._opening_dynamic(q_m, v_mps, p_a_pa, force_n)
        self._dyn = None
        sw = self.changeover(differential_on) if (closing or v_mps == 0.0) else 0.0
        ca = cb = 0.0                                 # compressibility flows V/beta dp/dt [m^3/s]
        if self.compressibility and math.isfinite(force_n):
            # with a changeover time the planned pressures move continuously between the circuits (the rate across
            # the switch is B's and A's decompression flow); without one a switch is a step: no rate across it
            key = (closing or v_mps == 0.0, differential_on if self._changeover_gain >= 1.0 else None)
            planned = (key,) + self.planned_at(force_n, key[0], sw)
            if self._planned is not None and self._planned[0] == key:   # a circuit switch: no rate across it
                v_a, v_b = a.chamber_volumes_m3(q_m)
                ca = v_a / a.beta * (planned[1] - self._planned[1]) / self.sample_time_s
                cb = v_b / a.beta * (planned[2] - self._planned[2]) / self.sample_time_s
            self._planned = planned
            # low pass with the spool lag: a step of the planned pressure (the reference's acceleration jumps) asks
            # for a flow impulse no valve delivers; spread over the spool's own time constant
            c = self._comp
            c[0] += self._comp_gain * (ca - c[0])
            c[1] += self._comp_gain * (cb - c[1])
            ca, cb = c
        else:
            self._planned = None
        p_a_pa, p_b_pa = self.drop_pressures(v_mps, p_a_pa, p_b_pa, differential_on, force_n, sw)
        ps, pt = a.supply_pressure_pa, a.tank_pressure_pa
        band = a.params.compensator_band_pa
        if v_mps == 0.0 and ca == 0.0 and cb == 0.0:
            return FlowCommand(0.0, self._slope(q_m, p_a_pa, p_b_pa, differential_on, True), False)
        if closing or (v_mps == 0.0 and ca > 0.0):
            q_in = -aa * v_mps + ca
            q_out = -ab * v_mps - cb
            # the B->T edge: a fraction s of its opening into the pump line (the check valve), 1 - s to the tank
            g_diff = self._g(a.k_bt, p_b_pa - (ps - band) - a.params.check_valve_cracking_pa) if sw > 0.0 else 0.0
            g_tank = self._g(a.k_bt, p_b_pa - pt) if sw < 1.0 else 0.0
            diff_share = sw * g_diff / (sw * g_diff + (1.0 - sw) * g_tank) if sw > 0.0 else 0.0
            q_pump = q_in - diff_share * q_out
            limited = q_pump > a.pump_max_flow_m3s
            p_p = ps - band * max(0.0, min(1.0, q_pump / a.pump_max_flow_m3s))
            if sw >= 1.0:
                g_out = self._g(a.k_bt, p_b_pa - p_p - a.params.check_valve_cracking_pa)
            elif sw <= 0.0:
                g_out = g_tank
            else:
                g_out = sw * self._g(a.k_bt, p_b_pa - p_p - a.params.check_valve_cracking_pa) + (1.0 - sw) * g_tank
            if limited:                               # the pump cannot fill A: the meter-out edge sets the speed
                x = q_out / g_out
                du_dv = self.u_full_v * ab / g_out
            else:
                g_in = self._g(a.k_pa, p_p - p_a_pa)
                x = (q_in + q_out) / (g_in + g_out)
                du_dv = self.u_full_v * (aa + ab) / (g_in + g_out)
        else:
            q_in = ab * v_mps + cb
            q_out = aa * v_mps - ca
            limited = q_in > a.pump_max_flow_m3s
            p_p = ps - band * max(0.0, min(1.0, q_in / a.pump_max_flow_m3s))
            g_out = self._g(a.k_at, p_a_pa - pt)
            if limited:                               # the pump cannot fill B: the meter-out edge sets the speed
                x = -q_out / g_out
                du_dv = self.u_full_v * aa / g_out
            else:
                g_in = self._g(a.k_pb, p_p - p_b_pa)
                x = -(q_in + q_out) / (g_in + g_out)
                du_dv = self.u_full_v * (aa + ab) / (g_in + g_out)
        return FlowCommand(max(-1.0, min(1.0, x)) * self.u_full_v, du_dv, limited)

    def _opening_dynamic(self, q_m: float, v_mps: float, p_a_meas_pa: float, force_n: float) -> FlowCommand:
        """Opening (v > 0: meter-in P->B, meter-out A->T, one spool opening x for both edges) with the chamber
        pressures planned by their own dynamics, not as the steady split: the cylinder force F(t) the motion needs
        fixes p_B = (p_A A_A - F) / A_B, and the two mass balances of the plant's model (clamp_plant.hydraulics)

            x G_AT(p_A) + C_A dp_A/dt = A_A v                       (C = V / beta; A compressed by the motion)
            x G_PB(p_B) - C_B dp_B/dt = A_B v,   dp_B/dt = (A_A dp_A/dt - dF/dt) / A_B

        are solved each tick for (x, dp_A/dt) and p_A integrated: the valve that gives v_set while the pressures
        move the way the load lets them. Where it matters, the easing: the clamp load handed from A to B in ~0.1 s
        (p_A 93 -> 37 bar) decompresses chamber A's ~37 l at the closed position by more oil than the motion moves
        (C_A dp_A/dt ~ -17 l/s against A_A v = 11 l/s); the steady split's rate, low-passed, met it late and one
        opening for the sum of both edges' flows split it wrongly: the crosshead sagged 0.5 -> 0.4 m/s and
        overshot after the release (docs/hydraulic_control.md). The planned p_A is pulled towards the measured one at
        ``correction_hz`` (what the model lacks, slowly); dF/dt is low-passed with the spool's time constant (the
        clamp load follows the 0.49 mm steps of the measured position). The opening commanded leads the planned one
        by ``plan_lead_s`` (x + lead dx/dt, the rate low-passed over 3 ms): the spool lag, the I/O delay and that low
        pass (easing, 0 t, 100 / 60 %, nominal and the split-A twin, 5-30 Hz ripple: 17.8-20.2 mm/s without the
        lead; 3.8-7.8 with 15 ms, 5.5-8.6 with 20 ms; 13-22 with 25-40 ms)."""
        a = self.actuator
        aa, ab = self.area_a_m2, self.area_b_m2
        dt = self.sample_time_s
        ps, pt = a.supply_pressure_pa, a.tank_pressure_pa
        if self._dyn is None:
            self._dyn = [float(p_a_meas_pa), float(force_n), 0.0, math.nan, 0.0]   # p_A, F, dF/dt, x, dx/dt
        d = self._dyn
        d[2] += self._comp_gain * ((force_n - d[1]) / dt - d[2])
        d[1] = force_n
        f_dot = d[2]
        v_a, v_b = a.chamber_volumes_m3(q_m)
        c_a, c_b = v_a / a.beta, v_b / a.beta
        p_a = d[0]
        p_b = (p_a * aa - force_n) / ab
        q_pump = ab * v_mps
        limited = q_pump > a.pump_max_flow_m3s
        p_p = ps - a.params.compensator_band_pa * max(0.0, min(1.0, q_pump / a.pump_max_flow_m3s))
        g_a = self._g(a.k_at, p_a - pt)
        g_b = self._g(a.k_pb, p_p - p_b)
        k = c_b * aa / ab
        det = g_a * k + c_a * g_b
        rhs_b = ab * v_mps - c_b * f_dot / ab
        x = (aa * v_mps * k + c_a * rhs_b) / det
        pa_dot = (g_b * aa * v_mps - g_a * rhs_b) / det
        p_a += pa_dot * dt
        p_a += self._dyn_gain * (p_a_meas_pa - p_a)
        d[0] = min(max(p_a, a.floor), a.params.relief_pressure_pa)
        du_dv = self.u_full_v * (aa * k + c_a * ab) / det
        if not math.isfinite(d[3]):
            d[3] = x
        d[4] += min(1.0, dt / _LEAD_FILTER_S) * ((x - d[3]) / dt - d[4])
        d[3] = x
        x = x + self.plan_lead_s * d[4]
        return FlowCommand(-max(-1.0, min(1.0, x)) * self.u_full_v, du_dv, limited)

    def _slope(self, q_m, p_a_pa, p_b_pa, differential_on, closing) -> float:
        a = self.actuator
        ps, pt = a.supply_pressure_pa, a.tank_pressure_pa
        if closing:
            g_in = self._g(a.k_pa, ps - p_a_pa)
            g_out = self._g(a.k_bt, (p_b_pa - ps - a.params.check_valve_cracking_pa) if differential_on
                            else p_b_pa - pt)
        else:
            g_in = self._g(a.k_pb, ps - p_b_pa)
            g_out = self._g(a.k_at, p_a_pa - pt)
        return self.u_full_v * (self.area_a_m2 + self.area_b_m2) / (g_in + g_out)


class HighPass1:
    """First-order high pass s / (s + w) (backward Euler): y_k = a (y_{k-1} + x_k - x_{k-1}), a = 1 / (1 + w T)."""

    def __init__(self, corner_hz: float, sample_time_s: float):
        if not (math.isfinite(corner_hz) and corner_hz > 0.0):
            raise ControllerError(f"controller parameter 'fv_force_hp_hz' = {corner_hz!r} must be > 0")
        self.a = 1.0 / (1.0 + 2.0 * math.pi * corner_hz * sample_time_s)
        self._x = None
        self._y = 0.0

    def reset(self, x: float | None = None):
        self._x = x
        self._y = 0.0

    def step(self, x: float) -> float:
        if self._x is None:
            self._x = x
        self._y = self.a * (self._y + x - self._x)
        self._x = x
        return self._y

    @staticmethod
    def transfer_function(corner_hz: float, sample_time_s: float):
        """(b, a) in descending powers of z of :meth:`step`: a (z - 1) / (z - a)."""
        a = 1.0 / (1.0 + 2.0 * math.pi * corner_hz * sample_time_s)
        return [a, -a], [1.0, -a]


class StepPosition:
    """Position between the ADC steps: at each change of the quantized measurement the true position is the
    threshold between the two levels (the midpoint: the ADC rounds), known to a few um; in between it is dead
    reckoned with the velocity set point (a flow valve at low speed delivers it closely), kept within half a step
    of the reading. For the final positioning, where the 0.49 mm step of the 12-bit position ADC is as large as the
    lock tolerance (1.0 +- 0.25 mm)."""

    def __init__(self, sample_time_s: float):
        self.sample_time_s = float(sample_time_s)
        self.reset(math.nan)

    def reset(self, q_m: float):
        self._reading = q_m
        self._q = q_m
        self._half_step = math.nan

    def step(self, q_meas_m: float, v_set_mps: float) -> float:
        """The estimate at this tick from the reading and the set point of the previous tick."""
        if not math.isfinite(self._reading):
            self.reset(q_meas_m)
            return q_meas_m
        if q_meas_m != self._reading:
            step = abs(q_meas_m - self._reading)
            if not step > 2.0 * (self._half_step if math.isfinite(self._half_step) else math.inf):
                self._half_step = 0.5 * step              # one level (a jump of more is a fast motion)
            self._q = 0.5 * (q_meas_m + self._reading) if step <= 2.0 * self._half_step + 1e-12 else q_meas_m
            self._reading = q_meas_m
        else:
            self._q += v_set_mps * self.sample_time_s
        h = self._half_step
        if math.isfinite(h):
            self._q = min(q_meas_m + h, max(q_meas_m - h, self._q))
        return self._q


def scheduled_kp(loop_gain: float, du_dv: float, kp_min: float, kp_max: float) -> float:
    """The velocity PI's Kp [V/(m/s)] for the valve's inverse flow gain du/dv at the operating point: the open-loop
    DC gain Kp dv/du stays ``loop_gain`` (the one schedule of the controller and of loop_analysis)."""
    return min(kp_max, max(kp_min, loop_gain * du_dv))


class MotionWitness:
    """Evidence that the crosshead moves which the position sensor does not give: the chambers' mass balances.

    The valve command sent (delayed by the I/O delay, through the spool's first-order lag: the spool opening x)
    and the measured chamber pressures give each chamber's net flow through the metering edges (the plant's own
    orifice law, clamp_plant.hydraulics.orifice_flow; closing x > 0: P->A and B->T, opening x < 0: P->B and A->T,
    the pump line at the supply setting less the compensator droop). Oil that enters a chamber and does not show
    as its pressure rise (V / beta dp, the oil column's compressibility) moved the piston:

        A:  A_A dq = C_A dp_A - Q_A,net dt        B:  A_B dq = Q_B,net dt - C_B dp_B        (C = V / beta)

    (dV_A/dt = -A_A v, dV_B/dt = A_B v). Both are summed from an anchor; the displacement both chambers agree on
    (the smaller, same sign; a cavitating A or a relief flow makes its own chamber's figure too small, never
    too large) is the witness's. Once it reaches ``displacement_m`` (over at least ``_WITNESS_MIN_WINDOW_S``) the position reading's change since the
    anchor is compared: less than ``_FREEZE_SHOWN_FRACTION`` of it (and of the reference's direction) -> frozen;
    else the anchor moves on. A crosshead that truly stands (an obstacle, a stall) turns the valve's flow into
    pressure, which the balance subtracts: no evidence. Judged only while the reference asks for at least
    ``min_reference_mps`` (where the valve is nearly closed the model's flow error would add up over a stand
    still) and without the differential (B's edge then goes to the unmeasured pump line: above 0.3 m/s the
    supervisor's speed rule is there)."""

    def __init__(self, actuator: HydraulicActuator, sample_time_s: float, displacement_m: float,
                 min_reference_mps: float, delay_ticks: int = 2):
        self.actuator = actuator
        self.sample_time_s = float(sample_time_s)
        self.displacement_m = float(displacement_m)
        self.min_reference_mps = float(min_reference_mps)
        self._gain = min(1.0, self.sample_time_s / actuator.params.spool_time_constant_s)
        self._sent = [0.0] * (max(0, int(delay_ticks)) + 1)
        self.reset(math.nan)

    def reset(self, q_m: float):
        self._x = 0.0
        self._sent = [0.0] * len(self._sent)
        self._anchor = None          # (q_meas, p_A, p_B) at the window's start
        self._dq = [0.0, 0.0]        # A's and B's displacement since the anchor [m]

    def _restart(self, q_m, p_a, p_b):
        self._anchor = (q_m, p_a, p_b)
        self._dq = [0.0, 0.0]
        self._ticks = 0

    def step(self, valve_sent_v: float, q_meas_m: float, p_a_pa: float, p_b_pa: float, v_ref_mps: float,
             differential_on: bool) -> float:
        """One tick; ``valve_sent_v`` the command sent on the previous tick. Returns the displacement [m] the
        pressures show while the reading shows less than a quarter of it (the frozen sensor), else 0."""
        a = self.actuator
        dt = self.sample_time_s
        sent = self._sent
        sent.append(float(valve_sent_v))
        u = sent.pop(0)
        self._x += self._gain * (max(-1.0, min(1.0, u / a.full_opening_v)) - self._x)
        if abs(v_ref_mps) < self.min_reference_mps or differential_on or self._anchor is None:
            self._restart(q_meas_m, p_a_pa, p_b_pa)
            return 0.0
        x = self._x
        ps, pt = a.supply_pressure_pa, a.tank_pressure_pa
        band, q_max = a.params.compensator_band_pa, a.pump_max_flow_m3s
        if x >= 0.0:              # P->A, B->T
            q_in = orifice_flow(a.k_pa, x, max(ps - p_a_pa, 0.0), a.dp_lam2)
            p_p = ps - band * min(1.0, q_in / q_max)
            q_a = min(q_max, orifice_flow(a.k_pa, x, max(p_p - p_a_pa, 0.0), a.dp_lam2))
            q_b = -orifice_flow(a.k_bt, x, max(p_b_pa - pt, 0.0), a.dp_lam2)
        else:                     # P->B, A->T
            q_in = orifice_flow(a.k_pb, -x, max(ps - p_b_pa, 0.0), a.dp_lam2)
            p_p = ps - band * min(1.0, q_in / q_max)
            q_b = min(q_max, orifice_flow(a.k_pb, -x, max(p_p - p_b_pa, 0.0), a.dp_lam2))
            q_a = -orifice_flow(a.k_at, -x, max(p_a_pa - pt, 0.0), a.dp_lam2)
        v_a, v_b = a.chamber_volumes_m3(q_meas_m)
        q0, pa0, pb0 = self._anchor
        # the compressibility terms from the anchor (a difference of measured pressures: no differentiated noise)
        self._dq[0] += -q_a * dt / a.area_a_m2
        self._dq[1] += q_b * dt / a.area_b_m2
        da = self._dq[0] + v_a / a.beta * (p_a_pa - pa0) / a.area_a_m2
        db = self._dq[1] - v_b / a.beta * (p_b_pa - pb0) / a.area_b_m2
        d = 0.0 if da * db <= 0.0 else math.copysign(min(abs(da), abs(db)), da)
        self._ticks += 1
        if abs(d) < self.displacement_m or self._ticks * dt < _WITNESS_MIN_WINDOW_S:
            return 0.0
        shown = q_meas_m - q0
        self._restart(q_meas_m, p_a_pa, p_b_pa)
        if d * v_ref_mps > 0.0 and shown * d < _FREEZE_SHOWN_FRACTION * d * d:
            return d
        return 0.0


class ForceObserver:
    """The crosshead's speed and position after the position sensor failed, from the measured cylinder force and the
    rigid-body model (eq. 4.3 reduced model, controller.Feedforward: F_q = M(q) a + C(q) v^2 + c1 v + F0(q) = -F_cyl):

        a = -(F_meas + F_q(q, v, 0)) / M(q),   v += a T,   q += v T

    started at the last tick whose reading still moved (the freeze's start; a ring of the last ``history`` ticks'
    reading, speed estimate and force) with the speed estimate of that tick, and run over the ticks since up to now:
    the freeze is detected 15-46 ms after it starts, the estimate then already decayed. No valve model and no
    position sensor; its error is the force model's (friction, mass: 5 % of the mass is 5 % of the speed lost)."""

    def __init__(self, force_model, sample_time_s: float, history: int = 200):
        self.force_model = force_model
        self.sample_time_s = float(sample_time_s)
        self._ring = []
        self._n = int(history)
        self.v = math.nan
        self.q = math.nan

    def record(self, q_meas_m: float, v_est_mps: float, force_n: float):
        ring = self._ring
        ring.append((q_meas_m, v_est_mps, force_n))
        if len(ring) > self._n:
            del ring[0]

    def _accel(self, q, v, force_n):
        # F_cyl = -F_q(q, v, a) (eq. 4.3; F_cyl > 0 pushes the closing, v < 0): a = -(F_cyl + F_q(q, v, 0)) / M
        f_q0 = self.force_model.terms(q, v, 0.0, False).force_n
        m = self.force_model.terms(q, v, 1.0, False).force_n - f_q0
        return -(force_n + f_q0) / m if m > 0.0 else 0.0

    def start(self):
        """Reconstruct (v, q) now from the ring: from the last tick whose reading differed from the one before."""
        ring = self._ring
        k0 = len(ring) - 1
        while k0 > 0 and ring[k0][0] == ring[k0 - 1][0]:
            k0 -= 1
        q, v = ring[k0][0], ring[k0][1]
        dt = self.sample_time_s
        for _, _, f in ring[k0 + 1:]:
            v += self._accel(q, v, f) * dt
            q += v * dt
        self.q, self.v = q, v
        return k0

    def step(self, force_n: float):
        dt = self.sample_time_s
        self.v += self._accel(self.q, self.v, force_n) * dt
        self.q += self.v * dt
        return self.v


class FlowValveController:
    """``FlowValveController(params, flow_ff, force_model=None)``; ``step(t_s, q, reference, p_a_pa, p_b_pa)``.

    ``flow_ff``: :class:`FlowFeedforward`; ``force_model``: eq. 4.3 feed-forward (controller.Feedforward) whose
    force is the cylinder force the motion needs (compressibility flow; None: without it)."""

    uses_pressures = True

    def __init__(self, params, flow_ff: FlowFeedforward, force_model=None, spec=None):
        self.params = params
        p = params
        self.flow_ff = flow_ff
        flow_ff.dynamic_plan = bool(p.fv_dynamic_pressure_plan)
        flow_ff.plan_lead_s = float(p.fv_plan_lead_s)
        self.force_model = force_model
        self.spec = spec                 # machine spec of the clamp-load model (None: no clamp load in the FF)
        self.clamp_model = None
        self.area_a_m2, self.area_b_m2 = flow_ff.area_a_m2, flow_ff.area_b_m2
        self.estimator = make_estimator(p.estimator, p.sample_time_s, p.stork_position_hz, p.stork_velocity_hz,
                                        p.svf_hz, p.svf_damping)
        self.supervisor = Supervisor(p.supervisor_limits())
        self.velocity_gains = PidGains(kp=p.fv_kp_min_v_per_mps, tau_i=p.fv_tau_i_s, u_max=p.u_max_v,
                                       anti_windup=p.anti_windup, tt=p.tt_s)
        self.velocity_pid = Pid(self.velocity_gains)
        self._position_gains = {opening: p.position_gains(opening=opening) for opening in (False, True)}
        self._position_i = 0.0       # the position loop's integral [m/s]
        self.force_hp = HighPass1(p.fv_force_hp_hz, p.sample_time_s)
        self._decay = math.exp(-p.sample_time_s / p.soft_stop_tau_s)
        self._initialised = False
        self._last_valve_v = 0.0
        self._standstill_s = 0.0
        self._stop_v = None          # the braking set point after a stop (None: not braking yet)
        self._stop_hold = False
        self.step_position = StepPosition(p.sample_time_s)
        self._last_v_set = 0.0
        self._ramp = None            # open-loop ramp to 0 V: [start valve, ticks done]
        self._static_v = 0.0         # a stop's command without the force high pass
        self._last_damp_v = 0.0      # the force high pass's part of the last command
        self.pump_limited_ticks = 0
        self._phase = ''
        self._hold = False           # the lock hold (its own velocity-loop gain)
        self._last_switch = None     # the feed-forward's changeover state and du/dv of the last tick
        self._last_du_dv = 0.0
        self._last_u_ff = 0.0
        self._diff_held = False      # the differential kept on after the reference dropped it (:meth:`_differential`)
        act = flow_ff.actuator
        self._pump_cap_mps = act.pump_max_flow_m3s / act.area_a_m2    # closing without the differential
        self.fault_observer = (ForceObserver(force_model, p.sample_time_s)
                               if force_model is not None and p.fv_fault_stop_decel_mps2 > 0.0 else None)
        self._fault_braking = None   # the sensor-fault brake: None before it, True braking, False handed to the null law
        self.motion_witness = (MotionWitness(act, p.sample_time_s, p.fv_freeze_displacement_m,
                                             p.fv_freeze_min_reference_mps)
                               if p.fv_freeze_displacement_m > 0.0 else None)

    # ---- state ------------------------------------------------------------------------------
    def reset(self, position_m: float):
        self.estimator.reset(float(position_m))
        self.velocity_pid.reset()
        self._position_i = 0.0
        self.force_hp.reset()
        self.flow_ff.reset()
        self._last_valve_v = 0.0
        self._standstill_s = 0.0
        self._stop_v = None
        self._stop_hold = False
        self.step_position.reset(float(position_m))
        self._last_v_set = 0.0
        self._ramp = None
        if self.motion_witness is not None:
            self.motion_witness.reset(float(position_m))
        self._initialised = True

    def reset_stop(self, t_s: float, position_m: float):
        self._ramp = None
        self._stop_v = None
        self._stop_hold = False
        self._standstill_s = 0.0
        self._fault_braking = None
        return self.supervisor.reset_stop(int(round(t_s / self.params.sample_time_s)), t_s, position_m)

    @property
    def stopped(self) -> bool:
        return self.supervisor.stopped

    @property
    def last_valve_v(self) -> float:
        return self._last_valve_v

    # ---- one tick ---------------------------------------------------------------------------
    def step(self, t_s: float, measured_position_m: float, reference, p_a_pa: float, p_b_pa: float) -> Command:
        p = self.params
        dt = p.sample_time_s
        q = float(measured_position_m)
        if not math.isfinite(q):
            raise ControllerError(f'measured_position_m = {measured_position_m!r} must be finite')
        if not (math.isfinite(p_a_pa) and math.isfinite(p_b_pa)):
            raise ControllerError(f'the flow-valve controller needs the measured chamber pressures, got p_A = '
                                  f'{p_a_pa!r}, p_B = {p_b_pa!r} Pa (actuator hydraulic on a plant without them?)')
        phase, v_ref, a_ref, differential_on, target, has_target = reference_terms(reference)
        if not self._initialised:
            self.reset(q)
        v_est = self.estimator.step(q)
        # the lock hold, and any reference that stands at its position target (the settled opening): the hold's gain;
        # not while the hold's reference still moves (profile d_lock_law_end: the lock law in the hold runs at the loop
        # gain, as in the clamping before it)
        self._hold = (phase == 'hold' and v_ref == 0.0) or (p.fv_settle_uses_hold_gain and has_target and v_ref == 0.0)
        self._phase = phase
        q_fine = self.step_position.step(q, self._last_v_set)
        force = p_a_pa * self.area_a_m2 - p_b_pa * self.area_b_m2           # eq. 2.5, measured pressures
        u_damp = -p.fv_force_feedback_v_per_n * self.force_hp.step(force)
        tick = int(round(t_s / dt))
        if self.fault_observer is not None and not self.supervisor.stopped:
            self.fault_observer.record(q, v_est, force)
        events = self.supervisor.step(tick, t_s, dt, q, v_est, v_ref, phase, force)
        if self.motion_witness is not None and not self.supervisor.stopped:
            # the frozen sensor below the supervisor's 0.3 m/s: the chambers' mass balances show a motion the
            # reading does not (MotionWitness)
            # (B into the pump line while the feed-forward's model of the changeover is not back at the tank)
            diff = self._last_switch is not None and self._last_switch > _WITNESS_SWITCH_OFF
            moved = self.motion_witness.step(self._last_valve_v, q, p_a_pa, p_b_pa, v_ref, diff)
            if moved != 0.0:
                events = tuple(events) + self.supervisor.trip('sensor_fault', tick, t_s, q, moved)
        segment = segment_for(phase, q, p.mold_protection_start_m)

        if self.supervisor.stopped:
            return self._stop_step(q, v_est, p_a_pa, p_b_pa, u_damp, segment, events)
        if p.hold_valve_zero and phase in _ZERO_VALVE_PHASES and not has_target:
            return self._decay_step(v_est, segment, events, False, differential_on)
        v_set = v_ref
        # in the hold the position loop starts where the reference stands: while the lock law still moves it (profile
        # d_lock_law_end) the approach is the clamping's, with no position loop (an integral built over the law's
        # ~0.1 s pulled the lock to 0.65-0.92 mm in the closing's 0.3 s hold)
        if has_target and not (phase == 'hold' and v_ref != 0.0):
            # while the reference moves towards the target its final law is the position loop's P part (v_ref =
            # k (q_target - q)); a flow valve follows v_set, so a second P term would jump v_set where the target
            # appears (0.2 -> 0.31 m/s at the opening: an overshoot of the open position). There only the integral
            # of the position table (kx / tau_i) is added, from 0; once the reference stands (v_ref = 0: the lock
            # hold, the settled opening) the P term kx (q_target - q) acts too. Limited to position_v_max_mps
            gains = self._position_gains[phase == 'opening']
            error = float(target) - q_fine
            ki = gains.kp / gains.tau_i if gains.has_integral else 0.0
            v_max = gains.u_max
            self._position_i = min(v_max, max(-v_max, self._position_i + ki * error * dt))
            v_pos = self._position_i + (gains.kp * error if v_ref == 0.0 else 0.0)
            v_set = v_ref + min(v_max, max(-v_max, v_pos))
        else:
            self._position_i = 0.0
        v_set = self._zone_clip(q, v_set, phase)
        differential_on = self._differential(phase, differential_on, v_set + p.fv_ff_lead_s * a_ref)
        return self._loop_step(q, v_est, v_set, a_ref, p_a_pa, p_b_pa, u_damp, differential_on, segment, events,
                               False, self._clamp_load_n(phase, q, q_fine + p.fv_clamp_load_lead_s * v_set))

    def _differential(self, phase: str, asked: bool, v_mps: float) -> bool:
        """The differential circuit the controller switches: the reference's, except that in the closing phase it
        stays on after the reference drops it while the speed commanded is above what the pump delivers without it
        (``fv_diff_off_pump_fraction`` x Q_max / A_A; the pump's cap is 0.66 m/s on the nominal machine). Off above
        the cap, the pump cannot fill chamber A: A's pressure collapses, B's oil at the pump-line pressure pushes, and
        the crosshead surges into the mold-protection zone (q_dec1 0.85 -> 0.75 m on the split-A twin: its margin
        172 -> 2 mm, the stock switch at q_dec2 interrupting a deceleration at 0.7 m/s). At the cap itself (fraction
        1) the changeover still left a 0.03-0.05 m/s surge over the 0.64 m/s plateau, above the 0.68 m/s limit before
        the zone (stock margin 172 -> 43 mm, 15 t 21 mm); at 0.75 (off at 0.5 m/s, already in the deceleration to
        v_dk, B braking against the pump line meanwhile: ~110 bar to the relief, enough for its ~90 kN) the stock
        margins are 172 / 143 mm (0 / 15 t). Once off it stays off (one changeover)."""
        if phase != 'closing':
            self._diff_held = False
            return asked
        if asked:
            self._diff_held = True
            return True
        if self._diff_held and -v_mps > self.params.fv_diff_off_pump_fraction * self._pump_cap_mps:
            return True
        self._diff_held = False
        return False

    def _clamp_load_n(self, phase: str, q: float, q_load: float | None = None) -> float:
        """The clamp load G(q) [N] on the cylinder from the clamping phase on (feedforward.ClampLoadModel, the
        contact at clamp_contact_position_m, else where the clamping phase starts, as in the thesis controller; an
        opening that starts clamped knows it from the parameter): its pressure change is compressibility flow the
        feed-forward plans."""
        p = self.params
        if not p.clamp_ff or self.spec is None:
            return 0.0
        if phase in ('clamping', 'hold', 'easing', 'done'):
            if self.clamp_model is None and (phase == 'clamping' or p.clamp_contact_position_m > 0.0):
                from clamp_controller.feedforward import ClampLoadModel
                q_c = p.clamp_contact_position_m if p.clamp_contact_position_m > 0.0 else q - p.clamp_contact_margin_m
                self.clamp_model = ClampLoadModel(self.spec, q_c)
            return 0.0 if self.clamp_model is None else self.clamp_model.load_n(q if q_load is None else q_load)
        self.clamp_model = None
        return 0.0

    def _zone_clip(self, q: float, v_set: float, phase: str) -> float:
        """Closing inside a speed zone: |v_set| at most the zone limit less ``fv_zone_margin_mps``."""
        p = self.params
        if phase != 'closing' or v_set >= 0.0 or self.supervisor.die_kiss_detected:
            return v_set
        if q <= p.die_kiss_position_m + p.fv_zone_lead_m:
            return max(v_set, -(p.die_kiss_speed_mps - p.fv_zone_margin_mps))
        if q <= p.mold_protection_start_m + p.fv_zone_lead_m:
            return max(v_set, -(p.mold_protection_speed_mps - p.fv_zone_margin_mps))
        return v_set

    def _loop_step(self, q, v_est, v_set, a_set, p_a, p_b, u_damp, differential_on, segment, events, stopped,
                   clamp_load_n=0.0):
        p = self.params
        force_needed = math.nan
        if self.force_model is not None and p.fv_compressibility_ff:     # F_cyl = -F_q (eq. 4.3) + G(q)
            force_needed = -self.force_model.terms(q, v_set, a_set, differential_on).force_n + clamp_load_n
        # the dynamic plan is for the motion's opening (easing, opening); not after a stop, where the braking set point
        # starts from the estimated speed, positive where the crosshead rebounds off an obstacle (0 t: rest 0.154 ->
        # 0.205 s with it)
        self.flow_ff.dynamic_plan = bool(p.fv_dynamic_pressure_plan) and not stopped
        self.flow_ff.plan_lead_s = p.fv_easing_plan_lead_s if self._phase == 'easing' else p.fv_plan_lead_s
        ff = self.flow_ff.command(q, v_set + p.fv_ff_lead_s * a_set, p_a, p_b, differential_on, force_needed)
        if ff.pump_limited:
            self.pump_limited_ticks += 1
        # the lock hold: the crosshead stands within a few ADC steps of the target and each 0.49 mm step is a
        # +-40 mm/s pulse of the velocity estimate; through the full loop gain a 10 Hz ring of the nearly closed
        # valve's oil column (docs/hydraulic_control.md). There the flow feed-forward of the position loop's set
        # point does the positioning and the PI only trims (fv_hold_loop_gain, without the schedule's lower bound)
        if self._hold:
            kp = scheduled_kp(p.fv_hold_loop_gain, ff.du_dv, 0.0, p.fv_kp_max_v_per_mps)
        else:
            kp = scheduled_kp(p.fv_loop_gain, ff.du_dv, p.fv_kp_min_v_per_mps, p.fv_kp_max_v_per_mps)
        pid = self.velocity_pid
        pid.set_gains(self.velocity_gains.with_kp(kp))
        # the differential changeover changes the valve's flow gain (dv/du) within a few ticks: the PI's integral, a
        # speed correction in volts, is rescaled with du/dv so that it stays the same speed correction (kept in volts
        # it became a 0.05 m/s surge after the switch on the split-A twin, above the mold-protection limit)
        switch = self.flow_ff._switch
        if (pid.enabled and switch is not None and self._last_switch is not None and switch != self._last_switch
                and self._last_du_dv > 0.0):
            pid._integral *= min(5.0, max(0.2, ff.du_dv / self._last_du_dv))
        elif (p.fv_integral_follows_ff and pid.enabled and self._last_u_ff * ff.valve_v > 0.0
              and abs(ff.valve_v) > _FOLLOW_MIN_V and abs(self._last_u_ff) > _FOLLOW_MIN_V):
            # a flow-gain error (valve flow +-10 % of the model) is a relative error of the opening: the integral
            # built at one opening is that fraction of it, and follows the feed-forward's opening
            # (docs/hydraulic_control.md: the -10 % valve's die-kiss margin 12.7 -> 81 mm at the stock points)
            pid._integral *= min(1.05, max(0.95, ff.valve_v / self._last_u_ff))
        self._last_switch = switch
        self._last_du_dv = ff.du_dv
        self._last_u_ff = ff.valve_v
        u_off = ff.valve_v + u_damp
        error = v_est - v_set
        if not pid.enabled:
            pid.enable(self._last_valve_v, error, error, u_off)
        out = pid.step(error, p.sample_time_s, error, u_off)
        self._last_valve_v = out.command
        self._last_v_set = v_set
        self._last_damp_v = u_damp
        return Command(out.command, differential_on, v_est, out.command - ff.valve_v, ff.valve_v, events, v_set,
                       segment, stopped)

    def _decay_step(self, v_est, segment, events, stopped, differential_on=False) -> Command:
        self.velocity_pid.disable()
        self._position_i = 0.0
        self.flow_ff.reset()
        valve = self._last_valve_v * self._decay
        if abs(valve) < _VALVE_ZERO_SNAP_V:
            valve = 0.0
        self._last_valve_v = valve
        self._last_v_set = 0.0
        self._last_damp_v = 0.0
        return Command(valve, differential_on, v_est, valve, 0.0, events, 0.0, segment, stopped)

    # ---- open-loop stops ---------------------------------------------------------------------
    def safe_state_valve_v(self) -> float:
        """One tick of the open-loop ramp of the last command to 0 V (the watchdog's safe state,
        lockstep.ControllerStepper: no usable measurement): linear, over the time the last velocity set point
        needs to brake at ``fv_stop_decel_mps2`` (speed follows command: a planned deceleration; a ramp as long as
        the oil column's period leaves it little to ring), at least ``fv_open_loop_ramp_s``."""
        p = self.params
        if self._ramp is None:           # as long as the braking ramp of the last set point needs, at least the minimum
            t_ramp = max(p.fv_open_loop_ramp_s, abs(self._last_v_set) / p.fv_stop_decel_mps2)
            self._ramp = [self._last_valve_v - self._last_damp_v, 0, max(1, int(round(t_ramp / p.sample_time_s)))]
        start, n, n_ramp = self._ramp
        n += 1
        self._ramp[1] = n
        valve = 0.0 if n >= n_ramp else start * (1.0 - n / n_ramp)
        self._last_valve_v = valve
        return valve

    def safe_state_reset(self):
        self._ramp = None

    def _stop_step(self, q, v_est, p_a, p_b, u_damp, segment, events) -> Command:
        """A latched stop. Obstacle: the set point brakes from the estimated speed at the stop to 0 at
        ``fv_stop_decel_mps2`` with the loop closed; from then on the static command decays to 0 V (the centred spool
        blocks every edge: the trapped oil holds the crosshead) and the force high pass alone stays on the valve: it
        damps the oil column against the obstacle, which with the valve closed has only friction (a 16 Hz ring for
        0.7 s). Sensor fault (the position cannot be trusted): :meth:`_pressure_brake_step`."""
        p = self.params
        self._position_i = 0.0
        if self.supervisor.stop_reason == 'sensor_fault':
            return self._pressure_brake_step(q, v_est, p_a, p_b, u_damp, segment, events)
        if self._stop_hold:
            self.velocity_pid.disable()
            static = self._static_v * self._decay
            return self._damped_stop(0.0 if abs(static) < _VALVE_ZERO_SNAP_V else static, u_damp, v_est, segment,
                                     events)
        if self._stop_v is None:
            self._stop_v = v_est
        step = p.fv_stop_decel_mps2 * p.sample_time_s
        v = self._stop_v
        self._stop_v = 0.0 if abs(v) <= step else v - math.copysign(step, v)
        a_set = 0.0 if self._stop_v == 0.0 else -math.copysign(p.fv_stop_decel_mps2, v)
        cmd = self._loop_step(q, v_est, self._stop_v, a_set, p_a, p_b, u_damp, False, segment, events, True)
        if self._stop_v == 0.0:
            self._stop_hold = True
            self._static_v = cmd.valve_v - u_damp
        return cmd

    def _pressure_brake_step(self, q, v_est, p_a, p_b, u_damp, segment, events) -> Command:
        """Sensor-fault stop (the position cannot be trusted, the pressures can): the valve nulls the cylinder force
        against the static load, u = -k_s (F_meas - F_static(q)), plus the force high pass. On a flow valve this is
        acceleration feedback (F = M a + load): the speed decays with tau = k_s M dv/du (~75 ms at 1e-5 V/N, 38 t,
        0.2 (m/s)/V) whatever the speed was, with no speed or position signal; at rest it balances the chambers:
        where chamber A cavitated while B braked (meter-out braking on this 2:1 cylinder with a symmetric valve:
        p_B <= p_s/4 without cavitation), F < 0 opens P->A and B->T until the cavity is refilled and B vented,
        so B does not push the crosshead back onto A's cavity (what a centred spool does: the 75 mm rebound)."""
        p = self.params
        force = p_a * self.area_a_m2 - p_b * self.area_b_m2
        obs = self.fault_observer
        if obs is not None and self._fault_braking is not False:
            if self._fault_braking is None:
                obs.start()
                self._fault_braking = True
                self._fault_vent = None
                self._stop_v = obs.v
            else:
                obs.step(force)
            if self._fault_vent is None and abs(obs.v) <= p.fv_fault_vent_mps:
                self._fault_vent = -math.copysign(1.0, obs.v)      # the spool side that vents the braking chamber
                self._fault_vent_ticks = 0
            if self._fault_vent is not None:
                # the braking chamber (B closing, A opening) vented through the edge that brakes it, the other
                # chamber's cavity fed from the pump: at rest nothing pushes back
                braking_pa = p_b if self._fault_vent > 0.0 else p_a
                self._fault_vent_ticks += 1
                if braking_pa <= p.fv_fault_vent_end_pa or self._fault_vent_ticks * p.sample_time_s > _FAULT_VENT_MAX_S:
                    # the force high pass starts from the vented state: the venting's force step (the braking
                    # force gone in ~20 ms) through it is a command that re-pressurises the vented chamber
                    self.force_hp.reset(force)
                    u_damp = 0.0
                    self._fault_braking = False
                if self._fault_braking is not False:
                    self.velocity_pid.disable()
                    self._last_v_set = 0.0
                    return self._damped_stop(self._fault_vent * p.fv_fault_vent_v, 0.0, obs.v, segment, events)
            else:
                step = p.fv_fault_stop_decel_mps2 * p.sample_time_s
                v = self._stop_v
                self._stop_v = 0.0 if abs(v) <= step else v - math.copysign(step, v)
                a_set = 0.0 if self._stop_v == 0.0 else -math.copysign(p.fv_fault_stop_decel_mps2, v)
                return self._loop_step(obs.q, obs.v, self._stop_v, a_set, p_a, p_b, u_damp, False, segment, events,
                                       True)
        self.velocity_pid.disable()
        static = 0.0 if self.force_model is None else -self.force_model.terms(q, 0.0, 0.0, False).force_n
        u = -p.fv_fault_force_gain_v_per_n * (force - static)
        self._last_v_set = 0.0
        return self._damped_stop(u, u_damp, v_est, segment, events)

    def _damped_stop(self, static_v, u_damp, v_est, segment, events) -> Command:
        self._static_v = static_v
        valve = max(-self.params.u_max_v, min(self.params.u_max_v, static_v + u_damp))
        self._last_valve_v = valve
        self._last_damp_v = u_damp
        return Command(valve, False, v_est, u_damp, static_v, events, 0.0, segment, True)
