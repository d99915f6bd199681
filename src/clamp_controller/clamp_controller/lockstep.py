"""Lockstep bookkeeping of the controller node (pure, no rclpy): DESIGN tick schedule step 4.

At clock tick k the controller computes U_k = ctrl(M_{k-1}, R_{k-1}). Telegrams are stored by
their ``tick``; a tick whose inputs are not in yet stays pending and is computed as soon as
both arrive. When the clock has moved on (tick k+1 seen) a still-pending tick k is computed with
the newest telegrams of ticks <= k-1 (a lost telegram: hold the last value, counted in
``stale_ticks``). With ``wait=False`` (real-time mode) the newest telegrams are used at once.
"""
from __future__ import annotations

from clamp_controller.controller import Command, Controller
from clamp_controller.telegrams import decode_measurement, decode_reference, encode_command


IDLE_COMMAND = Command(valve_v=0.0, differential_on=False, v_est_mps=0.0, u_pid_v=0.0, u_ff_v=0.0)


class ControllerStepper:
    def __init__(self, controller: Controller, sample_time_s: float, area_a_m2: float, area_b_m2: float):
        self.controller = controller
        self.sample_time_s = sample_time_s
        self._areas = (area_a_m2, area_b_m2)
        self._measurements = {}
        self._references = {}
        self._pending: list[int] = []
        self._last_tick = -1
        self.stale_ticks = 0
        self.last_command: Command | None = None

    def on_measurement(self, data) -> list[tuple[int, list[float], Command]]:
        m = decode_measurement(data, *self._areas)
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
                return []                                  # nothing received yet: no command
            cmd = IDLE_COMMAND                             # tick 0 has no M_{-1}: at rest, 0 V (DESIGN)
            self.last_command = cmd
            return [(k, encode_command(k, cmd), cmd)]
        if not exact and (m.tick != k - 1 or r.tick != k - 1):
            self.stale_ticks += 1
        cmd = self.controller.step(k * self.sample_time_s, m.crosshead_position_m, r, m.cylinder_force_n)
        self.last_command = cmd
        for store in (self._measurements, self._references):   # forget what can no longer be used
            for t in [t for t in store if t < k - 1]:
                del store[t]
        return [(k, encode_command(k, cmd), cmd)]


def build_stepper(values) -> ControllerStepper:
    """The controller core for validated parameter values (one mapping for node.py and the harness)."""
    from clamp_controller.params import ControllerParams
    params = ControllerParams(values)
    from clamp_plant.reduced import ReducedModel
    from clamp_plant.spec import MachineSpec
    spec = MachineSpec.load(values['machine_spec'] or None)
    reduced = ReducedModel(spec, mold_mass_kg=values['ff_mold_mass_kg'])   # FF model and gain-schedule mass
    model = reduced if values['use_ff'] else None
    if values['use_ff'] and values.get('ff_model_file'):      # FF from a fitted model (clamp validate)
        from clamp_plant.model_file import fitted_feedforward_model
        model = fitted_feedforward_model(values['ff_model_file'], mold_mass_kg=values['ff_mold_mass_kg'])
        params = params.replace(cylinder_gain_n_per_v=model.cylinder_gain(False),         # eq. 4.4 with the
                                cylinder_gain_differential_n_per_v=model.cylinder_gain(True))  # fitted gains
    controller = Controller(params, model, spec=spec, mass_model=reduced)
    return ControllerStepper(controller, params.sample_time_s, params.area_a_m2, params.area_b_m2)
