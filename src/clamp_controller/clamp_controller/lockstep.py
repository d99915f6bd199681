"""Lockstep bookkeeping of the controller node (pure, no rclpy): DESIGN tick schedule step 4.

At clock tick k the controller computes U_k = ctrl(M_{k-1}, R_{k-1}). Telegrams are stored by
their ``tick``; a tick whose inputs are not in yet stays pending and is computed as soon as
both arrive. When the clock has moved on (tick k+1 seen) a still-pending tick k is computed with
the newest telegrams of ticks <= k-1 (a lost telegram: hold the last value, counted in
``stale_ticks``). With ``wait=False`` (real-time mode) the newest telegrams are used at once.

Unusable measurements: a telegram whose position is not finite -- the rack's lockstep lost marker
(clamp_io.rack.lost_marker: every value NaN) or a corrupted one -- is taken as "M_{k-1} arrived and
cannot be used": the newest finite measurement of a tick <= k-1 (a telegram delayed by jitter
counts once it is in) is used (``stale_ticks``; ``rejected_nonfinite`` counts the corrupted ones), its position
carried forward over the missing periods with the last velocity estimate (``_position_for``); a
non-finite value never reaches the controller core. Each such tick adds an event
'measurement_lost' / 'measurement_rejected_nonfinite' to the command (real time: a seq gap is a
'measurement_lost' too).
Watchdog: when the measurement used for U_k is ``watchdog_periods`` periods old (k-1 - its tick), the
safe state is latched (valve 0 V, differential off, event 'watchdog_trip') until :meth:`reset_watchdog`.
Fault injection: at tick ``fault_bad_command_tick`` the command telegram's valve_v is replaced by
``fault_bad_command_value`` ('not_a_number', 'infinity', 'minus_infinity' or 'out_of_range' = 50 V), for the rack to reject.
"""
from __future__ import annotations

import math
from dataclasses import replace

from clamp_controller.controller import Command, Controller
from clamp_controller.supervisor import Event
from clamp_controller.telegrams import decode_measurement, decode_reference, encode_command


IDLE_COMMAND = Command(valve_v=0.0, differential_on=False, v_est_mps=0.0, u_pid_v=0.0, u_ff_v=0.0)
BAD_COMMAND_VALUES = {'not_a_number': math.nan, 'infinity': math.inf, 'minus_infinity': -math.inf,
                      'out_of_range': 50.0}


