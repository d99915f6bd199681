"""control_law (issue 19): 'thesis' is the thesis's velocity loop and nothing more; 'project' leaves every
parameter as given (today's controller, sample for sample)."""
import pytest

from controller_fakes import Ref

from clamp_controller.controller import Controller
from clamp_controller.errors import ControllerParamError
from clamp_controller.params import ControllerParams, thesis_law
from clamp_plant.spec import MachineSpec


class HeavyMass:
    """m_act(q) of a heavy mold: the project's schedule w_c m_act / gain = 60 * 40000 / 31300 = 77 V/(m/s)."""

    def mass(self, q):
        return 40000.0


def kp_after_one_tick(law, phase='closing', use_ff=False):
    ctrl = Controller(ControllerParams({'control_law': law, 'use_ff': use_ff}), None, mass_model=HeavyMass())
    ctrl.step(0.0, 0.9, Ref(-1.0, 0.0, phase))
    return ctrl, ctrl.velocity_pid.gains.kp


def test_thesis_law_keeps_the_fixed_segment_gain():
    _, kp_thesis = kp_after_one_tick('thesis')
    _, kp_project = kp_after_one_tick('project')
    segment_kp = ControllerParams().segment_gains('closing').kp
    assert kp_thesis == segment_kp
    assert kp_project == pytest.approx(60.0 * 40000.0 / 31300.0, abs=1e-3)   # the scheduled gain, 12.8x


def test_thesis_law_has_no_clamp_load_term_without_ff():
    spec = MachineSpec.load()
    loads = {}
    for law in ('thesis', 'project'):
        ctrl = Controller(ControllerParams({'control_law': law, 'use_ff': False}), None, spec=spec,
                          mass_model=HeavyMass())
        # deep in the clamping phase the chain pushes back: the project adds G(q)/gain, the thesis nothing
        ctrl.step(0.0, 0.176, Ref(-0.2, 0.0, 'clamping'))
        loads[law] = ctrl._clamp_valve_v('clamping', 0.170, False)
    assert loads['thesis'] == 0.0
    assert loads['project'] > 0.0


def test_thesis_law_switches_and_project_identity():
    p = ControllerParams({'control_law': 'project', 'velocity_crossover_rad_s': 42.0})
    assert thesis_law(p) is p                                   # 'project': nothing changed
    t = thesis_law(ControllerParams({'control_law': 'thesis', 'use_ff': True}))
    assert t.velocity_crossover_rad_s == 0.0 and t.clamp_ff is True
    t = thesis_law(ControllerParams({'control_law': 'thesis', 'use_ff': False}))
    assert t.clamp_ff is False


def test_unknown_control_law_is_refused_naming_it():
    with pytest.raises(ControllerParamError, match='control_law'):
        ControllerParams({'control_law': 'stock'})



def test_thesis_law_drops_the_rescale_at_the_circuit_switch_and_keeps_the_loop_gain_choice():
    """The thesis's PID has no rescaling of its output at the differential switch (force_continuous_switch off in
    thesis mode, whatever is given); kp_differential_factor, the argued gain choice (the loop gain Kp x cylinder
    gain the same in both circuit states), is left as given, so the report can run Kp fixed in volts too."""
    t = thesis_law(ControllerParams({'control_law': 'thesis', 'force_continuous_switch': True}))
    assert t.force_continuous_switch is False
    g_on, g_off = t.cylinder_gain_differential_n_per_v, t.cylinder_gain_n_per_v
    assert t.segment_gains('closing', differential_on=True).kp * g_on == pytest.approx(
        t.segment_gains('closing').kp * g_off)
    letter = thesis_law(ControllerParams({'control_law': 'thesis', 'kp_differential_factor': 1.0}))
    assert letter.segment_gains('closing', differential_on=True).kp == letter.segment_gains('closing').kp
    p = ControllerParams({'control_law': 'project'})
    assert thesis_law(p).force_continuous_switch is True
