"""Actuators: valve command in, force on the crosshead (and what the I/O rack can sample) out.

Every actuator implements the same small interface so the plant does not know which one it drives:

    n_states, state_names                    # continuous states the actuator adds to the plant
    initial_state(q, v) -> list[float]
    force(q, v, xa, valve_v, differential_on) -> (cylinder_force_n, dxa_dt: list[float])
    pressures(q, v, xa) -> (p_a_pa, p_b_pa)  # gauge, NaN when the model has no chambers
    zero_volt_meaning: str

Sign conventions (docs/DESIGN.md): cylinder force > 0 pushes towards closing; valve > 0 is P->A.
`HydraulicActuator` (valve orifices, chamber pressures, pump) lives in `hydraulics.py`.
"""
from __future__ import annotations

import math

from .errors import PlantError

NAN = float('nan')


class Actuator:
    """Base class; subclasses set the attributes and implement `force`."""

    name = 'actuator'
    n_states = 0
    state_names: tuple = ()
    zero_volt_meaning = ''

    def initial_state(self, q: float, v: float) -> list:
        return []

    def force(self, q, v, xa, valve_v, differential_on):
        raise NotImplementedError

    def pressures(self, q, v, xa):
        return NAN, NAN


class ThesisActuator(Actuator):
    """Fig 2-15 / Table 2-2: F = clip(u, +-10 V) * gain, 31300 N/V, 14100 N/V with the differential circuit.

    0 V means no force: the crosshead coasts (friction and the clamp force act alone).
    """

    name = 'thesis'
    zero_volt_meaning = 'no force (crosshead coasts)'

    def __init__(self, cylinder, gain_scale: float = 1.0):
        if not (math.isfinite(gain_scale) and gain_scale > 0.0):
            raise PlantError(f'gain_scale must be > 0, got {gain_scale}')
        self.limit_v = cylinder.input_limit_v
        self.gain_n_per_v = cylinder.gain_n_per_v * gain_scale
        self.gain_differential_n_per_v = cylinder.gain_differential_n_per_v * gain_scale

    def gain(self, differential_on: bool) -> float:
        return self.gain_differential_n_per_v if differential_on else self.gain_n_per_v

    def force(self, q, v, xa, valve_v, differential_on):
        u = self.limit_v if valve_v > self.limit_v else (-self.limit_v if valve_v < -self.limit_v else valve_v)
        return u * (self.gain_differential_n_per_v if differential_on else self.gain_n_per_v), ()
