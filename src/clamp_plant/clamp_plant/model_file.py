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

from .effects import ContactOffset, effect_from_dict
from .errors import PlantError

FORMAT = 'clamp-fitted-model'
VERSION = 1
TOP_KEYS = {'format', 'version', 'machine_spec', 'effects', 'provenance'}
SPEC_KEYS = {'path', 'sha256', 'copy'}
EFFECT_KEYS = {'name', 'class', 'category', 'channel', 'parameters', 'fitted_parameters', 'uncertainty',
               'spec_changes', 'weight_proportional', 'actuator_parameters', 'actuator', 'hydraulic_parameters'}
ACTUATOR_TAGS = ('thesis', 'hydraulic')
EFFECT_REQUIRED = {'name', 'class', 'category', 'parameters', 'uncertainty'}
PROVENANCE_REQUIRED = {'recordings', 'command', 'date', 'package_version'}
CATEGORIES = {'coulomb_friction', 'viscous_friction', 'stribeck_friction', 'position_dependent_friction',
              'mass_error', 'transport_delay', 'actuator_lag', 'valve_deadband', 'valve_pressure_flow',
              'hydraulic_compliance', 'pump_flow_limit', 'differential_circuit_gain', 'clearance_backlash',
              'stiffness_error'}
SPEC_CHANGE_KEYS = {'compliance.die_kiss_stiffness', 'compliance.linear_stiffness_scale', 'contact_offset_m',
                    'hydraulics.pump_max_flow_m3s', 'hydraulics.valve_flow_scale'}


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


def _keys(mapping, known, required, where: str) -> None:
    """Refuse unknown and missing keys of one mapping of the file, naming them with their path."""
    prefix = f'{where}.' if where else ''
    for k in mapping:
        if k not in known:
            raise ModelFileError(f'model file: unknown key {prefix}{k}' if where else f'model file: unknown key {k!r}')
    for k in required:
        if k not in mapping:
            raise ModelFileError(f'model file: missing key {prefix}{k}' if where else f'model file: missing key {k!r}')


def _validate(doc):
    if not isinstance(doc, dict):
        raise ModelFileError('model file: top level must be a mapping')
    _keys(doc, TOP_KEYS, TOP_KEYS, '')
    if doc['format'] != FORMAT:
        raise ModelFileError(f"model file: 'format' must be {FORMAT!r}, got {doc['format']!r}")
    if doc['version'] != VERSION:
        raise ModelFileError(f"model file: unsupported 'version' {doc['version']!r} (this reader: {VERSION})")
    ms = doc['machine_spec']
    if not isinstance(ms, dict):
        raise ModelFileError("model file: 'machine_spec' must be a mapping")
    _keys(ms, SPEC_KEYS, SPEC_KEYS, 'machine_spec')
    if not isinstance(doc['effects'], list):
        raise ModelFileError("model file: 'effects' must be a list")
    for i, e in enumerate(doc['effects']):
        w = f'effects[{i}]'
        if not isinstance(e, dict):
            raise ModelFileError(f'model file: {w} must be a mapping')
        _keys(e, EFFECT_KEYS, EFFECT_REQUIRED, w)
        if e['category'] not in CATEGORIES:
            raise ModelFileError(f"model file: {w}.category {e['category']!r} is not a contract category")
        if (e['class'] is None and 'spec_changes' not in e and 'actuator_parameters' not in e
                and 'hydraulic_parameters' not in e):
            raise ModelFileError(f'model file: {w} has neither a class, spec_changes, actuator_parameters nor '
                                 f'hydraulic_parameters')
        if 'actuator' in e and e['actuator'] not in ACTUATOR_TAGS:
            raise ModelFileError(f"model file: {w}.actuator must be one of {ACTUATOR_TAGS}, got {e['actuator']!r}")
        if 'hydraulic_parameters' in e:
            _num_map(e['hydraulic_parameters'], f'{w}.hydraulic_parameters')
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


