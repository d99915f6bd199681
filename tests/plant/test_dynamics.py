"""Issue 2, must-show 2, 3, 4, 6 and the integration method: the plant alone (section 2.7 experiments)."""
import numpy as np
import pytest

from clamp_plant.errors import StateError
from clamp_plant.plant import Plant
from clamp_plant.reduced import InverseModel, ReducedModel
from clamp_plant.reference_solution import reference_run
from clamp_plant.spec import Friction, MachineSpec
from clamp_plant.verification import driven_stroke, energy_balance, modified_sine_move


@pytest.fixture(scope='module')
def spec():
    return MachineSpec.load()


@pytest.fixture(scope='module')
def stroke(spec):
    t, q, v, a = modified_sine_move(1.5939, 0.40, 2.0)
    return t, q, v, a, driven_stroke(spec, t, q, v, a)


def test_driven_stroke_follows_reference(stroke):
    *_, run = stroke
    assert np.max(np.abs(run.col('crosshead_position_m') - run.q_ref_m)) < 1e-3


def test_dynamic_lsp_agrees_with_kinematics_section_2_7_3(stroke):
    """App. B.3: the integrated LSP velocity j(q) v against the position model of eq. B.5."""
    *_, run = stroke
    err = np.abs(run.col('lsp_position_m') - run.col('lsp_position_integrated_m'))
    moved = abs(run.col('lsp_position_m')[-1] - run.col('lsp_position_m')[0])
    assert moved > 1.2 and np.max(err) < 1e-4


def test_energy_balance_free_run(stroke):
    """d/dt kinetic energy = input power - dissipation, integrated over the free (no contact) stroke."""
    *_, run = stroke
    assert not any(o.in_contact for o in run.outputs)
    eb = energy_balance(run)
    assert eb['input_work_scale_j'] > 1e4 and eb['relative_error'] < 0.005


def test_fig_2_29_peak_force_doubles_with_lsp_mass(spec):
    """LSP 14680 -> 29680 kg: peak cylinder force to follow the same closing profile.

    Section 2.7 verifies the model before the friction fit of chapter 3, so the ratio is checked with the
    friction off; with the fitted crosshead friction (which does not scale with the LSP) it is lower.
    """
    t, q, v, a = modified_sine_move(1.5939, 0.40, 1.5)
    frictionless = spec.with_changes(friction=Friction(0.0, 0.0, 9.81))
    peaks = [np.max(np.abs(driven_stroke(frictionless, t, q, v, a, mold_mass_kg=m, limit=False)
                           .col('cylinder_force_n'))) for m in (0.0, 5000.0, 10000.0, 15000.0)]
    assert all(b > a_ for a_, b in zip(peaks, peaks[1:]))
    assert 1.6 <= peaks[-1] / peaks[0] <= 2.2


def test_reduced_model_close_to_detailed(spec, stroke):
    t, q, v, a, _ = stroke
    fr = ReducedModel(spec).cylinder_force(q, v, a)
    fd = InverseModel(spec).cylinder_force(q, v, a)
    rel = np.sqrt(np.mean((fr - fd) ** 2)) / np.max(np.abs(fd))
    assert 0.0 < rel < 0.05


def test_rk4_against_solve_ivp_tight_tolerance(spec):
    """The fixed-step RK4 (1 step per ms) against DOP853 at rtol 1e-9, through free motion and die-kiss."""
    cmds = [(4.0 if k < 300 else (1.5 if k < 1200 else (-1.0 if k < 1500 else 2.5)), k < 1200) for k in range(2500)]
    plant = Plant(spec)
    ref = reference_run(plant, cmds)
    states = []
    for u in cmds:
        plant.step(*u)
        states.append(list(plant.x))
    states = np.array(states)
    assert np.min(states[:, 0]) < 0.25                       # reached the mold
    assert np.max(np.abs(states[:, 0] - ref[:, 0])) < 2e-5   # m
    assert np.max(np.abs(states[:, 1] - ref[:, 1])) < 2e-3   # m/s at impact speeds > 2 m/s


def test_state_leaving_the_stroke_raises(spec):
    plant = Plant(spec)
    with pytest.raises(StateError, match='left the assembled range'):
        for _ in range(3000):
            plant.step(-10.0)


def test_non_finite_command_raises(spec):
    plant = Plant(spec)
    with pytest.raises(ValueError, match='finite'):
        plant.step(float('nan'))
