"""Scenarios and run options -> the parameter values of every node (one mapping for simulate and launch).

The same four dictionaries are validated by the packages' parameter tables, passed to the cores in
process (`loop.run_in_process`) and written as the ROS params YAML of the launched nodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from clamp_controller.params import PARAMS as CONTROLLER_PARAMS
from clamp_io.paramtable import load_yaml_params, table_by_name, validate_params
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


# run option -> the node parameter it sets (None in RunOptions: not given, the params file's value or the table's
# default stands)
#: parameters that name a file: in a params file a relative path is relative to the file's folder (a tuned file
#: written by `clamp tune --write-params` names its fitted model so, and loads from a clean clone anywhere)
FILE_PATH_PARAMS = ('fitted_model', 'ff_model_file', 'machine_spec')

OPTION_PARAMS = {'mold_mass_kg': ('plant', 'mold_mass_kg'), 'clamp_percent': ('plant', 'clamp_percent'),
                 'actuator': ('plant', 'actuator'), 'adc_bits': ('io_rack', 'adc_bits'),
                 'use_ff': ('controller', 'use_ff'), 'velocity_estimator': ('controller', 'estimator'),
                 'svf_hz': ('controller', 'svf_hz')}


# the profile of a hydraulic-actuator run where the params file sets none (docs/hydraulic_control.md): the stock
# top speed of the sidecars (1.25 m/s needs the valve fully open at the 20 bar meter-in drop the differential leaves)
# and a longer first deceleration: with the differential on B brakes against the 140 bar pump line (110 bar to the
# 250 bar relief, about 125 kN); switching it off earlier, above the pump's 0.66 m/s cap, lets A cavitate. It starts
# at 0.85 m so that it has reached v_mp (below that cap) where the differential goes off (q_dec2 0.5 m): from 0.75 m
# it was still at 0.71 m/s there and the switch rang up to 0.70 m/s at the mold-protection zone on the fitted twin.
# Clamping at 0.42 m/s: the clamp-force build-up compresses chamber A (~2.4 l/s) on top of A_A v, and at 0.6 m/s
# (13.6 l/s) the demand met the pump's 15 l/s: the crosshead sagged to 0.45 and overshot to 0.70 m/s (14 mm/s of
# 5-30 Hz error); below it the feed-forward's planned pressures lag the build-up and the crosshead undershoots, then
# overshoots the plateau by ~7 % of v_clamp (current split-A twin, 0 t: clamping stretch 2.2 / 3.1 / 5.8 / 6.7 mm/s at
# 0.40 / 0.42 / 0.45 / 0.50 m/s; 0.42 at 60 %: 3.9-4.2). The lock (fvc5): declared at the stock's d_pos_lock 3 mm while
# the lock law goes on in the hold down to 0.5 mm (d_lock_law_end; the approach the hold from 0.5 mm had, without its
# 0.12 s: v_ref 0 at 3 mm while the lock law still moved the crosshead at 60 mm/s was 35 mm/s of 5-30 Hz in the hold's
# first 100 ms). k_lock stays 20 1/s (25: the closing's 0.3 s hold 5.3-5.4 mm/s at 60 % on the twin; 23: 4.6-4.7 and
# 5 ms). A hold reference planned in time (q_lock + D exp(-k t), smooth v_ref) was tried: without the law's position
# feedback the crosshead stalled 1-1.2 mm short on the nominal plant (lock 1.41 mm in the closing's 0.3 s hold). The
# final opening positioning at k_open_pos 20 1/s (v_open_low to 10 mm before q_open, then the exponential; the
# linear law's 16.7 1/s from 12 mm took 0.09-0.12 s to the cycle's 2 mm end, the stock 0.05 s; 25: the nominal 15 t
# opening stretch 6.9-7.1 mm/s, 30: the 15 t twin on the tuned points overshot q_open by 0.5 mm and rang, 22 mm/s).
# The easing ramp in 0.3 s (0.35: the stock's; 0.3 / 0.27: the easing stretch at most 3.9 / 4.4 mm/s over nominal and
# twin, 0 / 15 t, 100 / 60 %, 15-30 ms shorter).
HYDRAULIC_PROFILE = {'v_fast': 1.1, 't_dec1': 0.35, 'q_dec1': 0.85, 'v_clamp': 0.42, 'd_pos_lock': 0.003,
                     'd_lock_law_end': 0.0005, 'k_open_pos': 20.0, 't_ease': 0.3}


@dataclass
class RunOptions:
    """The options shared by simulate, launch and tune (cli-contract). An option left None is not given: the
    params file's value, else the parameter table's default (OPTION_PARAMS; :func:`resolved_options`)."""

    mold_mass_kg: float | None = None
    clamp_percent: float | None = None
    use_ff: bool | None = None
    adc_bits: int | None = None
    velocity_estimator: str | None = None
    svf_hz: float | None = None
    params_file: str | None = None
    actuator: str | None = None
    fitted_model: str | None = None     # the twin a `clamp validate` file describes: plant fitted_model + controller
    max_duration_s: float = 15.0        # ff_model_file (tune --fitted-model)
    overrides: dict = field(default_factory=dict)   # node -> {param: value}


def _file_values(opts: RunOptions) -> dict:
    """Every node's parameters from the params file (none without one); unknown node sections refused."""
    values = {n: {} for n in NODES}
    if opts.params_file:
        path = Path(opts.params_file)
        for n in NODES:
            values[n].update(load_yaml_params(path, n))
            for key in FILE_PATH_PARAMS:       # relative to the params file's folder
                given = values[n].get(key)
                if isinstance(given, str) and given and not Path(given).is_absolute():
                    values[n][key] = str((path.parent / given).resolve())
        known = set(NODES) | {'/**', PROVENANCE_SECTION} | {'/' + n for n in NODES}
        tree = yaml.safe_load(path.read_text()) or {}
        for key in tree:
            if key not in known:
                raise ScenarioError(f'params file {path}: unknown node {key!r}; nodes are {", ".join(NODES)}')
    return values


