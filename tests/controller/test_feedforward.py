"""Feed-forward of eqs. 4.3-4.4 against a fake reduced model."""
import numpy as np
import pytest

from controller_fakes import CoulombModel, FakeReducedModel, M2, dn_ratio, n_ratio

from clamp_controller.errors import FeedforwardError
from clamp_controller.feedforward import Feedforward


def test_valve_sign_and_gain_selection():
    model = FakeReducedModel()
    ff = Feedforward(model)
    q, v, a = 1.0, -0.5, -3.0          # accelerating while closing (v, a < 0)
    force = model.force(q, v, a)
    assert force < 0                    # the crosshead needs a -q force ...
    off = ff.valve_v(q, v, a, differential_on=False)
    on = ff.valve_v(q, v, a, differential_on=True)
    assert off > 0                      # ... which a positive (closing) valve command gives
    assert off == pytest.approx(-force / 31300.0, rel=1e-4)
    assert on == pytest.approx(-force / 14100.0, rel=1e-4)


def test_lookup_terms_are_the_terms_of_eq_4_3():
    model = FakeReducedModel()
    ff = Feedforward(model, grid_step_m=1e-3)
    for q in (0.0123, 0.41, 0.8937, 1.5):
        v, a = -0.7, 1.9
        t = ff.terms(q, v, a, False)
        n, dn = n_ratio(q), dn_ratio(q)
        assert t.inertia_n == pytest.approx((model.m_act(q)) * a, rel=1e-4)
        assert t.velocity_n == pytest.approx(M2 * n * dn * v * v, rel=1e-3, abs=2.0)
        assert t.force_n == pytest.approx(model.force(q, v, a), rel=1e-4, abs=2.0)
        assert t.static_n == pytest.approx(0.0, abs=1e-9)


def test_lookup_is_built_once_and_direct_mode_calls_the_model():
    model = FakeReducedModel()
    ff = Feedforward(model)
    calls = model.calls
    for k in range(100):
        ff.valve_v(0.5 + 1e-3 * k, -0.3, 0.0, False)
    assert model.calls == calls
    direct = Feedforward(model, lookup=False)
    calls = model.calls
    direct.valve_v(0.5, -0.3, 0.0, False)
    assert model.calls == calls + 1


def test_lookup_refuses_a_model_outside_the_eq_4_3_structure():
    with pytest.raises(FeedforwardError, match='ff_lookup'):
        Feedforward(CoulombModel())
    ff = Feedforward(CoulombModel(), lookup=False)
    assert np.isfinite(ff.valve_v(0.3, -0.2, 0.0, False))


def test_rejects_bad_model_and_gain():
    with pytest.raises(FeedforwardError, match='force'):
        Feedforward(object())
    with pytest.raises(FeedforwardError, match='cylinder_gain_n_per_v'):
        Feedforward(FakeReducedModel(), gain_n_per_v=0.0)


def test_grid_tabulation_in_one_call_equals_point_by_point():
    """The eq. 4.3 coefficient tables of the machine's reduced model come from one vectorised model.force call
    per (v, a); they are the values of calling it at each grid point (and a scalar-only model is tabulated point
    by point)."""
    from clamp_plant.reduced import ReducedModel
    from clamp_plant.spec import MachineSpec
    ff = Feedforward(ReducedModel(MachineSpec.load(), mold_mass_kg=500.0))
    for v, a in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (-1.0, 0.0)):
        one_call = ff._force_on_grid(v, a)
        point_by_point = np.array([ff._force(x, v, a) for x in ff._grid])
        assert np.array_equal(one_call, point_by_point)
    scalar_only = FakeReducedModel()
    ff = Feedforward(scalar_only)
    assert scalar_only.calls >= 4 * len(ff._grid)          # the fallback asked it point by point
    q = 0.8937
    assert ff.valve_v(q, -0.7, 1.9, False) == ff.terms(q, -0.7, 1.9, False).valve_v
