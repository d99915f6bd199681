"""Scenarios and run options -> the parameter values of every node (one mapping for simulate and launch).

The same four dictionaries are validated by the packages' parameter tables, passed to the cores in
process (`loop.run_in_process`) and written as the ROS params YAML of the launched nodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from clamp_controller.params import PARAMS as CONTROLLER_PARAMS
from clamp_io.paramtable import load_yaml_params, validate_params
from clamp_io.params import RACK_PARAMS
from clamp_plant.params import PLANT_PARAMS
from clamp_reference.params import PARAM_TABLE as REFERENCE_PARAMS

from .errors import HarnessError

SCENARIOS = ('closing', 'opening', 'cycle')
NODES = ('plant', 'io_rack', 'reference', 'controller')
TABLES = {'plant': PLANT_PARAMS, 'io_rack': RACK_PARAMS, 'reference': REFERENCE_PARAMS,
          'controller': CONTROLLER_PARAMS}
# scenario end position of the closing run (cli-contract: duration until first reaching it)
CLOSING_END_M = 0.002
OPENING_END_TOL_M = 0.002


class ScenarioError(HarnessError):
    """Unknown scenario or bad run option."""


@dataclass
class RunOptions:
    """The options shared by simulate, launch and tune (cli-contract)."""

    mold_mass_kg: float = 0.0
    clamp_percent: float = 100.0
    use_ff: bool = True
    adc_bits: int = 12
    velocity_estimator: str = 'stork'
    svf_hz: float | None = None
    params_file: str | None = None
    actuator: str = 'thesis'
    max_duration_s: float = 15.0
    overrides: dict = field(default_factory=dict)   # node -> {param: value}


def node_values(scenario: str, opts: RunOptions, die_kiss_position_m: float | None = None) -> dict:
    """Validated parameter dicts per node for a scenario (params file < options < explicit overrides)."""
    if scenario not in SCENARIOS:
        raise ScenarioError(f'unknown scenario {scenario!r}; choose one of {", ".join(SCENARIOS)}')
    values = {n: {} for n in NODES}
    if opts.params_file:
        path = Path(opts.params_file)
        for n in NODES:
            values[n].update(load_yaml_params(path, n))
        known = set(NODES) | {'/**'} | {'/' + n for n in NODES}
        tree = yaml.safe_load(path.read_text()) or {}
        for key in tree:
            if key not in known:
                raise ScenarioError(f'params file {path}: unknown node {key!r}; nodes are {", ".join(NODES)}')
    values['plant'].update(mold_mass_kg=opts.mold_mass_kg, clamp_percent=opts.clamp_percent,
                           actuator=opts.actuator)
    if scenario == 'opening':
        values['plant'].setdefault('initial_position_m', values['reference'].get('q_lock', 0.001))
    values['io_rack'].update(adc_bits=opts.adc_bits)
    values['reference'].update(scenario=scenario)
    if die_kiss_position_m is not None:
        values['reference'].setdefault('q_contact', die_kiss_position_m)
        values['controller'].setdefault('clamp_contact_position_m', die_kiss_position_m)
    values['controller'].update(use_ff=opts.use_ff, estimator=opts.velocity_estimator,
                                ff_mold_mass_kg=opts.mold_mass_kg)
    if opts.actuator == 'hydraulic':      # its 0 V blocks the flow: a sensor-fault stop needs no open-loop brake
        values['controller'].setdefault('sensor_fault_brake_mps2', 0.0)
    if opts.svf_hz is not None:
        values['controller'].update(svf_hz=opts.svf_hz)
    for n, d in opts.overrides.items():
        if n not in TABLES:
            raise ScenarioError(f'override for unknown node {n!r}')
        values[n].update(d)
    return {n: validate_params(TABLES[n], values[n], ScenarioError) for n in NODES}


def write_params_yaml(values: dict, path: Path) -> Path:
    """The ROS 2 params file (node: ros__parameters: {...}) of a run."""
    path.write_text(yaml.safe_dump({n: {'ros__parameters': dict(values[n])} for n in NODES}, sort_keys=True))
    return path