def resolved_options(opts: RunOptions) -> RunOptions:
    """``opts`` with every option given: a None one takes the params file's value, else the table's default."""
    values = _file_values(opts)
    filled = {}
    for name, (node, param) in OPTION_PARAMS.items():
        if getattr(opts, name) is None:
            filled[name] = values[node].get(param, table_by_name(TABLES[node])[param].default)
    if opts.actuator is None:       # the run's one actuator: a file whose plant and controller disagree is refused
        if opts.fitted_model:
            values['plant']['fitted_model'] = str(opts.fitted_model)
        filled['actuator'] = _actuator(opts, values)
    return replace(opts, **filled)


def _actuator(opts: RunOptions, values: dict) -> str:
    """The one actuator of a run, for the plant and the controller built for it: the option given, else the params
    file's (plant and controller sections must agree), else the fitted-model file's when it was fitted for one
    actuator only, else the table default. A file that mixes them is refused."""
    if opts.actuator is not None:
        return opts.actuator
    plant, controller = values['plant'].get('actuator'), values['controller'].get('actuator')
    if plant is not None and controller is not None and plant != controller:
        raise ScenarioError(f'params file {opts.params_file}: plant actuator {plant!r} but controller actuator '
                            f'{controller!r}; a run has one actuator (set both alike, or use --actuator)')
    if plant is not None or controller is not None:
        return plant if plant is not None else controller
    fitted = values['plant'].get('fitted_model') or values['controller'].get('ff_model_file')
    if fitted:                      # a fitted-model file whose actuator-channel effects are all of one actuator
        tags = fitted_model_actuators(fitted)
        if len(tags) == 1:
            return tags[0]
    return table_by_name(PLANT_PARAMS)['actuator'].default


def fitted_model_actuators(path) -> list:
    """The actuators the actuator-channel effects of a fitted-model file were fitted for (clamp validate fits both
    channels: then both, and the file does not choose; a file of one channel chooses its actuator)."""
    import json
    from clamp_plant.model_file import ModelFileError, effect_actuator
    try:
        effects = json.loads(Path(path).read_text())['effects']
        return sorted({t for t in (effect_actuator(e) for e in effects) if t is not None})
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ScenarioError(f'fitted-model file {path}: {ModelFileError.__name__}: {exc}') from None


