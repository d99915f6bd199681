"""The plant interface: what the rest of the emulator needs of a plant, so another simulator or a machine's own
I/O can take the place of `clamp_plant.plant.Plant` (docs/plant_interface.md).

In process, the loop (`clamp_harness.loop.InProcessGraph`) steps an object with::

    dt_s: float                                       # the sample period it integrates per step [s] (1 ms)
    output: PlantOutput                               # y(t_k): the state at the start of the next period
    step(valve_v: float, differential_on: bool) -> PlantOutput
        # hold the valve voltage V_k [V] (DESIGN.md sign convention: > 0 is P->A, closing force) and the
        # differential circuit command over [t_k, t_{k+1}); return y(t_{k+1}) and keep it as `output`

Of the `PlantOutput` the loop reads what the I/O rack samples and what the topics carry
(`clamp_plant.telemetry`): `crosshead_position_m`, `p_a_pa`, `p_b_pa` (NaN when the plant has no chambers),
`cylinder_force_n`, `crosshead_velocity_mps`, `lsp_position_m`, `lsp_velocity_mps`, `clamp_force_n`,
`apl_force_n`. A plant that fails raises a `ValueError` (the run ends naming it). As a node, the same plant
serves the topics of the plant row of `clamp_io.topics` on the tick protocol of docs/DESIGN.md.
"""
from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from .errors import PlantError
from .plant import PlantOutput

# what the loop and the topics read of a PlantOutput (clamp_plant.telemetry), in one place
SAMPLED_FIELDS = ('crosshead_position_m', 'p_a_pa', 'p_b_pa', 'cylinder_force_n', 'crosshead_velocity_mps',
                  'lsp_position_m', 'lsp_velocity_mps', 'clamp_force_n', 'apl_force_n')


@runtime_checkable
class SteppedPlant(Protocol):
    """A plant the in-process loop can step (the module docstring gives the contract)."""

    dt_s: float
    output: PlantOutput

    def step(self, valve_v: float, differential_on: bool = False) -> PlantOutput:
        ...


def check_plant(plant, period_s: float) -> None:
    """Refuse, naming what is wrong, an object that does not meet the plant interface for a loop of
    `period_s` (raises PlantError)."""
    name = type(plant).__name__
    step = getattr(plant, 'step', None)
    if not callable(step):
        raise PlantError(f'plant interface: {name} has no step(valve_v, differential_on) method')
    dt = getattr(plant, 'dt_s', None)
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not math.isfinite(dt):
        raise PlantError(f'plant interface: {name}.dt_s must be the sample period in s, got {dt!r}')
    if abs(dt - period_s) > 1e-12:
        raise PlantError(f'plant interface: {name}.dt_s is {dt:g} s, the loop runs at {period_s:g} s')
    out = getattr(plant, 'output', None)
    missing = [f for f in SAMPLED_FIELDS if not hasattr(out, f)]
    if missing:
        raise PlantError(f'plant interface: {name}.output lacks {", ".join(missing)} (a PlantOutput is expected)')
