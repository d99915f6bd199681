"""Lookup tables on a uniform grid for the 1 kHz path (the thesis's n(x), n'(x) tables, section 4.6).

np.interp costs microseconds per scalar call; a uniform grid needs one multiply to find the cell, so the
table is evaluated in plain Python. Outside the grid the end values are held (np.interp's default).
"""
from __future__ import annotations

import numpy as np


class UniformTable:
    """Piecewise-linear y(x) on x = x0 + i dx, i = 0..n-1, evaluated on scalars."""

    __slots__ = ('x0', 'inv_dx', 'n', 'y', 'right')

    def __init__(self, x0: float, dx: float, values, right: float | None = None):
        values = [float(v) for v in np.asarray(values, dtype=float).ravel()]
        if len(values) < 2 or not dx > 0.0:
            raise ValueError('a uniform table needs at least two values and dx > 0')
        self.x0 = float(x0)
        self.inv_dx = 1.0 / float(dx)
        self.n = len(values)
        self.y = values
        self.right = values[-1] if right is None else float(right)

    @classmethod
    def on_grid(cls, grid, values, right: float | None = None) -> 'UniformTable':
        grid = np.asarray(grid, dtype=float)
        steps = np.diff(grid)
        if not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12):
            raise ValueError('grid is not uniform')
        return cls(grid[0], steps[0], values, right)

    def __call__(self, x: float) -> float:
        s = (x - self.x0) * self.inv_dx
        if s <= 0.0:
            return self.y[0]
        n1 = self.n - 1
        if s >= n1:
            return self.y[n1] if s == n1 else self.right
        i = int(s)
        f = s - i
        y = self.y
        return y[i] + f * (y[i + 1] - y[i])
