"""The actuator channel replays the recording through the plant's own kernel in one call (PlantKernel.drive):
the same samples as stepping the kernel sample by sample (the loop it replaces)."""
import numpy as np

from clamp_analysis import hydraulic_channel as hc
from clamp_analysis.measurement import load_measurement
from clamp_analysis.residuals import delayed, prepare
from clamp_plant.hydraulics import HydraulicActuator, HydraulicParams
from clamp_plant.plant import PlantKernel, PlantModel
from clamp_plant.spec import MachineSpec
from project_data import MEASUREMENTS


def test_drive_equals_the_per_sample_steps():
    from dataclasses import replace
    spec = MachineSpec.load()
    p = prepare(load_measurement(MEASUREMENTS / 'M02.csv', spec), spec)
    f, pa, pb = hc.replay(p, spec)
    params = replace(HydraulicParams(), holding_pressure_a_pa=float(np.clip(p.p_a_pa[0], 0.0, 140e5)))
    act = HydraulicActuator(spec, params)
    model = PlantModel(spec, actuator=act)
    kernel = PlantKernel(model, 'hydraulic', driven=True)
    nb = model.n_base
    x = [0.0] * model.n_states
    x[nb:nb + act.n_states] = act.initial_state(float(p.q_m[0]), 0.0)
    x[nb + 2] = float(p.p_b_pa[0])
    u = delayed(p.valve_v, p.command_delay).astype(float)
    dif = delayed(np.asarray(p.differential_on, bool), p.command_delay)
    f_loop = np.empty(p.q_m.size)
    for k in range(p.q_m.size):
        x[0], x[1] = float(p.q_m[k]), float(p.v_mps[k])
        x = kernel.step(x, float(u[k]), bool(dif[k]), 0.0, 1e-3 / 5, 5)
        a, b = act.pressures(x[0], x[1], x[nb:])
        f_loop[k] = a * act.area_a_m2 - b * act.area_b_m2
    assert np.array_equal(f, f_loop)
    assert np.all(pa >= act.floor) and np.all(pb >= act.floor)
