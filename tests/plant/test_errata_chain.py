"""Errata 4-6 (docs/errata.md), checked on the project's own clamp chain, kinematics and plant: the physics the
corrected forms rest on, not the printed numbers."""
import math

import numpy as np
import pytest

from clamp_plant.contact import ClampContact
from clamp_plant.errors import PlantError
from clamp_plant.kinematics import Kinematics
from clamp_plant.plant import Plant
from clamp_plant.spec import MachineSpec

F_MAX_N = 12.0e6


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


def _chain(spec, literal: bool) -> ClampContact:
    kin = Kinematics(spec.geometry)
    return ClampContact(spec.compliance, spec.clamping, kin.lsp_position(spec.clamping.lock_position_m), 100.0,
                        die_kiss_compliance=literal)


def _peak_static_cylinder_force_n(spec, contact) -> float:
    """max over the clamping stroke of the static cylinder force F_clamp(x_lsp(q)) j(q) that holds the toggle."""
    kin = Kinematics(spec.geometry)
    q_contact = contact.crosshead_contact_position(kin, spec.profile.open_position_m)
    qs = np.linspace(spec.clamping.lock_position_m, q_contact, 4000)
    return max(contact.elastic_force(contact.contact_position_m - kin.lsp_position(q)) * kin.transformation_ratio(q)
               for q in qs)


def test_erratum_4_the_die_kiss_law_taken_literally_adds_3_6_mm_and_clamping_becomes_impossible(spec):
    # F = K d^0.5 needs K in N/m^0.5: at 12000 kN the literal law alone takes up d = (F / K)^2
    k = spec.compliance.die_kiss_stiffness
    extra = _chain(spec, True).interference(F_MAX_N) - _chain(spec, False).interference(F_MAX_N)
    assert extra == pytest.approx((F_MAX_N / k) ** 2, rel=1e-12)
    assert extra == pytest.approx(3.6e-3, rel=1e-9)
    # the thesis cylinder gives at most 31.3 kN/V x 10 V (Table 2-2): the literal chain needs more to reach the lock
    cylinder_max_n = spec.cylinder.gain_n_per_v * spec.cylinder.input_limit_v
    assert cylinder_max_n == pytest.approx(313e3)
    literal = _peak_static_cylinder_force_n(spec, _chain(spec, True))
    frame = _peak_static_cylinder_force_n(spec, _chain(spec, False))
    assert literal > cylinder_max_n > frame
    assert literal == pytest.approx(421e3, rel=0.02) and frame == pytest.approx(205e3, rel=0.02)


def test_erratum_5_the_toggle_bars_of_eq_2_2_shorten_2_mm_at_12000_kN_not_1_5(spec):
    c = spec.compliance
    assert F_MAX_N / c.toggle_stiffness_n_per_m == pytest.approx(2.0e-3, rel=1e-9)    # eq. 2.2: four 24 GN/m
    assert F_MAX_N / c.tie_bar_stiffness_n_per_m == pytest.approx(1.5e-3, rel=1e-9)   # the tie bars: 1.5 mm
    # the plant's frame chain is eq. 2.1 in series with eq. 2.2: 3.5 mm at 12000 kN
    assert _chain(spec, False).interference(F_MAX_N) == pytest.approx(3.5e-3, rel=1e-9)


def test_erratum_6_the_move_cannot_start_at_1_95395_m_but_can_at_1_59395_m(spec):
    assert spec.cylinder.stroke_m < 1.95395
    with pytest.raises(PlantError, match='q0_m must lie in the assembled range'):
        Plant(spec, q0_m=1.95395)
    plant = Plant(spec, q0_m=1.59395)
    assert math.isclose(plant.output.crosshead_position_m, 1.59395)
