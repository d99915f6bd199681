"""Hydraulic actuator: proportional valve, cylinder chambers with oil compressibility, pump, differential.

The thesis models the actuator as a force gain (Fig 2-15, section 2.5.4) and recommends modelling the
hydraulic circuit (section 5.2.2). This module does that, from first principles:

Valve (section 2.5.2, Table 2-1): 4/3 critically lapped spool, opening x in [-1, 1] (x > 0: P->A and
B->T open, x < 0: P->B and A->T open, x = 0: every edge closed). Every edge is a turbulent metering orifice

    Q_edge = K_edge |x| g(dp),   g(dp) = dp / (dp^2 + dp_lam^2)^(1/4)  ->  sign(dp) sqrt(|dp|) for |dp| >> dp_lam

with K_edge = Q_nominal / sqrt(dp_nominal) (data sheet: flow per edge at 35 bar; the 5 bar figures of the
measurement sidecars agree with Q ~ sqrt(dp) to 0.1 %). g is smooth and has the finite slope
1/sqrt(dp_lam) at dp = 0 (a laminar region), so the ODE stays Lipschitz.
Spool: first-order lag dx/dt = (clip(u / u_full, -1, 1) - x) / tau_spool (the clip is the saturation; x
then never leaves [-1, 1]).

Chambers (A = piston side, drives closing; B = rod side). With the DESIGN.md conventions (closing = q
decreasing) V_A = V_dead_A + A_A (stroke - q), V_B = V_dead_B + A_B q, so dV_A/dt = -A_A v, dV_B/dt = A_B v.
Mass conservation with an effective bulk modulus beta (d rho / rho = dp / beta):

    dp_A/dt = beta / V_A (Q_in_A - dV_A/dt) = beta / V_A (Q_PA - Q_AT - Q_relief_A + A_A v)
    dp_B/dt = beta / V_B (Q_in_B - dV_B/dt) = beta / V_B (Q_PB - Q_BT - Q_relief_B - A_B v)

Pressures are gauge. Cavitation: the pressure that acts (flows, force, sensors) is max(p, p_floor), p_floor =
-0.9 bar gauge by default (above 0 bar absolute). The state itself keeps integrating the mass balance below
the floor, where it encodes the vapour cavity, V_cavity = (p_floor - p) V / beta: the cavity has to be refilled
before the pressure rises again. This keeps the right-hand side continuous (a hard cut of dp/dt at the floor
is discontinuous and stalls the variable-step reference integrators).

Pump line: pressure-compensated pump feeding a node of volume V_P (a state):

    Q_pump = Q_max clip((p_s - p_P) / dp_band, 0, 1)     (compensator: dead-head at p_s, full flow at p_s - band)
    dp_P/dt = beta / V_P (Q_pump - Q_PA - Q_PB + Q_diff - Q_relief_P)

so the supply sits at p_s (minus the small droop) while the demand is below Q_max and falls when the demand
exceeds it: the speed is then set by the pump flow (Q_max / A_A, or Q_max / (A_A - A_B) with the differential).

Differential circuit (section 2.5.3, Fig 2-14): with differential_on the B->T edge discharges into the pump
line through a check valve (cracking pressure dp_c) instead of the tank:
Q_BT = K_BT x g(max(p_B - p_P - dp_c, 0)), which enters the pump-line balance as Q_diff.

Force (eq. 2.5): F_cyl = p_A A_A - p_B A_B (gauge pressures, > 0 pushes towards closing).
Port relief valves (A, B, pump line -> tank): Q = Q_max (p - p_relief) / dp_override for p > p_relief.
An energy state integrates the pump's hydraulic power p_P Q_pump (gauge) for the energy bookkeeping.

Differential changeover (`differential_changeover_time_constant_s` tau_c, default 0): the circuit does not
switch the B discharge at once; a changeover state s in [0, 1] (1: into the pump line) lags the command,
ds/dt = (differential_on - s) / tau_c (the spool's first-order lag, for the changeover valve), and the B->T
edge's flow goes a fraction s into the pump line (through the check valve), 1 - s to the tank. tau_c = 0: the
edge follows differential_on at once and s is not used (the model without the changeover, sample for sample).

Cross-port leakage (`leakage_conductance_m3_per_s_pa` G, default 0): laminar flow past the piston seal from A to
B, Q_leak = G (p_A - p_B); it leaves the A balance and enters the B balance,
dp_A/dt = beta / V_A (... - Q_leak), dp_B/dt = beta / V_B (... + Q_leak). A leakage coefficient is the
classical damping of the valve-controlled cylinder's oil column (it adds to the valve's flow-pressure
coefficient). G = 0: the terms are not evaluated (the model without leakage, sample for sample).

State layout (`state_names`): spool [-], p_a_pa, p_b_pa, p_pump_pa (gauge), w_pump_j, changeover [-].

The code of these equations is `clamp_plant.kernel.hydraulic_rhs`, on the flattened parameters
`HydraulicActuator.flat` (the plant kernel's 1 kHz path); `force` and `operating_point` call it.
"""
from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, fields

