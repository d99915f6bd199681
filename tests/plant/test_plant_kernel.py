"""The plant's fast path (the flattened kernel of `Plant.step`) against the reference right-hand side
`plant_rhs`: a contact effect applied after the plant is built (as `clamp_plant.build.build_plant` does) must
move the fast path's contact too, and the hydraulic kernel must give the same derivatives as the actuator's own
right-hand side."""
import pytest

from clamp_plant.build import adjust_contact
from clamp_plant.effects import ContactOffset
from clamp_plant.plant import Plant, plant_rhs
from clamp_plant.spec import MachineSpec


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


def _crosshead_at_lsp(model, x_lsp_m: float) -> float:
    """Crosshead position q with x_lsp(q) = x_lsp_m (bisection on the kinematics; x_lsp rises with q)."""
    lo, hi = 0.0, model.spec.profile.open_position_m
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if model.kin.lsp_position(mid) < x_lsp_m:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_contact_offset_applied_after_build_moves_the_fast_path_gate(spec):
    plant = Plant(spec)                                   # thesis actuator, no effects: the fast path
    old_contact_m = plant.model.contact.contact_position_m
    adjust_contact(plant.model.contact, [ContactOffset(-0.005)])     # the order of build_plant
    new_contact_m = plant.model.contact.contact_position_m
    assert new_contact_m == pytest.approx(old_contact_m + 0.005)
    # a crosshead position between the old and the new contact: in contact only with the offset applied
    q = _crosshead_at_lsp(plant.model, old_contact_m + 0.0025)
    plant.x[0] = q
    plant.x[2] = plant.model.tables.at(q).x_lsp_m
    out = plant.step(0.0)
    _, extra = plant_rhs(plant.t_s, plant.x, (0.0, False), plant.model, want_extra=True)
    f_clamp_reference_n = extra[4]
    assert f_clamp_reference_n > 1.0e5                    # the reference sees the clamp force
    assert out.clamp_force_n == f_clamp_reference_n       # the fast path the same, to the bit
    assert out.in_contact


def _rk4_reference(plant, commands):
    """The classical RK4 of plant_rhs written out here (one step per period: the thesis actuator)."""
    x = list(plant.x)
    h = plant.dt_s
    model = plant.model
    out = []
    for u in commands:
        k1 = plant_rhs(0.0, x, u, model)
        k2 = plant_rhs(0.0, [a + 0.5 * h * b for a, b in zip(x, k1)], u, model)
        k3 = plant_rhs(0.0, [a + 0.5 * h * b for a, b in zip(x, k2)], u, model)
        k4 = plant_rhs(0.0, [a + h * b for a, b in zip(x, k3)], u, model)
        x = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        out.append(x)
    return out


def test_fast_path_follows_the_reference_through_an_offset_die_kiss(spec):
    plant = Plant(spec)
    adjust_contact(plant.model.contact, [ContactOffset(-0.005)])
    q = _crosshead_at_lsp(plant.model, plant.model.contact.contact_position_m + 0.004)   # 4 mm before contact
    plant.x[0] = q
    plant.x[1] = -0.05
    plant.x[2] = plant.model.tables.at(q).x_lsp_m
    commands = [(3.0, False)] * 300
    ref = _rk4_reference(plant, commands)
    forces = []
    for (u, d), xr in zip(commands, ref):
        forces.append(plant.step(u, d).clamp_force_n)
        assert plant.x[0] == pytest.approx(xr[0], abs=1e-9)
        assert plant.x[1] == pytest.approx(xr[1], abs=1e-7)
    assert max(forces) > 1.0e6                           # the run went through die-kiss into clamping


def test_hydraulic_fast_path_equals_plant_rhs_stepped_by_the_same_integrator(spec):
    """The kernel's hydraulic kind (flat parameters, C types when compiled) against the general kind, which
    steps the reference right-hand side plant_rhs: the same samples, to the bit."""
    from clamp_plant.build import make_actuator
    from clamp_plant.kernel import PlantKernel
    fast = Plant(spec, actuator=make_actuator('hydraulic', spec))
    ref = Plant(spec, actuator=make_actuator('hydraulic', spec))
    assert fast._fast and fast.model.kernel.hydraulic
    ref._kernel = PlantKernel(ref.model, 'general', plant_rhs)
    ref._fast = False
    commands = [(8.0, True)] * 150 + [(3.0, False)] * 100 + [(0.0, False)] * 50 + [(-6.0, False)] * 100
    for u, d in commands:
        a, b = fast.step(u, d), ref.step(u, d)
        assert fast.x == ref.x
        assert (a.crosshead_position_m, a.cylinder_force_n, a.p_a_pa, a.p_b_pa, a.clamp_force_n) == \
               (b.crosshead_position_m, b.cylinder_force_n, b.p_a_pa, b.p_b_pa, b.clamp_force_n)
    assert fast.x[0] < spec.profile.open_position_m - 0.05                         # it moved


def test_the_kernel_refuses_a_state_of_the_wrong_size(spec):
    from clamp_plant.errors import PlantError
    plant = Plant(spec)
    with pytest.raises(PlantError, match='6 values, got 5'):
        plant.model.kernel.step(plant.x[:5], 0.0, False, 0.0, 1e-3, 1)
