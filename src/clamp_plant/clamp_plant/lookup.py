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
        values = np.asarray(values, dtype=float).ravel().tolist()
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


class UniformTables:
    """Several UniformTable columns on one grid, evaluated together: ``tables(x) -> (y_0(x), y_1(x), ...)`` with
    the same values as calling each column's UniformTable (one cell search instead of one per column; the
    controller's eq. 4.3 coefficients on the 1 kHz path). The columns hold their end values outside the grid."""

    __slots__ = ('x0', 'inv_dx', 'n', 'cells', 'first', 'last')

    def __init__(self, x0: float, dx: float, columns):
        cols = [UniformTable(x0, dx, c) for c in columns]     # validates each column, as UniformTable does
        if not cols or len({c.n for c in cols}) != 1:
            raise ValueError('uniform tables need at least one column, all of the same length')
        self.x0, self.inv_dx, self.n = cols[0].x0, cols[0].inv_dx, cols[0].n
        ys = [c.y for c in cols]
        # cells[i] = (y_0[i], y_0[i+1] - y_0[i], y_1[i], ...): UniformTable's y[i] + f (y[i+1] - y[i]) per column
        self.cells = [tuple(v for y in ys for v in (y[i], y[i + 1] - y[i])) for i in range(self.n - 1)]
        self.first = tuple(y[0] for y in ys)
        self.last = tuple(y[-1] for y in ys)

    @classmethod
    def on_grid(cls, grid, columns) -> 'UniformTables':
        grid = np.asarray(grid, dtype=float)
        steps = np.diff(grid)
        if not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12):
            raise ValueError('grid is not uniform')
        return cls(grid[0], steps[0], columns)

    def __call__(self, x: float) -> tuple:
        s = (x - self.x0) * self.inv_dx
        if s <= 0.0:
            return self.first
        if s >= self.n - 1:
            return self.last
        i = int(s)
        f = s - i
        c = self.cells[i]
        if len(c) == 8:                                   # four columns (the eq. 4.3 coefficients) written out
            return c[0] + f * c[1], c[2] + f * c[3], c[4] + f * c[5], c[6] + f * c[7]
        return tuple([c[k] + f * c[k + 1] for k in range(0, len(c), 2)])