class ControllerStepper:
    def __init__(self, controller: Controller, sample_time_s: float, area_a_m2: float, area_b_m2: float,
                 watchdog_periods: int = 5, fault_bad_command_tick: int = -1, fault_bad_command_value: str = 'not_a_number'):
        self.controller = controller
        self.watchdog_periods = int(watchdog_periods)
        self.fault_bad_command_tick = int(fault_bad_command_tick)
        self._bad_value = BAD_COMMAND_VALUES[fault_bad_command_value]
        self.rejected_nonfinite = 0
        self.faulted = False
        self._stale_run = 0
        self._last_good = None
        self.sample_time_s = sample_time_s
        self._areas = (area_a_m2, area_b_m2)
        self._measurements = {}
        self._references = {}
        self._pending: list[int] = []
        self._last_tick = -1
        self.stale_ticks = 0
        self.last_command: Command | None = None
        self._pressures = bool(getattr(controller, 'uses_pressures', False))

    def on_measurement(self, data) -> list[tuple[int, list[float], Command]]:
        areas = self._areas
        m = decode_measurement(data, areas[0], areas[1])     # no *args: the compiled build calls it without a tuple
        self._measurements[m.tick] = m
        return self._drain()

    def on_reference(self, data) -> list[tuple[int, list[float], Command]]:
        r = decode_reference(data)
        self._references[r.tick] = r
        return self._drain()

    def on_clock(self, k: int, wait: bool = True) -> list[tuple[int, list[float], Command]]:
        """Register clock tick k; returns the (tick, command telegram, Command) computed now."""
        if k <= self._last_tick:
            return []
        self._last_tick = k
        out = []
        while self._pending and self._pending[0] < k:      # overtaken by the clock: use what is there
            out += self._compute(self._pending.pop(0), exact=False)
        self._pending.append(k)
        if not wait:
            out += self._compute(self._pending.pop(0), exact=False)
            return out
        return out + self._drain()

    def _drain(self):
        out = []
        while self._pending:
            k = self._pending[0]
            if k == 0 or ((k - 1) in self._measurements and (k - 1) in self._references):
                self._pending.pop(0)
                out += self._compute(k, exact=True)
            else:
                break
        return out

    def _latest(self, store: dict, tick: int):
        keys = [t for t in store if t <= tick]
        return store[max(keys)] if keys else None

    def _compute(self, k: int, exact: bool):
        m = self._measurements.get(k - 1) if exact else self._latest(self._measurements, k - 1)
        r = self._references.get(k - 1) if exact else self._latest(self._references, k - 1)
        if m is None or r is None:
            if k != 0:
                self._forget_before(k - 2)                 # bounded while the other input is missing
                return []                                  # nothing received yet: no command
            cmd = IDLE_COMMAND                             # tick 0 has no M_{-1}: at rest, 0 V (DESIGN)
            self.last_command = cmd
            return [(k, encode_command(k, cmd), cmd)]
        t_s = k * self.sample_time_s
        events = []
        if m.tick == k - 1 and math.isfinite(m.crosshead_position_m):
            # the nominal tick: M_{k-1} itself is in and usable. It is then the newest finite measurement of a
            # tick <= k-1 (one per tick) and newer than the last one used (of a tick <= k-2), so the general
            # path below would pick it too
            if not exact and r.tick != k - 1:
                self.stale_ticks += 1
        else:
            m = self._usable_measurement(k, t_s, m, r, exact, events)
        self._last_good = m
        self._stale_run = k if m is None else k - 1 - m.tick          # age of the measurement used
        q = math.nan if m is None else self._position_for(k, m)
        if not self.faulted and self._stale_run >= self.watchdog_periods:
            self.faulted = True
            events.append(Event(k, t_s, math.nan if m is None else m.crosshead_position_m, 'watchdog_trip',
                                float(self._stale_run)))
        if m is None:                                      # nothing usable yet: at rest, 0 V
            cmd = replace(IDLE_COMMAND, events=tuple(events))
        elif self._pressures:                              # the flow-valve controller (clamp_controller.flowvalve)
            cmd = self.controller.step(t_s, q, r, m.p_a_pa, m.p_b_pa)
            cmd = replace(cmd, events=tuple(events) + cmd.events) if events else cmd
        else:
            cmd = self.controller.step(t_s, q, r, m.cylinder_force_n)
            cmd = replace(cmd, events=tuple(events) + cmd.events) if events else cmd
        if self.faulted:                                   # latched safe state
            cmd = replace(cmd, valve_v=self._safe_valve_v(), differential_on=False)
        self.last_command = cmd
        self._forget_before(k - 1)   # what can no longer be used; the newest stays (real time: a late R holds)
        data = encode_command(k, cmd)
        if k == self.fault_bad_command_tick:               # injected corrupt command telegram
            data[2] = self._bad_value
        return [(k, data, cmd)]

    def _position_for(self, k: int, m) -> float:
        """The position U_k is computed from: M_{k-1}'s own, or -- when the measurement used is older (M_{k-1} lost,
        late or unusable: real time, a late tick's lost marker) -- the last good one carried forward over the
        missing periods with the last velocity estimate, q_j + v_est (k-1-j) T. Held as it was, the position stood
        still for the velocity estimator: its estimate fell, the PID opened the valve and the true speed rose once
        the samples came back (a burst of lost markers in the die-kiss approach: 0.224 -> 0.233 m/s, the 0.24 m/s
        limit crossed with a longer burst; reports/realtime/NOTES-rtwarm-2026-12-22.md)."""
        if m.tick >= k - 1 or self.last_command is None:
            return m.crosshead_position_m
        return m.crosshead_position_m + self.last_command.v_est_mps * (k - 1 - m.tick) * self.sample_time_s

    def _safe_valve_v(self) -> float:
        """The valve command of the latched safe state: 0 V; the flow-valve controller ramps its last command down
        instead (flowvalve.FlowValveController.safe_state_valve_v: a flow valve's speed follows its command, an
        instant 0 V leaves the oil column ringing)."""
        return self.controller.safe_state_valve_v() if self._pressures else 0.0

    def _usable_measurement(self, k: int, t_s: float, m, r, exact: bool, events: list):
        """The measurement U_k is computed from when M_{k-1} is missing, late or unusable: the newest finite one
        of a tick <= k-1, or the last one used (None: nothing usable yet); adds the tick's events and counts."""
        usable = math.isfinite(m.crosshead_position_m)
        if not usable:
            lost = not math.isfinite(m.cylinder_force_n)          # the rack's marker: every value NaN
            self.rejected_nonfinite += 0 if lost else 1
            events.append(Event(k, t_s, math.nan, 'measurement_lost' if lost else 'measurement_rejected_nonfinite',
                                float(m.tick)))
        elif m.tick != k - 1:
            events.append(Event(k, t_s, m.crosshead_position_m, 'measurement_lost', float(k - 1)))
        if not usable or (not exact and (m.tick != k - 1 or r.tick != k - 1)):
            self.stale_ticks += 1
        m = None              # the newest finite measurement of a tick <= k-1 or the last one used (first of equals)
        for t, g in self._measurements.items():
            if t <= k - 1 and math.isfinite(g.crosshead_position_m) and (m is None or g.tick > m.tick):
                m = g
        if self._last_good is not None and (m is None or self._last_good.tick > m.tick):
            m = self._last_good
        return m

    def _forget_before(self, tick: int) -> None:
        """Drop telegrams older than ``tick`` except the newest of each store (what can no longer be used;
        keeps the stores bounded even while the other input is missing)."""
        for store in (self._measurements, self._references):
            if len(store) < 2:                 # the usual tick: the one entry is the newest, which stays
                continue
            old = [t for t in store if t < tick]
            if old:
                keep = max(store)
                for t in old:
                    if t != keep:
                        del store[t]

    def reset_watchdog(self) -> None:
        """Operator reset of the latched watchdog fault (the valve follows the controller again)."""
        self.faulted = False
        if self._pressures:
            self.controller.safe_state_reset()
        self._stale_run = 0


