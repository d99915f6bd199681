"""Parameter table of the plant (clamp_plant): used by node.py and by the in-process harness."""
from __future__ import annotations

from clamp_io.paramtable import Param, validate_params

from .errors import PlantError

ACTUATORS = ('thesis', 'hydraulic')

PLANT_PARAMS = (
    Param('machine_spec', str, '', '-', 'machine spec YAML (empty: the spec shipped with clamp_plant)'),
    Param('fitted_model', str, '', '-', 'fitted-model file from `clamp validate` (empty: the thesis model)'),
    Param('actuator', str, 'thesis', '-', 'thesis (Fig 2-15 gain) or hydraulic (valve, chambers, pump)',
          choices=ACTUATORS),
    Param('mold_mass_kg', float, 0.0, 'kg', 'mold half mounted on the LSP', 0.0, 15000.0),
    Param('clamp_percent', float, 100.0, '%', 'clamp force setting (mold height adjustment)', 1.0, 100.0),
    Param('initial_position_m', float, 1.62, 'm', 'crosshead position at t = 0', 0.0, 1.7),
    Param('substeps', int, 0, '-', 'RK4 steps per 1 ms period (0: automatic per actuator)', 0, 1000),
    Param('sample_period_s', float, 1e-3, 's', 'zero-order-hold period of the valve input', 1e-5, 1e-2),
    Param('obstacle_stiffness_n_per_m', float, 0.0, 'N/m', 'object between the mold halves (0: none)', 0.0, 1e10),
    Param('obstacle_gap_m', float, 0.02, 'm', 'LSP gap to the mold at which the object is met', 0.0, 1.3),
    Param('friction_scale', float, 1.0, '1', 'scale of both viscous friction coefficients (cycle variation)',
          0.1, 10.0),
    Param('gain_scale', float, 1.0, '1', 'scale of the actuator gain / supply (cycle variation)', 0.5, 2.0),
    Param('lsp_mass_scale', float, 1.0, '1', 'scale of the LSP + mold mass (Monte-Carlo variation)', 0.5, 2.0),
    Param('fault_step_sleep_s', float, 0.0, 's', 'fault injection (node only): extra wall time slept after each '
          'step, a plant slower than real time (0 = off)', 0.0, 1.0),
)


def validate(values=None) -> dict:
    return validate_params(PLANT_PARAMS, values, PlantError)