def node_values(scenario: str, opts: RunOptions, die_kiss_position_m: float | None = None) -> dict:
    """Validated parameter dicts per node for a scenario (table defaults < params file < options given <
    explicit overrides). The feed-forward's mold mass follows the plant's unless the file sets its own."""
    if scenario not in SCENARIOS:
        raise ScenarioError(f'unknown scenario {scenario!r}; choose one of {", ".join(SCENARIOS)}')
    values = _file_values(opts)
    for name, (node, param) in OPTION_PARAMS.items():
        if getattr(opts, name) is not None:
            values[node][param] = getattr(opts, name)
    if opts.fitted_model:
        values['plant']['fitted_model'] = values['controller']['ff_model_file'] = str(opts.fitted_model)
    actuator = _actuator(opts, values)
    values['plant']['actuator'] = values['controller']['actuator'] = actuator
    if scenario == 'opening':
        values['plant'].setdefault('initial_position_m', values['reference'].get('q_lock', 0.001))
    values['reference'].update(scenario=scenario)
    if die_kiss_position_m is not None:
        values['reference'].setdefault('q_contact', die_kiss_position_m)
        values['controller'].setdefault('clamp_contact_position_m', die_kiss_position_m)
    if opts.mold_mass_kg is not None:
        values['controller'].update(ff_mold_mass_kg=opts.mold_mass_kg)
    else:
        values['controller'].setdefault('ff_mold_mass_kg', values['plant'].get('mold_mass_kg', 0.0))
    if values['plant'].get('actuator') == 'hydraulic':   # its 0 V blocks the flow: a sensor-fault stop needs no brake
        values['controller'].setdefault('sensor_fault_brake_mps2', 0.0)
        for name, value in HYDRAULIC_PROFILE.items():   # the profile planned with the pump and the circuit
            values['reference'].setdefault(name, value)
    for n, d in opts.overrides.items():
        if n not in TABLES:
            raise ScenarioError(f'override for unknown node {n!r}')
        values[n].update(d)
    _one_machine_spec(values)
    provenance = tuned_provenance(opts.params_file) if opts.params_file else None
    if opts.fitted_model or provenance is not None:      # the twin and the deployed setting must be one machine's
        check_fitted_model(values, actuator)
    if provenance is not None:
        check_tuned_file(opts.params_file, provenance, values, actuator, opts.fitted_model)
    return {n: validate_params(TABLES[n], values[n], ScenarioError) for n in NODES}


SPEC_NODES = ('plant', 'reference', 'controller')     # the nodes that read the machine spec (`machine_spec`)


def _one_machine_spec(values: dict) -> None:
    """One machine spec per run: a spec given to one node is given to every node that reads one; two different
    specs are refused (the plant would run one machine and the controller model another)."""
    given = {n: str(values[n]['machine_spec']) for n in SPEC_NODES if values[n].get('machine_spec')}
    distinct = {str(Path(p).resolve()) for p in given.values()}
    if len(distinct) > 1:
        listing = ', '.join(f'{n}: {p}' for n, p in given.items())
        raise ScenarioError(f'machine_spec differs between nodes ({listing}); one machine spec per run')
    if given:
        path = next(iter(given.values()))
        for n in SPEC_NODES:
            values[n]['machine_spec'] = path


def write_params_yaml(values: dict, path: Path) -> Path:
    """The ROS 2 params file (node: ros__parameters: {...}) of a run."""
    path.write_text(yaml.safe_dump({n: {'ros__parameters': dict(values[n])} for n in NODES}, sort_keys=True))
    return path


# ------------------------------------------------------------ tuned params files (clamp tune --write-params)
# A tuned params file is a ROS 2 params file with every node's section plus the section PROVENANCE_SECTION: a ROS 2
# params loader treats it as the parameters of a node of that name, which no node has (ignored); the project's
# loader (this module, simulate / launch / tune --params) checks it: docs/tuning.md.
PROVENANCE_SECTION = 'tuning_provenance'
TUNED_FORMAT = 'clamp-tuned-params'
TUNED_VERSION = 1