def build_stepper(values, spec=None) -> ControllerStepper:
    """The controller core for validated parameter values (one mapping for node.py and the harness; ``spec``:
    the machine spec file they name, already loaded)."""
    from clamp_controller.params import ControllerParams
    params = ControllerParams(values)
    if params.control_law == 'sidecar_stock':                # the replica of the recordings' stock controller
        from clamp_controller.stock import StockController
        return ControllerStepper(StockController(params), params.sample_time_s, params.area_a_m2, params.area_b_m2,
                                 params.watchdog_periods, params.fault_bad_command_tick,
                                 params.fault_bad_command_value)
    if params.actuator == 'hydraulic':
        return _build_flow_valve_stepper(values, params, spec)
    from clamp_plant.reduced import ReducedModel
    from clamp_plant.spec import MachineSpec
    if spec is None:
        spec = MachineSpec.load(values['machine_spec'] or None)
    reduced = ReducedModel(spec, mold_mass_kg=values['ff_mold_mass_kg'])   # FF model and gain-schedule mass
    model = reduced if values['use_ff'] else None
    if values['use_ff'] and values.get('ff_model_file'):      # FF from a fitted model (clamp validate)
        from clamp_plant.model_file import fitted_feedforward_model
        model = fitted_feedforward_model(values['ff_model_file'], mold_mass_kg=values['ff_mold_mass_kg'])
        params = params.replace(cylinder_gain_n_per_v=model.cylinder_gain(False),         # eq. 4.4 with the
                                cylinder_gain_differential_n_per_v=model.cylinder_gain(True))  # fitted gains
    controller = Controller(params, model, spec=spec, mass_model=reduced)
    return ControllerStepper(controller, params.sample_time_s, params.area_a_m2, params.area_b_m2,
                             values.get('watchdog_periods', 5), values.get('fault_bad_command_tick', -1),
                             values.get('fault_bad_command_value', 'not_a_number'))


def _build_flow_valve_stepper(values, params, spec=None) -> ControllerStepper:
    """The flow-valve controller (clamp_controller.flowvalve) for ``actuator: hydraulic``: its flow model is the
    plant's hydraulic actuator built from the same machine spec or fitted-model file (clamp_plant.build)."""
    from clamp_controller.feedforward import Feedforward
    from clamp_controller.flowvalve import FlowFeedforward, FlowValveController
    from clamp_plant.build import load_machine, make_actuator
    from clamp_plant.reduced import ReducedModel
    machine = {'fitted_model': values.get('ff_model_file', ''), 'machine_spec': values.get('machine_spec', ''),
               'mold_mass_kg': values['ff_mold_mass_kg'], 'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'}
    spec, _, meta = load_machine(machine, None if machine['fitted_model'] else spec)
    flow = FlowFeedforward(make_actuator('hydraulic', spec, 1.0, meta), params.sample_time_s,
                           correction_hz=params.fv_pressure_correction_hz)
    force_model = Feedforward(ReducedModel(spec, mold_mass_kg=values['ff_mold_mass_kg']), grid_step_m=params.ff_grid_step_m)
    controller = FlowValveController(params, flow, force_model, spec)
    return ControllerStepper(controller, params.sample_time_s, flow.area_a_m2, flow.area_b_m2,
                             values.get('watchdog_periods', 5), values.get('fault_bad_command_tick', -1),
                             values.get('fault_bad_command_value', 'not_a_number'))
