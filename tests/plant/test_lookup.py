"""The 1 kHz lookup tables: UniformTables gives every column's UniformTable value, bit for bit."""
import numpy as np
import pytest

from clamp_plant.lookup import UniformTable, UniformTables


@pytest.mark.parametrize('n_columns', [1, 3, 4])
def test_uniform_tables_equal_each_columns_uniform_table(n_columns):
    rng = np.random.default_rng(7)
    x0, dx, n = -0.015, 2.5e-4, 401
    columns = [rng.normal(size=n) * 10.0 ** rng.integers(-3, 6) for _ in range(n_columns)]
    together = UniformTables(x0, dx, columns)
    alone = [UniformTable(x0, dx, c) for c in columns]
    grid_end = x0 + (n - 1) * dx
    xs = np.concatenate([rng.uniform(x0 - 0.01, grid_end + 0.01, 2000),
                         x0 + dx * np.arange(n), [x0, grid_end, x0 - 1.0, grid_end + 1.0]])
    for x in map(float, xs):
        assert together(x) == tuple(t(x) for t in alone), x


def test_uniform_tables_validate_their_columns():
    with pytest.raises(ValueError, match='same length'):
        UniformTables(0.0, 1.0, [[1.0, 2.0], [1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match='two values'):
        UniformTables(0.0, 1.0, [[1.0]])
    with pytest.raises(ValueError, match='not uniform'):
        UniformTables.on_grid([0.0, 1.0, 3.0], [[1.0, 2.0, 3.0]])