def file_sha256(path) -> str:
    """sha256 of a file's bytes (the digest a tuned file records of its fitted-model file)."""
    import hashlib
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise ScenarioError(f'fitted-model file {path}: cannot read ({exc.strerror or exc})') from None


def fitted_model_identity(path) -> dict:
    """What a fitted-model file says about the machine it describes: its file digest, the digest of its embedded
    machine spec (clamp_plant.spec.MachineSpec.digest), the machine_id of its recordings (when it records one), the
    actuators its actuator channel was fitted for, its format version. A malformed file or another format
    version is refused (clamp_plant.model_file, one line naming the key)."""
    import json
    from clamp_plant.model_file import ModelFileError, load_fitted_model
    from clamp_plant.spec import MachineSpec
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f'fitted-model file {path} does not exist')
    try:
        load_fitted_model(path)                              # format, version, keys, the spec copy's sha256
        doc = json.loads(path.read_text())
        spec = MachineSpec.from_dict(doc['machine_spec']['copy'], source=f'{path}:machine_spec.copy')
    except ModelFileError as exc:
        raise ScenarioError(f'fitted-model file {path}: {exc}') from None
    return {'path': str(path.resolve()), 'sha256': file_sha256(path), 'spec_sha256': spec.digest(),
            'machine_id': str(doc['provenance'].get('machine_id') or ''), 'version': int(doc['version']),
            'actuators': fitted_model_actuators(path)}


def run_spec_digest(values: dict) -> str:
    """MachineSpec.digest of the machine spec the run's reference and controller read (`machine_spec` of the nodes;
    empty: the spec shipped with clamp_plant)."""
    from clamp_plant.spec import spec_digest
    path = next((values[n]['machine_spec'] for n in SPEC_NODES if values[n].get('machine_spec')), '')
    try:
        return spec_digest(path or None)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def check_fitted_model(values: dict, actuator: str) -> dict | None:
    """The fitted-model file of the run (plant `fitted_model`, controller `ff_model_file`), checked: one file for both,
    the machine the run's spec describes (the plant runs the file's embedded spec, the reference and the controller
    the run's: another machine's file would split the loop over two machines), fitted for the run's actuator (a
    file whose actuator channel was fitted for another actuator only would run the actuator unfitted)."""
    plant, ctrl = values['plant'].get('fitted_model') or '', values['controller'].get('ff_model_file') or ''
    if not plant and not ctrl:
        return None
    if plant and ctrl and Path(plant).resolve() != Path(ctrl).resolve():
        raise ScenarioError(f'plant fitted_model {plant} but controller ff_model_file {ctrl}: one twin per run')
    ident = fitted_model_identity(plant or ctrl)
    spec = run_spec_digest(values)
    if ident['spec_sha256'] != spec:
        raise ScenarioError(f'fitted-model file {plant or ctrl}: fitted for another machine (its machine spec digest '
                            f'{ident["spec_sha256"][:12]} differs from the run\'s {spec[:12]})')
    if ident['actuators'] and actuator not in ident['actuators']:
        raise ScenarioError(f'fitted-model file {plant or ctrl}: its actuator channel was fitted for '
                            f'{"/".join(ident["actuators"])}, the run\'s actuator is {actuator}')
    return ident


def tuned_provenance(params_file) -> dict | None:
    """The provenance block of a tuned params file (None: an ordinary params file)."""
    tree = yaml.safe_load(Path(params_file).read_text()) or {}
    block = tree.get(PROVENANCE_SECTION) if isinstance(tree, dict) else None
    if block is None:
        return None
    if not isinstance(block, dict) or not isinstance(block.get('ros__parameters'), dict):
        raise ScenarioError(f"params file {params_file}: section {PROVENANCE_SECTION!r} must be a mapping with a "
                            "'ros__parameters' key")
    return block['ros__parameters']


PROVENANCE_KEYS = ('format', 'version', 'actuator', 'machine', 'fitted_model', 'margin_definition',
                   'margins_reached_m', 'targets_m', 'tolerance_m')


