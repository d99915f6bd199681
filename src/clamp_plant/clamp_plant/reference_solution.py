"""Reference integration of the plant with scipy's solve_ivp (zero-order-hold input per sample period).

Used to validate the fixed-step RK4 of `Plant.step` (tests/plant/test_integration.py,
benchmarks/plant_step.py): the same `plant_rhs(t, x, u, model)` integrated at tight tolerances.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .plant import Plant, plant_rhs


def reference_run(plant: Plant, commands, method: str = 'DOP853', rtol: float = 1e-9, atol: float = 1e-12):
    """Integrate from the plant's current state through `commands` [(valve_v, differential_on), ...].

    Each command is held for one period; returns an array (n, n_states) of states at the period ends.
    Does not modify `plant`.
    """
    x = np.array(plant.x, dtype=float)
    t = plant.t_s
    out = np.empty((len(commands), x.size))
    model = plant.model
    for k, u in enumerate(commands):
        sol = solve_ivp(lambda tt, xx: plant_rhs(tt, xx, u, model), (t, t + plant.dt_s), x,
                        method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f'solve_ivp failed at step {k}: {sol.message}')
        x = sol.y[:, -1]
        t += plant.dt_s
        out[k] = x
    return out
