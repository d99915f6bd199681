"""The versioned fitted-model file: machine spec + added effects + uncertainty + provenance (JSON).

Written by clamp_analysis (`clamp validate`), read by the plant node and the controller's feed-forward:

    {"format": "clamp-fitted-model", "version": 1,
     "machine_spec": {"path": str, "sha256": hex, "copy": {...the YAML as a mapping...}},
     "effects": [{"name", "class" (clamp_plant.effects class or null for a spec change), "category",
                  "channel", "parameters" (constructor kwargs), "fitted_parameters", "uncertainty" (1-sigma,
                  same keys as fitted_parameters; null = not determined by the data), optional "spec_changes", optional "weight_proportional"}],
     "provenance": {"recordings": [..], "holdout": [..], "command": str, "date": ISO 8601,
                    "package_version": str, ...}}

`load_fitted_model(path, mold_mass_kg=None) -> (spec, effects, metadata)`: the spec is rebuilt from the
embedded copy (the sha256 is checked against it) with the `spec_changes` applied; effects are built with
`effect_from_dict`. Weight-proportional parameters (LSP dry friction mu (m_lsp + m_mold) g) are rescaled
to `mold_mass_kg` when given. Every bad or unknown key raises ModelFileError naming it.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from importlib import metadata as _md
from pathlib import Path

import yaml

from .effects import effect_from_dict
from .errors import PlantError

FORMAT = 'clamp-fitted-model'
VERSION = 1
TOP_KEYS = {'format', 'version', 'machine_spec', 'effects', 'provenance'}
SPEC_KEYS = {'path', 'sha256', 'copy'}
EFFECT_KEYS = {'name', 'class', 'category', 'channel', 'parameters', 'fitted_parameters', 'uncertainty',
               'spec_changes', 'weight_proportional', 'actuator_parameters'}
EFFECT_REQUIRED = {'name', 'class', 'category', 'parameters', 'uncertainty'}
PROVENANCE_REQUIRED = {'recordings', 'command', 'date', 'package_version'}
CATEGORIES = {'coulomb_friction', 'viscous_friction', 'stribeck_friction', 'position_dependent_friction',
              'mass_error', 'transport_delay', 'actuator_lag', 'valve_deadband', 'valve_pressure_flow',
              'hydraulic_compliance', 'pump_flow_limit', 'differential_circuit_gain', 'clearance_backlash',
              'stiffness_error'}
SPEC_CHANGE_KEYS = {'compliance.die_kiss_stiffness', 'compliance.linear_stiffness_scale', 'contact_offset_m'}


class ModelFileError(PlantError):
    """A fitted-model file is malformed; the message names the key."""


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _package_version() -> str:
    try:
        return _md.version('clamp_analysis')
    except _md.PackageNotFoundError:
        return 'unknown'


def save_fitted_model(path, spec_path, effects, provenance: dict) -> Path:
    """Write the model file. `effects`: list of dicts with EFFECT_KEYS; `provenance`: recordings, command, date."""
    spec_text = Path(spec_path).read_text()
    prov = dict(provenance)
    prov.setdefault('package_version', _package_version())
    doc = {'format': FORMAT, 'version': VERSION,
           'machine_spec': {'path': str(spec_path), 'sha256': _sha256(spec_text), 'copy': yaml.safe_load(spec_text)},
           'effects': [dict(e) for e in effects], 'provenance': prov}
    _validate(doc)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))
    return path


def _num_map(d, where, allow_null=False):
    if not isinstance(d, dict):
        raise ModelFileError(f'{where} must be a mapping')
    for k, v in d.items():
        if v is None and allow_null:          # an uncertainty the data do not determine
            continue
        if isinstance(v, list):
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise ModelFileError(f'{where}.{k} must be numbers')
        elif isinstance(v, str):
            continue
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelFileError(f'{where}.{k} must be a finite number, got {v!r}')


def _validate(doc):
    if not isinstance(doc, dict):
        raise ModelFileError('model file: top level must be a mapping')
    for k in doc:
        if k not in TOP_KEYS:
            raise ModelFileError(f'model file: unknown key {k!r}')
    for k in TOP_KEYS:
        if k not in doc:
            raise ModelFileError(f'model file: missing key {k!r}')
    if doc['format'] != FORMAT:
        raise ModelFileError(f"model file: 'format' must be {FORMAT!r}, got {doc['format']!r}")
    if doc['version'] != VERSION:
        raise ModelFileError(f"model file: unsupported 'version' {doc['version']!r} (this reader: {VERSION})")
    ms = doc['machine_spec']
    if not isinstance(ms, dict):
        raise ModelFileError("model file: 'machine_spec' must be a mapping")
    for k in ms:
        if k not in SPEC_KEYS:
            raise ModelFileError(f'model file: unknown key machine_spec.{k}')
    for k in SPEC_KEYS:
        if k not in ms:
            raise ModelFileError(f'model file: missing key machine_spec.{k}')
    if not isinstance(doc['effects'], list):
        raise ModelFileError("model file: 'effects' must be a list")
    for i, e in enumerate(doc['effects']):
        w = f'effects[{i}]'
        if not isinstance(e, dict):
            raise ModelFileError(f'model file: {w} must be a mapping')
        for k in e:
            if k not in EFFECT_KEYS:
                raise ModelFileError(f'model file: unknown key {w}.{k}')
        for k in EFFECT_REQUIRED:
            if k not in e:
                raise ModelFileError(f'model file: missing key {w}.{k}')
        if e['category'] not in CATEGORIES:
            raise ModelFileError(f"model file: {w}.category {e['category']!r} is not a contract category")
        if e['class'] is None and 'spec_changes' not in e and 'actuator_parameters' not in e:
            raise ModelFileError(f'model file: {w} has neither a class, spec_changes nor actuator_parameters')
        _num_map(e['parameters'], f'{w}.parameters')
        _num_map(e['uncertainty'], f'{w}.uncertainty', allow_null=True)
        for k in e.get('spec_changes', {}):
            if k not in SPEC_CHANGE_KEYS:
                raise ModelFileError(f'model file: unknown key {w}.spec_changes.{k}')
    prov = doc['provenance']
    if not isinstance(prov, dict):
        raise ModelFileError("model file: 'provenance' must be a mapping")
    for k in PROVENANCE_REQUIRED:
        if k not in prov:
            raise ModelFileError(f'model file: missing key provenance.{k}')


def load_fitted_model(path, mold_mass_kg: float | None = None):
    """(spec, effects, metadata) from a fitted-model file (see the module docstring)."""
    from .spec import MachineSpec

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ModelFileError(f'model file {str(path)!r}: {exc}') from None
    _validate(doc)
    copy = doc['machine_spec']['copy']
    sha = doc['machine_spec']['sha256']
    if not (isinstance(sha, str) and len(sha) == 64 and all(ch in '0123456789abcdef' for ch in sha)):
        raise ModelFileError(f'model file: machine_spec.sha256 must be 64 hex digits, got {sha!r}')
    spec_file = Path(str(doc['machine_spec']['path']))
    spec_file_changed = spec_file.is_file() and _sha256(spec_file.read_text()) != sha
    spec = MachineSpec.from_dict(copy, source=f'{path}:machine_spec.copy')
    effects = []
    spec_changes = {}
    for i, e in enumerate(doc['effects']):
        spec_changes.update(e.get('spec_changes', {}))
        if e['class'] is None:
            continue
        params = dict(e['parameters'])
        wp = e.get('weight_proportional')
        if wp and mold_mass_kg is not None:
            for k, mu in wp.items():
                params[k] = mu * (spec.bodies.lsp.mass_kg + mold_mass_kg) * spec.friction.g_mps2
        try:
            effects.append(effect_from_dict({'class': e['class'], 'parameters': params}))
        except PlantError as exc:
            raise ModelFileError(f'model file: effects[{i}]: {exc}') from None
    if 'compliance.die_kiss_stiffness' in spec_changes or 'compliance.linear_stiffness_scale' in spec_changes:
        c = spec.compliance
        s = float(spec_changes.get('compliance.linear_stiffness_scale', 1.0))
        c = replace(c, die_kiss_stiffness=float(spec_changes.get('compliance.die_kiss_stiffness',
                                                                  c.die_kiss_stiffness)),
                    tie_bar_stiffness_n_per_m=c.tie_bar_stiffness_n_per_m * s,
                    l4_stiffness_n_per_m=c.l4_stiffness_n_per_m * s, l6_stiffness_n_per_m=c.l6_stiffness_n_per_m * s)
        spec = spec.with_changes(compliance=c)
    meta = {'provenance': doc['provenance'], 'machine_spec_path': doc['machine_spec']['path'],
            'machine_spec_sha256': doc['machine_spec']['sha256'], 'effects': doc['effects'],
            'spec_changes': spec_changes, 'version': doc['version'], 'spec_file_changed': spec_file_changed}
    return spec, effects, meta