def check_tuned_file(params_file, prov: dict, values: dict, actuator: str, fitted_model: str | None = None) -> None:
    """A tuned params file is run only on what it was tuned for, and only when its margins reached the targets:
    format and version, the actuator, the machine (spec digest, machine_id), the fitted-model file (its digest;
    also against a --fitted-model given), the margins reached per zone >= target - tolerance, the targets >= the
    margin definition's. No override: the margins are the safety zones' distances (mold damage when the die-kiss
    speed is exceeded, thesis 4.8); a setting below them is tuned again, not forced onto the machine."""
    from clamp_reference.margins import margin_definition
    where = f'tuned params file {params_file}'
    missing = [k for k in PROVENANCE_KEYS if k not in prov]
    if missing:
        raise ScenarioError(f'{where}: provenance lacks {", ".join(missing)}')
    if prov['format'] != TUNED_FORMAT or prov['version'] != TUNED_VERSION:
        raise ScenarioError(f'{where}: provenance format {prov["format"]!r} version {prov["version"]!r}; this '
                            f'reader: {TUNED_FORMAT!r} version {TUNED_VERSION}')
    if prov['actuator'] != actuator:
        raise ScenarioError(f'{where}: tuned for the {prov["actuator"]} actuator, the run\'s actuator is {actuator}')
    machine = prov['machine'] if isinstance(prov['machine'], dict) else {}
    spec = run_spec_digest(values)
    if machine.get('spec_sha256') != spec:
        raise ScenarioError(f'{where}: tuned for another machine (spec digest {str(machine.get("spec_sha256"))[:12]}, '
                            f'the run\'s {spec[:12]})')
    recorded = prov['fitted_model'] if isinstance(prov['fitted_model'], dict) else {}
    run_model = values['plant'].get('fitted_model') or values['controller'].get('ff_model_file') or ''
    if fitted_model and recorded.get('sha256') and file_sha256(fitted_model) != recorded['sha256']:
        raise ScenarioError(f'{where}: tuned on the fitted model {recorded["sha256"][:12]}, --fitted-model '
                            f'{fitted_model} is {file_sha256(fitted_model)[:12]}')
    if recorded.get('sha256'):
        if not run_model:
            raise ScenarioError(f'{where}: tuned on a fitted model, the run has none (plant fitted_model)')
        if file_sha256(run_model) != recorded['sha256']:
            raise ScenarioError(f'{where}: tuned on the fitted model {recorded["sha256"][:12]}, the run\'s '
                                f'{run_model} is {file_sha256(run_model)[:12]}')
        ident = fitted_model_identity(run_model)
        if machine.get('machine_id') and ident['machine_id'] and machine['machine_id'] != ident['machine_id']:
            raise ScenarioError(f'{where}: tuned for machine_id {machine["machine_id"]!r}, the fitted model is of '
                                f'{ident["machine_id"]!r}')
    try:
        definition = margin_definition(str(prov['margin_definition']))
        tol = float(prov['tolerance_m'])
        targets = {k: float(v) for k, v in dict(prov['targets_m']).items()}
        reached = {k: float(v) for k, v in dict(prov['margins_reached_m']).items()}
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f'{where}: provenance margins: {exc}') from None
    low_target = {z: t for z, t in targets.items() if t < definition.target(z) - 1e-12}
    if low_target or tol > definition.tolerance_m + 1e-12:
        raise ScenarioError(f'{where}: targets below the {definition.name} margin definition\'s ('
                            + ', '.join(f'{z} {1e3 * t:.1f} < {1e3 * definition.target(z):.1f} mm'
                                        for z, t in low_target.items()) + (f' tolerance {1e3 * tol:.1f} mm' if
                                                                           not low_target else '') + ')')
    short = definition.shortfalls(reached, targets)
    if short or not reached:
        raise ScenarioError(f'{where}: margins reached below the targets ('
                            + ', '.join(f'{z} {1e3 * m:.1f} mm < {1e3 * targets[z]:.1f} - {1e3 * tol:.1f} mm'
                                        for z, m in short.items()) + '); tune again, it is not loaded')
