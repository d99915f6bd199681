"""APL clearance (section 2.4.2, App. A): the APL, a body, moves within its 2 mm clearance when the total
force on it (eq. 2.7) changes sign during the deceleration, and sits on its rear stop under the clamp force."""
import numpy as np

from clamp_harness.loop import InProcessGraph, Recording
from clamp_harness.scenarios import RunOptions, node_values
from clamp_plant.build import die_kiss_position
from clamp_plant.effects import AplClearance
from clamp_plant.plant import Plant
from clamp_plant.spec import MachineSpec


def test_apl_moves_within_clearance_and_sits_back_when_clamped():
    values = node_values('closing', RunOptions(), die_kiss_position(node_values('closing', RunOptions())['plant']))
    graph = InProcessGraph(values)
    graph.plant = Plant(MachineSpec.load(), effects=[AplClearance(clearance_m=0.002)], q0_m=1.62)
    rec = Recording()
    x_apl, f_apl, clamp = [], [], []
    for _ in range(2900):
        graph.tick(rec)
        o = graph.plant.output
        x_apl.append(graph.plant.x[6])
        f_apl.append(o.apl_force_n)
        clamp.append(o.clamp_force_n)
    x_apl, f_apl, clamp = map(np.array, (x_apl, f_apl, clamp))
    assert np.min(f_apl) < 0.0                              # the APL is pulled forward while decelerating
    assert 0.0019 < np.max(x_apl) < 0.0022                  # ... across its clearance onto the front stop
    held = clamp > 11.5e6
    assert held.sum() > 200 and np.all(np.abs(x_apl[held][-200:]) < 0.2e-3)   # settled on the rear stop (seat: 12 MN / 100 GN/m)
    assert abs(clamp[-1] - 12.0e6) < 0.02 * 12.0e6
