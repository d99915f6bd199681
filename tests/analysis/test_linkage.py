"""clamp_analysis.linkage: the Table 3-1 terms the rigid-linkage plant leaves out, checked against closed forms."""
import math

import numpy as np
import pytest

from clamp_analysis.errors import AnalysisError
from clamp_analysis.linkage import (ChainElement, apl_bearing_shortening_m, chain_elements,
                                    clamp_force_with_apl_bearing_n, kelvin_voigt_chain_force)
from clamp_plant.kinematics import Kinematics
from clamp_plant.spec import MachineSpec

T = np.arange(0.0, 0.5, 1e-4)


def test_one_kelvin_voigt_element_gives_k_delta_plus_c_rate():
    k, c, rate = 8e9, 60e6, 0.01                       # tie bars, 10 mm/s
    f = kelvin_voigt_chain_force(T, rate * T, [ChainElement('tie', k, c)])
    # F = k delta + c d(delta)/dt once the implicit-Euler start-up (a few steps) is over
    assert f[-1] == pytest.approx(k * rate * T[-1] + c * rate, rel=1e-3)


def test_springs_only_and_the_static_force_carry_no_damping():
    spec = MachineSpec.load()
    el = chain_elements(spec.compliance)
    k_series = 1.0 / sum(1.0 / e.stiffness_n_per_m for e in el)
    assert k_series == pytest.approx(spec.compliance.linear_stiffness_n_per_m, rel=1e-12)   # the plant's chain
    delta = np.minimum(T / 0.1, 1.0) * 3.5e-3           # 0.1 s ramp to 3.5 mm, then held
    f = kelvin_voigt_chain_force(T, delta, el)
    assert f[-1] == pytest.approx(k_series * 3.5e-3, rel=1e-6)                 # at rest: springs only
    i = int(np.searchsorted(T, 0.05))
    assert f[i] > k_series * delta[i]                    # while it rises the dampers add force


def test_the_chain_only_pushes():
    f = kelvin_voigt_chain_force(T, 1e-3 * np.sin(2 * np.pi * 5 * T), chain_elements(MachineSpec.load().compliance))
    assert f.min() >= 0.0 and f.max() > 0.0


def test_apl_bearing_shortening_follows_the_l4_angle():
    spec = MachineSpec.load()
    theta4 = Kinematics(spec.geometry).pose(spec.clamping.lock_position_m).theta4
    dy = 2e-3
    dx = apl_bearing_shortening_m(Kinematics, spec.geometry, spec.clamping.lock_position_m, dy)
    assert dx == pytest.approx(abs(math.tan(theta4)) * dy, rel=0.1)      # small-angle: dx = tan(5 deg) dy
    eff = clamp_force_with_apl_bearing_n(spec, Kinematics, 12e6, spec.clamping.lock_position_m)
    # series springs: F = F0 / (1 + K_lin tan^2 / K_y) to first order
    k_lin = spec.compliance.linear_stiffness_n_per_m
    k_x = spec.compliance.apl_bearing_y_stiffness_n_per_m / (math.sin(theta4) * math.tan(theta4))
    assert eff.clamp_force_with_bearing_n == pytest.approx(12e6 / (1.0 + k_lin / abs(k_x)), rel=0.02)


def test_bad_input_is_refused_naming_it():
    with pytest.raises(AnalysisError, match='t_s'):
        kelvin_voigt_chain_force([0.0], [0.0], [ChainElement('a', 1.0, 1.0)])
    with pytest.raises(AnalysisError, match="'bad'"):
        kelvin_voigt_chain_force(T, T, [ChainElement('bad', -1.0, 1.0)])
