"""Errata from the machine geometry (docs/errata.md), checked on the project's kinematics."""
import math

import numpy as np
import pytest

from clamp_plant.kinematics import Kinematics
from clamp_plant.spec import MachineSpec


@pytest.fixture(scope='module')
def spec_kin():
    spec = MachineSpec.load()
    return spec, Kinematics(spec.geometry)


def test_eq_2_3_gives_418_not_the_500_mn_per_m_of_table_3_1(spec_kin):
    """Eq. 2.3: K = sin(theta4) F_clamp / dy, with L4 at the lock (175 deg), 12000 kN and 2.5 mm per bearing."""
    spec, kin = spec_kin
    theta4 = kin.pose(spec.clamping.lock_position_m).theta4
    assert math.degrees(theta4) == pytest.approx(175.0, abs=0.1)
    k = math.sin(theta4) * spec.clamping.max_clamp_force_n / 2.5e-3
    assert k == pytest.approx(418e6, rel=0.01)
    assert spec.compliance.apl_bearing_y_stiffness_n_per_m == 500e6       # Table 3-1 as printed (kept)
    assert abs(k - spec.compliance.apl_bearing_y_stiffness_n_per_m) > 0.15 * k


def test_section_4_2_lsp_mass_seen_at_the_actuator_starts_at_zero(spec_kin):
    """Section 4.2: n goes from ~0 (closed) to 1.5: the LSP part n^2 m2 of m_act is 0 .. 2.29 m2, not 3670 .. 33030
    kg (3670 kg = 0.25 m2 is n = 0.5, the open end, not the minimum)."""
    spec, kin = spec_kin
    m2 = spec.bodies.lsp.mass_kg
    q = np.linspace(0.0, 1.62, 1621)
    seen = np.array([kin.transformation_ratio(x) for x in q]) ** 2 * m2
    assert seen.min() < 0.01 * 3670.0
    assert seen.max() == pytest.approx(1.512 ** 2 * m2, rel=0.01)
    assert seen.max() == pytest.approx(33030.0, rel=0.02)
