"""THE parameter table of clamp_controller (used by the node and by the in-process harness).

Default velocity-loop gains (rough justification, to be retuned by the lead once the plant runs):
the thesis actuator is a force source F_cyl = 31300 N/V * u (differential off). The mass seen at
the crosshead is m_act = m1 + n^2 m2 ~ 4 t (closed / open) .. 40 t (n = 1.5, heavy mold). With a
P gain the velocity loop crosses over at w_c = Kp * 31300 / m_act: Kp = 6 V/(m/s) gives
w_c ~ 47 rad/s at 4 t and ~4.7 rad/s at 40 t. The loop lag (2 x 1 ms I/O, ~2.5 ms moving
difference, 2 x 40 Hz low passes ~ 8 ms) is ~12 ms, so at 47 rad/s it costs ~32 deg of phase.
The PI zero 1/tau_i = 4 rad/s (tau_i = 0.25 s) sits near crossover only at the heavy end.
On a fake force-source plant (tests/controller) Kp 3..15 were stable from 4 t to 40 t with the
12-bit ADC; Kp 6 is the compromise between tracking and quantization noise on the valve
(~20 mV std with the Stork estimator, ~80 mV with SVF2 50 Hz).
The feed-forward (eq. 4.3) does most of the work; the PID corrects the rest. (The stock
controller of the sidecars, Kp 1.5, Ti 0.02 s, is tuned for a flow-controlled hydraulic plant.)
With the differential on the force gain drops to 14100 N/V, so Kp is multiplied by
``kp_differential_factor`` = 31300/14100 to keep the loop gain. ``*_tau_i_s = 0`` means no integral.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from clamp_io.paramtable import Param, validate_params

from clamp_controller.errors import ControllerParamError
from clamp_controller.estimators import ESTIMATORS
from clamp_controller.pid import ANTI_WINDUP_MODES, PidGains
from clamp_controller.supervisor import SupervisorLimits
from clamp_plant.params import ACTUATORS            # the controller follows the plant's actuator

CONTROL_LAWS = ('project', 'thesis', 'sidecar_stock')
SEGMENTS = ('closing', 'mold_protection', 'clamping', 'opening')
_SEGMENT_DEFAULTS = {   # kp [V/(m/s)], tau_i [s], tau_d [s], beta [-]
    'closing': (6.0, 0.25, 0.0, 0.1),
    'mold_protection': (6.0, 0.25, 0.0, 0.1),
    'clamping': (5.0, 0.05, 0.0, 0.1),
    'opening': (6.0, 0.25, 0.0, 0.1),
}


def _segment_params():
    out = []
    for seg, (kp, ti, td, beta) in _SEGMENT_DEFAULTS.items():
        out += [
            Param(f'{seg}_kp', float, kp, 'V/(m/s)', f'velocity PID proportional gain, segment {seg}', 0.0, 1000.0),
            Param(f'{seg}_tau_i_s', float, ti, 's', f'velocity PID integral time, segment {seg} (0 = no integral)',
                  0.0, 1000.0),
            Param(f'{seg}_tau_d_s', float, td, 's', f'velocity PID derivative time, segment {seg}', 0.0, 10.0),
            Param(f'{seg}_beta', float, beta, '1', f'velocity PID derivative filter (tameness), segment {seg}',
                  1e-3, 1.0),
        ]
    return out



PARAMS: tuple[Param, ...] = tuple([
    Param('sample_time_s', float, 1e-3, 's', 'controller period T (DESIGN tick schedule)', 1e-5, 0.1),
    Param('estimator', str, 'stork', '-', 'velocity estimator (App. F)', choices=ESTIMATORS),
    Param('stork_position_hz', float, 40.0, 'Hz', 'Stork: 1st-order low pass on the position', 0.01, 400.0),
    Param('stork_velocity_hz', float, 40.0, 'Hz', 'Stork: 1st-order low pass on the velocity', 0.01, 400.0),
    Param('svf_hz', float, 50.0, 'Hz', 'SVF bandwidth (svf1: K = 2 pi f, eq. F.1; svf2: w, eq. F.7)', 0.01, 400.0),
    Param('svf_damping', float, 0.7, '1', 'SVF2 damping zeta (eq. F.7)', 0.01, 5.0),
    Param('use_ff', bool, True, '-', 'model-based feed-forward on (Fig. 4-9 useFF)'),
    Param('ff_lookup', bool, True, '-', 'feed-forward from lookup tables of eq. 4.3 (else call the model each tick)'),
    Param('ff_grid_step_m', float, 1e-3, 'm', 'feed-forward lookup-table grid step', 1e-5, 0.1),
    Param('cylinder_gain_n_per_v', float, 31300.0, 'N/V', 'cylinder gain, differential off (eq. 4.4, Table 2-2)',
          1.0, 1e7),
    Param('cylinder_gain_differential_n_per_v', float, 14100.0, 'N/V',
          'cylinder gain, differential on (eq. 4.4, Table 2-2)', 1.0, 1e7),
    Param('u_max_v', float, 10.0, 'V', 'valve command limit +-u_max', 0.1, 10.0),
    Param('anti_windup', str, 'back_calculation', '-', 'PID anti-windup', choices=ANTI_WINDUP_MODES),
    Param('tt_s', float, 0.05, 's', 'back-calculation tracking time Tt', 1e-4, 100.0),
    Param('derivative_setpoint_weight', float, 0.0, '1',
          'setpoint weight c of the D term (D acts on c v_ref - v_est; 0 = on the measurement)', 0.0, 1.0),
    Param('kp_differential_factor', float, 31300.0 / 14100.0, '1',
          'Kp multiplier while the differential circuit is on', 0.01, 100.0),
    Param('force_continuous_switch', bool, True, '-', 'when the differential circuit switches, rescale the PID '
          'output by the gain ratio so the cylinder FORCE it stands for stays continuous (else the volts stay and the '
          'PID force jumps by 31300/14100 = 2.2x: the integrator carried from the fast phase kicks the crosshead '
          'just before the mold-protection zone)'),
    *_segment_params(),
    Param('velocity_crossover_rad_s', float, 60.0, 'rad/s',
          'gain schedule: Kp(q) = max(segment Kp, w_c m_act(q) / cylinder gain) (constant velocity-loop '
          'crossover over the stroke, see loop_analysis; 0 = fixed segment gains)', 0.0, 500.0),
    Param('clamp_ff', bool, True, '-', 'clamp-load compensation G(q)/gain in clamping/hold/easing '
          '(ClampLoadModel; independent of use_ff, which is eq. 4.3)'),
    Param('clamp_contact_position_m', float, 0.0, 'm', 'crosshead position of die-kiss contact for the clamp-load '
          'model (0 = the position where the clamping phase starts minus clamp_contact_margin_m)', 0.0, 1.7),
    Param('clamp_contact_margin_m', float, 0.003, 'm', 'see clamp_contact_position_m (= reference clamp_margin)',
          0.0, 0.1),
    Param('position_kx_lock_per_s', float, 30.0, '1/s', 'position loop gain for the final lock positioning',
          0.0, 1000.0),
    Param('position_tau_i_lock_s', float, 0.3, 's', 'position loop integral time, lock (0 = none)', 0.0, 1000.0),
    Param('position_kx_open_per_s', float, 10.0, '1/s', 'position loop gain at the configured opening',
          0.0, 1000.0),
    Param('position_tau_i_open_s', float, 0.3, 's', 'position loop integral time, opening (0 = none)', 0.0, 1000.0),
    Param('position_v_max_mps', float, 0.2, 'm/s', 'limit of the position-loop velocity correction', 1e-3, 5.0),
    Param('hold_valve_zero', bool, True, '-', 'phases hold / idle: valve decays to 0 V (toggle self-locking)'),
    Param('soft_stop_tau_s', float, 0.02, 's', 'time constant of the valve decay to 0 V (hold, stop)', 1e-4, 10.0),
    Param('stop_hold_velocity', bool, True, '-', 'after an obstacle stop keep the velocity loop at v = 0 (hold '
          'against the obstacle, which pushes back); false (and on a sensor fault): valve decays to 0 V at standstill'),
    Param('standstill_speed_mps', float, 0.005, 'm/s', 'stop: |v_est| below this counts as standstill', 0.0, 1.0),
    Param('standstill_time_s', float, 0.02, 's', 'stop: standstill duration before the valve goes to 0 V',
          0.0, 10.0),
    Param('mold_protection_start_m', float, 0.41, 'm', 'x_mp: mold-protection zone starts (closing)', 0.0, 2.0),
    Param('mold_protection_speed_mps', float, 0.68, 'm/s', 'speed limit in the mold-protection zone', 0.0, 5.0),
    Param('die_kiss_position_m', float, 0.27, 'm', 'x_dk: die-kiss zone starts (closing)', 0.0, 2.0),
    Param('die_kiss_speed_mps', float, 0.24, 'm/s', 'speed limit from x_dk until die-kiss contact', 0.0, 5.0),
    Param('mold_protection_force_n', float, 80.0e3, 'N', 'obstacle: cylinder force limit from x_mp to die-kiss',
          0.0, 1e8),
    Param('mold_protection_debounce_s', float, 0.003, 's', 'obstacle: force above the limit for this long',
          0.0, 1.0),
    Param('die_kiss_contact_force_n', float, 40.0e3, 'N', 'die-kiss contact: force rise below x_dk', 0.0, 1e8),
    Param('plausibility_reference_speed_mps', float, 0.3, 'm/s', 'sensor check: |v_ref| above this ...',
          0.0, 5.0),
    Param('plausibility_min_speed_mps', float, 0.02, 'm/s', '... and |v_est| below this ...', 0.0, 5.0),
    Param('plausibility_time_s', float, 0.02, 's', '... for longer than this -> sensor fault, stop (with the '
          'estimator\'s decay a freeze at 1.25 m/s is detected after 46 ms, within the 50 ms of issue 6)', 0.0, 10.0),
    Param('sensor_fault_brake_mps2', float, 4.0, 'm/s^2', 'sensor-fault stop: brake open loop (feed-forward of '
          'the reduced model) from the reference speed at the fault to rest at this deceleration, then 0 V; '
          '0 = valve to 0 V at once (right for the hydraulic actuator, whose 0 V blocks the flow; with the '
          'thesis force-source actuator 0 V is no force and the crosshead coasts)', 0.0, 100.0),
    Param('area_a_m2', float, 0.022698, 'm^2', 'piston area A (force from pressures if the telegram has them)',
          1e-6, 10.0),
    Param('area_b_m2', float, 0.011349, 'm^2', 'rod-side area B', 1e-6, 10.0),
    # ---- control law: the project's controller or the replica of the sidecar stock controller (stock.py) ----
    Param('control_law', str, 'project', '-', "controller structure: 'project' (this package's controller, "
          "controller.py: mass-scheduled Kp, clamp-load compensation); 'thesis' (section 4.5/4.6 and nothing more: "
          "fixed segment gains, no model-scheduled Kp, no clamp-load term unless use_ff, no PID rescaling at the "
          "differential switch; see thesis_law); "
          "'sidecar_stock' (the replica of the recordings' stock controller, stock.py, parameters stock_*, loaded "
          "from a sidecar by clamp_controller.stock.sidecar_values)", choices=CONTROL_LAWS),
    Param('stock_kp_diff', float, 20.0, 'V/(m/s)', 'stock: Kp cap, closing with the differential on (Kp_diff)',
          0.0, 1000.0),
    Param('stock_ti_diff_s', float, 0.15, 's', 'stock: Ti, closing with the differential on (Ti_diff)', 1e-4, 100.0),
    Param('stock_diff_exp', float, 2.0, '1', 'stock: exponent of the speed schedule with the differential on: '
          'Kp = Kp_slow max(1, |v_ref|/v_sched_lo)^diff_exp (inferred)', 0.0, 10.0),
    Param('stock_diff_switch_scale', float, 0.754, '1', 'stock: at the differential switch the integral part '
          'relaxes to this fraction (inferred rule; 0.754 fitted on either split of M01-M05, the sidecar names 0.7)', 0.0, 2.0),
    Param('stock_tau_switch_s', float, 0.051, 's', 'stock: time constant of that relaxation (0.051 fitted, the '
          'sidecar names 0.06)', 1e-4, 10.0),
    Param('stock_kp_slow', float, 1.0, 'V/(m/s)', 'stock: Kp at and below v_sched_lo (Kp_slow)', 0.0, 1000.0),
    Param('stock_v_sched_lo_mps', float, 0.24, 'm/s', 'stock: speed below which Kp = Kp_slow (v_sched_lo)',
          1e-3, 5.0),
    Param('stock_kp_max', float, 1.5, 'V/(m/s)', 'stock: Kp cap, closing with the differential off (Kp_max)',
          0.0, 1000.0),
    Param('stock_kp_max_open', float, 2.5, 'V/(m/s)', 'stock: Kp cap, easing and opening (Kp_max_open)', 0.0, 1000.0),
    Param('stock_ti_sched_s', float, 0.02, 's', 'stock: Ti of the scheduled segments (Ti_sched)', 1e-4, 100.0),
    Param('stock_kp_clamp', float, 1.5, 'V/(m/s)', 'stock: Kp, clamping (Kp_clamp)', 0.0, 1000.0),
    Param('stock_ti_clamp_s', float, 0.02, 's', 'stock: Ti, clamping (Ti_clamp)', 1e-4, 100.0),
    Param('stock_td_s', float, 0.0, 's', 'stock: derivative time (Td; the replica has no D term: must be 0)',
          0.0, 0.0),
    Param('stock_beta', float, 0.1, '1', 'stock: derivative filter (beta; unused with Td = 0)', 1e-3, 1.0),
    Param('stock_tt_s', float, 0.05, 's', 'stock: back-calculation tracking time (Tt)', 1e-4, 100.0),
    Param('stock_u_max_v', float, 10.0, 'V', 'stock: valve command limit (u_max)', 0.1, 10.0),
    Param('stock_u_max_closing_v', float, 5.0, 'V', 'stock: closing limit with the differential off '
          '(u_max_closing)', 0.1, 10.0),
    Param('stock_q_open_m', float, 1.62, 'm', 'stock: configured opening position (profile q_open)', 0.0, 2.0),
    Param('stock_d_pos_open_m', float, 0.012, 'm', 'stock: the final positioning starts d_pos_open before q_open',
          1e-4, 0.5),
    Param('stock_kx_open_per_s', float, 60.0, '1/s', 'stock: position loop gain of the final opening positioning '
          '(profile kx_open; volts = Kp_slow kx_open x position error)', 0.0, 1e4),
    Param('stock_ti_pos_open_s', float, 0.1, 's', 'stock: its integral time (profile ti_pos_open)', 1e-4, 100.0),
    Param('stock_tau_pos_bias_s', float, 0.03, 's', 'stock: decay of the velocity loop\'s last output (bias) in '
          'the final positioning (profile tau_pos_bias)', 1e-4, 10.0),
    Param('stock_tau_soft_stop_s', float, 0.02, 's', 'stock: soft stop of the valve command in hold and after '
          'the opening (profile tau_soft_stop)', 1e-4, 10.0),
    Param('stock_t_lock_lead_s', float, 0.02, 's', 'stock: lock lead time of the hold trigger (profile '
          't_lock_lead): in clamping the replica switches to hold at the first tick with q + t_lock_lead v_est <= '
          'q_lock + d_lock_lead (its own velocity estimate) and asks the reference for the hold (command field '
          'hold_request; the reference follows it, clamp_reference hold_by_controller)', 0.0, 1.0),
    Param('stock_q_lock_m', float, 0.001, 'm', 'stock: lock position of the hold trigger (profile q_lock)', 0.0, 0.1),
    Param('stock_d_lock_lead_m', float, 9.56e-5, 'm', 'stock: margin of the hold trigger above q_lock (inferred, '
          'not in the sidecar; 0.0956 mm: the middle of the margins that fit M01-M05, benchmarks/stock_replica.py fits '
          'it per split)', 0.0, 0.01),
    Param('stock_dac_bits', int, 12, 'bit', 'stock: resolution of the controller\'s valve DAC over +-u_max',
          1, 24),
    # ---- the actuator the controller is built for, and the flow-valve controller (flowvalve.py) ----
    Param('actuator', str, 'thesis', '-', 'the actuator the controller is built for: thesis (force source, the '
          'thesis controller) or hydraulic (flow valve: the flow-valve controller, clamp_controller.flowvalve); must '
          'equal the plant\'s actuator', choices=ACTUATORS),
    Param('fv_loop_gain', float, 0.5, '1', 'flow-valve velocity PI: open-loop DC gain Kp dv/du (Kp scheduled with '
          'the valve flow gain at the operating point; loop_analysis.HydraulicLoop)', 0.0, 100.0),
    Param('fv_hold_loop_gain', float, 0.15, '1', 'flow-valve velocity PI in the lock hold (phase hold): its DC loop '
          'gain (the position ADC steps reach the valve through it)', 0.0, 10.0),
    Param('fv_settle_uses_hold_gain', bool, True, '-', 'the velocity PI runs at fv_hold_loop_gain wherever the '
          'reference stands at its position target (the settled opening, as the lock hold): the 0.49 mm ADC steps '
          'of the position reach the nearly closed valve through it'),
    Param('fv_tau_i_s', float, 0.1, 's', 'flow-valve velocity PI integral time', 1e-4, 100.0),
    Param('fv_kp_min_v_per_mps', float, 1.0, 'V/(m/s)', 'flow-valve Kp schedule: lower bound', 0.0, 1000.0),
    Param('fv_kp_max_v_per_mps', float, 20.0, 'V/(m/s)', 'flow-valve Kp schedule: upper bound', 0.0, 1000.0),
    Param('fv_force_feedback_v_per_n', float, 1.0e-5, 'V/N', 'active damping of the oil column: valve -k_F '
          's/(s + w_hp) F_cyl (measured pressures)', 0.0, 1.0),
    Param('fv_force_hp_hz', float, 8.0, 'Hz', 'corner of the force feedback high pass (no static load feedback)',
          0.01, 200.0),
    Param('fv_compressibility_ff', bool, True, '-', 'flow feed-forward: add the compressibility flow V/beta dp/dt '
          'of the planned chamber pressures (load force from the eq. 4.3 model)'),
    Param('fv_ff_lead_s', float, 0.012, 's', 'flow feed-forward of v_set + lead a_ref: the spool lag (10 ms) and '
          'the 2 ms I/O delay the flow comes late by', 0.0, 0.2),
    Param('fv_pressure_correction_hz', float, 1.0, 'Hz', 'flow feed-forward, differential off: the drops from '
          'the planned chamber pressures of the load model plus the measured-minus-planned difference low-passed at '
          'this corner (the measurement corrects the model slowly and closes no fast loop through the valve)',
          0.01, 400.0),
    Param('fv_dynamic_pressure_plan', bool, True, '-', 'flow feed-forward, opening: the chamber pressures planned '
          'by their own dynamics (both mass balances, one spool opening, the force the motion needs) instead of the '
          'steady split (flowvalve.FlowFeedforward._opening_dynamic)'),
    Param('fv_plan_lead_s', float, 0.015, 's', 'flow feed-forward, dynamic pressure plan: its valve opening leads by '
          'this (x + lead dx/dt): the spool lag (10 ms), the 2 ms I/O delay and the low pass of the force rate it '
          'plans from', 0.0, 0.2),
    Param('fv_clamp_load_lead_s', float, 0.006, 's', 'flow feed-forward: the clamp load G(q) the motion needs is '
          'taken at the position the set point reaches this much later (q + lead v_set: the release at the contact '
          'planned in time, not from the ADC-stepped measured position)', 0.0, 0.2),
    Param('fv_easing_plan_lead_s', float, 0.008, 's', 'fv_plan_lead_s in the easing phase (with the clamp load '
          'planned fv_clamp_load_lead_s ahead, the rest of the spool lag and I/O delay)', 0.0, 0.2),
    Param('fv_diff_off_pump_fraction', float, 0.75, '1', 'closing: the differential stays on after the reference '
          'drops it while the speed commanded exceeds this fraction of the pump\'s cap without it, Q_max / A_A (0: '
          'the reference\'s switch as it is)', 0.0, 2.0),
    Param('fv_integral_follows_ff', bool, True, '-', 'velocity PI: its integral scaled with the feed-forward\'s '
          'opening from tick to tick (a relative correction, for a valve-flow error of the model)'),
    Param('fv_zone_margin_mps', float, 0.02, 'm/s', 'closing: velocity set point at most the zone limit less this',
          0.0, 1.0),
    Param('fv_zone_lead_m', float, 0.0, 'm', 'the zone clip starts this far before each zone', 0.0, 0.5),
    Param('fv_stop_decel_mps2', float, 5.0, 'm/s^2', 'obstacle stop: closed-loop braking ramp of '
          'the set point to rest', 0.01, 100.0),
    Param('fv_fault_force_gain_v_per_n', float, 1.0e-5, 'V/N', 'sensor-fault stop (no position signal): the valve '
          'nulls the measured cylinder force against the static load, u = -k (F - F_static) (acceleration feedback: '
          'the speed decays with k M dv/du; at rest the chambers balance, a cavity in A is refilled)', 0.0, 1.0e-3),
    Param('fv_fault_stop_decel_mps2', float, 0.0, 'm/s^2', 'sensor-fault stop: the velocity loop brakes the speed of '
          'the force observer (flowvalve.ForceObserver: the measured force through the rigid-body model) along this '
          'deceleration, then hands over to the force-null law (0: the force-null law from the start)', 0.0, 100.0),
    Param('fv_fault_vent_mps', float, 0.07, 'm/s', 'sensor-fault stop: below this observed speed the braking '
          'chamber is vented (the valve at fv_fault_vent_v to the side that opens it to the tank) until its pressure '
          'is below fv_fault_vent_end_pa, then the force-null law', 0.0, 2.0),
    Param('fv_fault_vent_v', float, 10.0, 'V', 'sensor-fault stop: the valve command that vents the braking chamber',
          0.0, 10.0),
    Param('fv_fault_vent_end_pa', float, 20.0e5, 'Pa', 'sensor-fault stop: the venting ends below this pressure of '
          'the braking chamber', 0.0, 400.0e5),
    Param('fv_freeze_displacement_m', float, 2.0e-3, 'm', 'frozen position sensor below the supervisor\'s 0.3 m/s '
          '(flowvalve.MotionWitness): once the chambers\' mass balances (valve flow less V/beta dp) show this much '
          'motion and the reading less than a quarter of it, a sensor fault (0: off)', 0.0, 0.1),
    Param('fv_freeze_min_reference_mps', float, 0.05, 'm/s', 'the frozen-sensor witness judges only while the '
          'reference asks for at least this speed', 0.0, 2.0),
    Param('fv_open_loop_ramp_s', float, 0.08, 's', 'stop without a usable measurement (watchdog safe state): '
          'the last valve command ramps linearly to 0 V, open loop, over the time the last set point '
          'needs to brake at fv_stop_decel_mps2, at least this long (a flow valve: the speed follows the command; an '
          'instant 0 V rings the oil column)', 0.0, 10.0),
    # node only: what the feed-forward model is built from
    Param('machine_spec', str, '', '-', 'machine YAML for the reduced model (empty = clamp_plant default)'),
    Param('ff_model_file', str, '', '-', 'fitted-model file (clamp validate) for the feed-forward model '
          '(empty = the thesis reduced model, eq. 4.3; a fitted model with dry friction needs ff_lookup=false)'),
    Param('ff_mold_mass_kg', float, 0.0, 'kg', 'mold mass on the LSP assumed by the feed-forward model',
          0.0, 15000.0),
    # safety chain and fault injection (clamp_controller.lockstep.ControllerStepper)
    Param('watchdog_periods', int, 5, 'period', 'consecutive periods without a fresh usable measurement after '
          'which the command is latched to 0 V (safe state) until reset', 1, 100000),
    Param('fault_bad_command_tick', int, -1, 'tick', 'fault injection: tick whose command telegram carries a '
          'bad valve_v (-1 = off)', -1, 2**53),
    Param('fault_bad_command_value', str, 'not_a_number', '-', 'the bad valve_v: not_a_number, infinity, '
          'minus_infinity or out_of_range (50 V)', choices=('not_a_number', 'infinity', 'minus_infinity',
                                                            'out_of_range')),
])


def thesis_law(params: 'ControllerParams') -> 'ControllerParams':
    """The switches the ``control_law`` value sets (issue 19; one place): 'thesis' is the thesis's velocity loop
    (Figs. 4-4, 4-9): the segment PID with its FIXED gains (velocity_crossover_rad_s = 0: no Kp scheduled from the
    reduced model's m_act(q)) plus, only when use_ff, eq. 4.3-4.4; the clamp-load compensation (not in the thesis)
    only with use_ff, so that PID -> PID+FF changes one thing; no rescaling of the PID output at the differential
    circuit's switch (force_continuous_switch off: the thesis's PID "adjusts the valve opening", Fig. 4-4, and has
    no such term). 'project' leaves every parameter as given.

    Left as given, an argued gain choice (reports/thesis/report.md measures it): ``kp_differential_factor`` (Kp x
    31300/14100 while the differential circuit is on). The thesis gives no velocity-loop gains and models the
    circuit as a change of the cylinder gain (section 2.5, Table 2-2; eq. 4.4 divides the feed-forward by the
    circuit's gain): the gain chosen is the loop gain Kp x cylinder gain, the same in both circuit states."""
    if params.control_law != 'thesis':
        return params
    return params.replace(velocity_crossover_rad_s=0.0, clamp_ff=bool(params.clamp_ff and params.use_ff),
                          force_continuous_switch=False)


class ControllerParams:
    """Validated, complete set of controller parameters; attribute access by table name."""

    def __init__(self, values: Mapping[str, Any] | None = None):
        checked = validate_params(PARAMS, values, ControllerParamError)
        object.__setattr__(self, '_values', checked)
        self.__dict__.update(checked)          # plain attributes: the 1 kHz path reads them every tick

    def __setattr__(self, name, value):
        raise AttributeError('ControllerParams is immutable; use replace()')

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)

    def replace(self, **changes) -> 'ControllerParams':
        return ControllerParams({**self._values, **changes})

    def segment_gains(self, segment: str, differential_on: bool = False) -> PidGains:
        """PID gains of a schedule segment (closing, mold_protection, clamping, opening)."""
        if segment not in SEGMENTS:
            raise ControllerParamError(f'unknown gain-schedule segment {segment!r}; known: {SEGMENTS}')
        v = self._values
        kp = v[f'{segment}_kp'] * (v['kp_differential_factor'] if differential_on else 1.0)
        ti = v[f'{segment}_tau_i_s']
        return PidGains(kp=kp, tau_i=ti if ti > 0.0 else math.inf, tau_d=v[f'{segment}_tau_d_s'],
                        beta=v[f'{segment}_beta'], u_max=v['u_max_v'], anti_windup=v['anti_windup'],
                        tt=v['tt_s'])

    def position_gains(self, opening: bool) -> PidGains:
        v = self._values
        kx = v['position_kx_open_per_s'] if opening else v['position_kx_lock_per_s']
        ti = v['position_tau_i_open_s'] if opening else v['position_tau_i_lock_s']
        return PidGains(kp=kx, tau_i=ti if ti > 0.0 else math.inf, tau_d=0.0, beta=1.0,
                        u_max=v['position_v_max_mps'], anti_windup='back_calculation', tt=v['tt_s'])

    def supervisor_limits(self) -> SupervisorLimits:
        names = SupervisorLimits.__dataclass_fields__
        return SupervisorLimits(**{n: self._values[n] for n in names})