from .actuators import Actuator
from .dynamics import Q_MIN_M
from .errors import PlantError
from .kernel import FLAT_PARAMETERS, hydraulic_rhs

ATMOSPHERIC_PA = 1.01325e5
BAR = 1.0e5
LPM = 1.0e-3 / 60.0
_ZEROS6 = (0.0,) * 6      # the derivative buffer of hydraulic_rhs (6 states)
_ZEROS9 = (0.0,) * 9      # its extra values

# The parameter table of this model: (name, type, default, unit, (low, high), description).
# `HydraulicParams` validates against it; the package params.py / the plant node can import it as is.
HYDRAULIC_PARAMETERS = (
    ('spool_time_constant_s', float, 0.010, 's', (1e-4, 0.2),
     'first-order lag of the spool behind u / u_full; a 2245 l/min (35 bar) pilot-operated valve reaches '
     '90 % of a full step in 20-40 ms (tau 10 ms, 2.3 tau = 23 ms)'),
    ('bulk_modulus_pa', float, 1.0e9, 'Pa', (1e8, 2.0e9),
     'effective bulk modulus of oil + hoses + entrained air (mineral oil alone 1.5-1.8e9 Pa)'),
    ('dead_volume_a_m3', float, 5.0e-3, 'm^3', (1e-5, 0.1),
     'oil volume of chamber A at q = stroke plus the A line (about 1 m of DN 80 pipe for 37 l/s at 7 m/s)'),
    ('dead_volume_b_m3', float, 3.0e-3, 'm^3', (1e-5, 0.1),
     'oil volume of chamber B at q = 0 plus the B line (half the flow of A: about 1 m of DN 60)'),
    ('pump_line_volume_m3', float, 10.0e-3, 'm^3', (1e-4, 0.2),
     'pump outlet to valve P port (about 3 m of DN 65 for 15 l/s), no accumulator'),
    ('compensator_band_pa', float, 3.0 * BAR, 'Pa', (0.1 * BAR, 20.0 * BAR),
     'pressure band of the compensator: dead-head at the supply setting, full flow this much below it '
     '(typical droop of a pressure-compensated pump; it also sets the pump-line time constant)'),
    ('laminar_dp_pa', float, 0.5 * BAR, 'Pa', (1.0e3, 5.0 * BAR),
     'regularisation of sqrt(dp) near 0: flow error < 0.3 % above 5 bar, bounds the ODE stiffness'),
    ('cavitation_pressure_pa', float, -0.9 * BAR, 'Pa gauge', (-ATMOSPHERIC_PA + 1.0, 0.0),
     'pressure floor of every node (gas release / vapour cavity); must stay above 0 bar absolute'),
    ('check_valve_cracking_pa', float, 0.5 * BAR, 'Pa', (0.0, 10.0 * BAR),
     'cracking pressure of the differential check valve (weakest standard spring, to waste little pressure)'),
    ('relief_pressure_pa', float, 250.0 * BAR, 'Pa gauge', (1.0 * BAR, 1000.0 * BAR),
     'port relief of A, B and the pump line to the tank; above every pressure in the recordings (max 222 bar) '
     'and at the end of the 0-250 bar sensor range'),
    ('relief_override_pa', float, 10.0 * BAR, 'Pa', (0.1 * BAR, 100.0 * BAR),
     'pressure rise over relief_pressure_pa at which a relief valve passes the pump flow'),
    ('holding_pressure_a_pa', float, 10.0 * BAR, 'Pa gauge', (0.0, 140.0 * BAR),
     'chamber A pressure of the initial rest state (B = A_A / A_B times it: zero net force); the recordings '
     'M01-M05 start at 10 / 20 bar'),
    ('differential_changeover_time_constant_s', float, 0.0, 's', (0.0, 0.5),
     'first-order time constant of the differential circuit moving the B->T discharge between tank and pump '
     'line (section 2.5.3); 0: at once (the switch within one tick). The recordings: ~0.05-0.06 s '
     '(reports/stock_replica/closed_loop/diagnosis.md, = the stock sidecar\'s tau_switch)'),
    ('leakage_conductance_m3_per_s_pa', float, 0.0, 'm^3/(s Pa)', (0.0, 1.0e-10),
     'laminar cross-port leakage past the piston seal, Q_leak = G (p_A - p_B) from A to B (damps the oil '
     'column); 0: a tight seal (the model without leakage, sample for sample); 1e-10 = 0.6 l/min per bar'),
)


