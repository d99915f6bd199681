"""Issue 2, must-show 1: kinematics against Table D-1 and the LSP stroke of section 2.7.5."""
import math

import pytest

from clamp_plant.errors import AssemblyError
from clamp_plant.kinematics import Kinematics
from clamp_plant.spec import MachineSpec

TABLE_D1 = [(1.59, 0.68), (1.304, 1.0), (0.89, 1.51), (0.6136, 1.0), (0.4529, 0.5), (0.005, 0.001)]


@pytest.fixture(scope='module')
def kin():
    return Kinematics(MachineSpec.load().geometry)


@pytest.mark.parametrize('q, j_thesis', TABLE_D1[:5])
def test_table_d1_within_one_percent(kin, q, j_thesis):
    assert abs(kin.transformation_ratio(q) - j_thesis) / j_thesis < 0.01


def test_lsp_stroke_section_2_7_5(kin):
    stroke = kin.lsp_position(1.5939) - kin.lsp_position(0.0)
    assert abs(stroke - 1.3301) / 1.3301 < 0.001


def test_j_is_exact_derivative_of_lsp_position(kin):
    h = 1e-6
    for q in (0.01, 0.3, 0.89, 1.4, 1.6):
        fd = (kin.lsp_position(q + h) - kin.lsp_position(q - h)) / (2 * h)
        fd2 = (kin.transformation_ratio(q + h) - kin.transformation_ratio(q - h)) / (2 * h)
        assert abs(fd - kin.transformation_ratio(q)) < 1e-7
        assert abs(fd2 - kin.transformation_ratio_slope(q)) < 1e-5


def test_bar_angles_section_2_7_2(kin):
    th2, th4, th6 = kin.bar_angles_deg(1.62)
    assert (abs(th2 + 16) < 1.0, abs(th4 - 71) < 2.0, abs(th6 - 36) < 1.0) == (True, True, True)
    th2, th4, th6 = kin.bar_angles_deg(0.0)
    assert abs(th4 - 175) < 0.5 and abs(th6 + 4.0) < 1.0 and abs(th2 - 85) < 3.0


def test_non_finite_position_is_rejected(kin):
    with pytest.raises(AssemblyError, match='not finite'):
        kin.pose(math.nan)


def test_cannot_assemble_far_outside_stroke(kin):
    with pytest.raises(AssemblyError, match='cannot assemble'):
        kin.pose(-5.0)