def effect_actuator(entry: dict):
    """Which actuator an effect entry belongs to: None (mechanics, every actuator), 'thesis' or 'hydraulic'.

    Actuator-channel effects without an `actuator` tag were fitted against the thesis actuator (format 1
    files written before the hydraulic channel existed)."""
    if entry.get('channel') != 'actuator' and 'hydraulic_parameters' not in entry:
        return None
    return entry.get('actuator', 'hydraulic' if 'hydraulic_parameters' in entry else 'thesis')


def load_fitted_model(path, mold_mass_kg: float | None = None, actuator: str | None = None):
    """(spec, effects, metadata) from a fitted-model file (see the module docstring).

    `actuator` ('thesis' / 'hydraulic' / None = keep every effect) selects the actuator-channel effects that
    belong to the plant's actuator: effects fitted for the thesis force-source actuator (delay, deadband,
    lag, differential gain) are dropped for the hydraulic actuator, whose fitted parameters are returned in
    metadata['hydraulic_parameters'] (HydraulicParams fields) and applied to spec.hydraulics instead.
    """
    from .spec import MachineSpec

    if actuator is not None and actuator not in ACTUATOR_TAGS:
        raise ModelFileError(f'load_fitted_model: actuator must be one of {ACTUATOR_TAGS}, got {actuator!r}')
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
    hydraulic_parameters = {}
    for i, e in enumerate(doc['effects']):
        tag = effect_actuator(e)
        if actuator is not None and tag is not None and tag != actuator:
            continue
        changes = dict(e.get('spec_changes', {}))
        if 'contact_offset_m' in changes:              # a parameter of the clamp contact (effects.ContactOffset)
            effects.append(ContactOffset(float(changes.pop('contact_offset_m'))))
        spec_changes.update(changes)
        hydraulic_parameters.update(e.get('hydraulic_parameters', {}))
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
    if 'hydraulics.pump_max_flow_m3s' in spec_changes or 'hydraulics.valve_flow_scale' in spec_changes:
        h = spec.hydraulics
        k = float(spec_changes.get('hydraulics.valve_flow_scale', 1.0))
        h = replace(h, pump_max_flow_m3s=float(spec_changes.get('hydraulics.pump_max_flow_m3s', h.pump_max_flow_m3s)),
                    valve_nominal_flow_m3s={edge: q * k for edge, q in h.valve_nominal_flow_m3s.items()})
        spec = spec.with_changes(hydraulics=h)
    meta = {'provenance': doc['provenance'], 'machine_spec_path': doc['machine_spec']['path'],
            'machine_spec_sha256': doc['machine_spec']['sha256'], 'effects': doc['effects'],
            'spec_changes': spec_changes, 'version': doc['version'], 'spec_file_changed': spec_file_changed,
            'hydraulic_parameters': hydraulic_parameters,
            'is_hydraulic': any(effect_actuator(e) == 'hydraulic' for e in doc['effects'])}
    return spec, effects, meta


def hydraulic_params(meta: dict):
    """HydraulicParams with the fitted hydraulic parameters of a model file's metadata (defaults elsewhere)."""
    from .hydraulics import HydraulicParams
    known = set(HydraulicParams.__dataclass_fields__)
    values = meta.get('hydraulic_parameters', {}) or {}
    for k in values:
        if k not in known:
            raise ModelFileError(f'model file: unknown hydraulic parameter {k!r}; known: {sorted(known)}')
    return HydraulicParams(**values)