@dataclass(frozen=True)
class HydraulicParams:
    """Parameters of `HydraulicActuator` (SI; ranges and reasons in `HYDRAULIC_PARAMETERS`)."""

    spool_time_constant_s: float = 0.010
    bulk_modulus_pa: float = 1.0e9
    dead_volume_a_m3: float = 5.0e-3
    dead_volume_b_m3: float = 3.0e-3
    pump_line_volume_m3: float = 10.0e-3
    compensator_band_pa: float = 3.0 * BAR
    laminar_dp_pa: float = 0.5 * BAR
    cavitation_pressure_pa: float = -0.9 * BAR
    check_valve_cracking_pa: float = 0.5 * BAR
    relief_pressure_pa: float = 250.0 * BAR
    relief_override_pa: float = 10.0 * BAR
    holding_pressure_a_pa: float = 10.0 * BAR
    differential_changeover_time_constant_s: float = 0.0
    leakage_conductance_m3_per_s_pa: float = 0.0

    def __post_init__(self):
        table = {row[0]: row for row in HYDRAULIC_PARAMETERS}
        for f in fields(self):
            name, _, _, unit, (low, high), _ = table[f.name]
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PlantError(f'hydraulics.{name} must be a finite number [{unit}], got {value!r}')
            if not low <= value <= high:
                raise PlantError(f'hydraulics.{name} must be in [{low:g}, {high:g}] {unit}, got {value:g}')
            object.__setattr__(self, f.name, float(value))


@dataclass(frozen=True)
class HydraulicOperatingPoint:
    """Every flow and pressure at one state (diagnostics; the same function as the right-hand side)."""

    spool: float
    p_a_pa: float
    p_b_pa: float
    p_pump_pa: float
    q_pa_m3s: float       # P -> A
    q_at_m3s: float       # A -> T
    q_pb_m3s: float       # P -> B
    q_bt_m3s: float       # B out of the B->T edge (to the tank, or into the pump line with the differential)
    q_pump_m3s: float
    q_relief_m3s: float   # sum of the three relief valves
    cylinder_force_n: float
    pump_power_w: float   # p_P Q_pump (gauge)


def orifice_flow(k: float, opening: float, dp: float, dp_lam2: float) -> float:
    """Q = k opening dp / (dp^2 + dp_lam^2)^(1/4): turbulent orifice with a smooth laminar core."""
    return k * opening * dp / math.sqrt(math.sqrt(dp * dp + dp_lam2))


class HydraulicActuator(Actuator):
    """Valve + cylinder + pump + differential circuit, as the plant's actuator (see the module docstring)."""

    name = 'hydraulic'
    n_states = 6
    state_names = ('spool', 'p_a_pa', 'p_b_pa', 'p_pump_pa', 'w_pump_j', 'changeover')
    zero_volt_meaning = ('spool centred: every valve edge closed (critically lapped, no leakage), the crosshead '
                         'is held by the trapped, compressed oil in A and B')

    def __init__(self, spec, params: HydraulicParams | None = None):
        p = params if params is not None else HydraulicParams()
        if not isinstance(p, HydraulicParams):
            raise PlantError(f'params must be a HydraulicParams, got {type(p).__name__}')
        cyl, hyd = spec.cylinder, spec.hydraulics
        self.params = p
        self.area_a_m2 = cyl.area_a_m2
        self.area_b_m2 = cyl.area_b_m2
        self.stroke_m = cyl.stroke_m
        self.full_opening_v = cyl.input_limit_v
        self.supply_pressure_pa = hyd.supply_pressure_pa
        self.pump_max_flow_m3s = hyd.pump_max_flow_m3s
        self.tank_pressure_pa = hyd.tank_pressure_pa
        if p.relief_pressure_pa <= self.supply_pressure_pa:
            raise PlantError(f'hydraulics.relief_pressure_pa ({p.relief_pressure_pa:g} Pa) must exceed the supply '
                             f'pressure ({self.supply_pressure_pa:g} Pa)')
        if p.holding_pressure_a_pa * self.area_a_m2 / self.area_b_m2 >= p.relief_pressure_pa:
            raise PlantError('hydraulics.holding_pressure_a_pa: the B holding pressure A_A/A_B times it reaches '
                             'relief_pressure_pa')
        if p.dead_volume_b_m3 + self.area_b_m2 * Q_MIN_M <= 0.0:
            raise PlantError(f'hydraulics.dead_volume_b_m3 ({p.dead_volume_b_m3:g} m^3) leaves no oil in B at the '
                             f'end of the assembled range q = {Q_MIN_M} m')
        if self.tank_pressure_pa >= self.supply_pressure_pa:
            raise PlantError('hydraulics.tank_pressure_bar must be below hydraulics.supply_pressure_bar')
        root = math.sqrt(hyd.valve_nominal_dp_pa)
        k = {edge: q / root for edge, q in hyd.valve_nominal_flow_m3s.items()}   # Q = K sqrt(dp)
        self.k_pa, self.k_at, self.k_pb, self.k_bt = k['P_A'], k['A_T'], k['P_B'], k['B_T']
        self.inv_tau = 1.0 / p.spool_time_constant_s
        self.beta = p.bulk_modulus_pa
        self.dp_lam2 = p.laminar_dp_pa ** 2
        self.floor = p.cavitation_pressure_pa
        self.relief_gain = self.pump_max_flow_m3s / p.relief_override_pa
        self.inv_band = 1.0 / p.compensator_band_pa
        self.check_valve_cracking_pa = p.check_valve_cracking_pa
        self.relief_pressure_pa = p.relief_pressure_pa
        self.dead_volume_a_m3 = p.dead_volume_a_m3
        self.dead_volume_b_m3 = p.dead_volume_b_m3
        self.pump_line_volume_m3 = p.pump_line_volume_m3
        tc = p.differential_changeover_time_constant_s
        self.inv_tau_changeover = 1.0 / tc if tc > 0.0 else 0.0      # 0: the switch at once (kernel)
        self.leakage_conductance_m3_per_s_pa = p.leakage_conductance_m3_per_s_pa
        self.flat = array('d', [getattr(self, name) for name in FLAT_PARAMETERS])   # what the kernel reads

    # -- interface -------------------------------------------------------------------------------------
    def initial_state(self, q: float, v: float) -> list:
        """Rest with the spool centred: A at holding_pressure_a_pa, B at A_A/A_B times it (zero net force),
        the pump line dead-headed at the supply pressure, the differential changeover at the tank (off). (For
        v != 0 the same pressures are used: the state is then not a steady one.)"""
        p_a = self.params.holding_pressure_a_pa
        return [0.0, p_a, p_a * self.area_a_m2 / self.area_b_m2, self.supply_pressure_pa, 0.0, 0.0]

    def force(self, q, v, xa, valve_v, differential_on):
        r = self._evaluate(q, v, xa, valve_v, differential_on)
        return r[0], r[1]

    def pressures(self, q, v, xa):
        fl = self.floor
        return (xa[1] if xa[1] > fl else fl), (xa[2] if xa[2] > fl else fl)

    # -- diagnostics ---------------------------------------------------------------------------------------
    def operating_point(self, q, v, xa, valve_v=0.0, differential_on=False) -> HydraulicOperatingPoint:
        f, _, extra = self._evaluate(q, v, xa, valve_v, differential_on, True)
        return HydraulicOperatingPoint(xa[0], *extra, f, extra[2] * extra[7])

    def chamber_volumes_m3(self, q: float):
        """(V_A, V_B) [m^3] at crosshead position q."""
        return (self.params.dead_volume_a_m3 + self.area_a_m2 * (self.stroke_m - q),
                self.params.dead_volume_b_m3 + self.area_b_m2 * q)

    # -- the right-hand side -------------------------------------------------------------------------------
    def _evaluate(self, q, v, xa, valve_v, differential_on, want_extra=False):
        xs = array('d', (xa[0], xa[1], xa[2], xa[3], 0.0, xa[5]))
        dxs = array('d', _ZEROS6)
        extra = array('d', _ZEROS9)
        f_cyl = hydraulic_rhs(self.flat, q, v, xs, 0, valve_v, differential_on, dxs, 0, extra)
        if want_extra:
            return f_cyl, tuple(dxs), tuple(extra)
        return f_cyl, tuple(dxs)