class FittedFeedforwardModel:
    """The inverse dynamics of a fitted model, with the interface of `reduced.ReducedModel` (duck-typed for
    clamp_controller's Feedforward and gain schedule): `force(q, v, a)`, `cylinder_force`, `mass(q)`,
    `cylinder_gain(diff)`, `n(q)` / `dn(q)` and the `q_grid` / `n_table` / `dn_table` tables.

    force(q, v, a) = M(q) a + 1/2 M'(q) v^2 + c_chd v + c_lsp j^2 v - sum Q_effects(q, v)   (eq. 4.2, corrected)

    with M(q) of every body (dynamics.Tables) plus the fitted mass error, the eq. 2.8 viscous friction and
    the fitted force effects (Coulomb, Stribeck, viscous, position-dependent friction). The clamp contact is
    left out, as in eq. 4.3 (the controller's clamp-load model compensates it). Coulomb/Stribeck terms make
    the model leave eq. 4.3's structure m a + c2 v^2 + c1 v + F0: the controller then needs ff_lookup=false.
    `cylinder_gain` is Table 2-2's gain with a fitted differential-circuit gain scale applied.
    """

    def __init__(self, spec, effects=(), mold_mass_kg: float = 0.0, table_step_m: float = 2.5e-4):
        from .dynamics import Tables
        from .kinematics import Kinematics
        import numpy as np
        self._np = np
        self.spec = spec
        self.mold_mass_kg = float(mold_mass_kg)
        kin = Kinematics(spec.geometry)
        tb = Tables(kin, spec.bodies, mold_mass_kg, spec.cylinder.stroke_m, table_step_m)
        self.q_grid = tb.q0 + np.arange(tb.n) * tb.dq
        self._mass = np.asarray(tb.mass_kg)
        self._dmass = np.asarray(tb.dmass_kg_per_m)
        self.n_table = np.asarray(tb.j)
        self.dn_table = np.asarray(tb.dj_per_m)
        g = spec.friction.g_mps2
        self.c1 = spec.friction.mu_crosshead_s_per_m * spec.bodies.crosshead.mass_kg * g     # eq. 2.8
        self.c2 = spec.friction.mu_lsp_s_per_m * (spec.bodies.lsp.mass_kg + mold_mass_kg) * g
        self.mass_effects = tuple(e for e in effects if e.has_mass)
        self.force_effects = tuple(e for e in effects if e.has_force and e.n_states == 0)
        scale = 1.0
        for e in effects:
            if e.category == 'differential_circuit_gain':
                scale *= e.scale
        self.gain_n_per_v = spec.cylinder.gain_n_per_v
        self.gain_differential_n_per_v = spec.cylinder.gain_differential_n_per_v * scale

    def n(self, q):
        return self._np.interp(q, self.q_grid, self.n_table)

    def dn(self, q):
        return self._np.interp(q, self.q_grid, self.dn_table)

    def _mass_terms(self, q):
        np = self._np
        m = np.interp(q, self.q_grid, self._mass)
        dm = np.interp(q, self.q_grid, self._dmass)
        if self.mass_effects:
            j, dj = self.n(q), self.dn(q)
            for e in self.mass_effects:
                a, b = e.mass(0.0, j, dj)          # MassError: dm_chd + dm_lsp j^2, 2 dm_lsp j j'
                m = m + a
                dm = dm + b
        return m, dm

    def mass(self, q):
        """Generalized mass M(q) [kg] (for the controller's gain schedule)."""
        return self._mass_terms(q)[0]

    def force(self, q, v, a):
        """Generalized force on q [N] the motion (v, a) needs at q (+q = opening)."""
        np = self._np
        m, dm = self._mass_terms(q)
        j = self.n(q)
        f = m * a + 0.5 * dm * v * v + self.c1 * v + self.c2 * j * j * v
        if self.force_effects:
            qa, va, ja = np.broadcast_arrays(np.asarray(q, float), np.asarray(v, float), np.asarray(j, float))
            qe = np.zeros(qa.shape)
            for e in self.force_effects:
                for k in range(qa.size):
                    qe.flat[k] += e.generalized_force(qa.flat[k], va.flat[k], ja.flat[k], ())[0]
            f = f - (qe if qe.ndim else float(qe))
        return f

    def cylinder_force(self, q, v, a):
        """Cylinder force [N] (> 0 pushes towards closing) that produces `force(q, v, a)`."""
        return -self.force(q, v, a)

    def cylinder_gain(self, differential_on: bool) -> float:
        return self.gain_differential_n_per_v if differential_on else self.gain_n_per_v


def fitted_feedforward_model(path, mold_mass_kg: float = 0.0, actuator: str = 'thesis') -> FittedFeedforwardModel:
    """The feed-forward model of a fitted-model file for a mold mass (LSP dry friction rescaled to it)."""
    spec, effects, _ = load_fitted_model(path, mold_mass_kg=mold_mass_kg, actuator=actuator)
    return FittedFeedforwardModel(spec, effects, mold_mass_kg)
