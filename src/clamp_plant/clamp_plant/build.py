"""Build a `Plant` from the plant parameter table (the one mapping shared by node.py and the harness)."""
from __future__ import annotations

from dataclasses import replace

from .actuators import ThesisActuator
from .effects import Obstacle
from .errors import PlantError
from .params import validate
from .plant import Plant
from .spec import MachineSpec


def load_machine(values: dict, spec: MachineSpec | None = None):
    """(spec, effects, metadata) for validated plant parameters: the spec file (``spec``: already loaded from
    it), optionally a fitted model.

    A fitted model is loaded for the plant's mold mass (weight-proportional LSP dry friction) and actuator
    (thesis-actuator effects for `thesis`, the fitted hydraulic parameters for `hydraulic`)."""
    if values['fitted_model']:
        from .model_file import load_fitted_model
        spec, effects, meta = load_fitted_model(values['fitted_model'],
                                                mold_mass_kg=values['mold_mass_kg'] * values['lsp_mass_scale'],
                                                actuator=values['actuator'])
        return spec, list(effects), meta
    return (MachineSpec.load(values['machine_spec'] or None) if spec is None else spec), [], {}


def adjust_contact(contact, effects):
    """Apply the effects that are parameters of the clamp contact (effects.ContactOffset, ...)."""
    for e in effects:
        if hasattr(e, 'adjust_contact'):
            e.adjust_contact(contact)
    return contact


def scaled_spec(spec, friction_scale=1.0, lsp_mass_scale=1.0, gain_scale=1.0):
    """The spec with cycle-to-cycle variations applied (friction, LSP mass, actuator gain / supply)."""
    f = spec.friction
    b = spec.bodies
    h = spec.hydraulics
    return spec.with_changes(
        friction=replace(f, mu_crosshead_s_per_m=f.mu_crosshead_s_per_m * friction_scale,
                         mu_lsp_s_per_m=f.mu_lsp_s_per_m * friction_scale),
        bodies=replace(b, lsp=replace(b.lsp, mass_kg=b.lsp.mass_kg * lsp_mass_scale)),
        hydraulics=replace(h, supply_pressure_pa=h.supply_pressure_pa * gain_scale))


def make_actuator(name: str, spec, gain_scale: float = 1.0, meta: dict | None = None):
    """The plant's actuator; `meta` of a fitted model carries the fitted HydraulicParams values."""
    if name == 'thesis':
        return ThesisActuator(spec.cylinder, gain_scale)
    if name == 'hydraulic':
        from .hydraulics import HydraulicActuator
        params = None
        if meta and meta.get('hydraulic_parameters'):
            from .model_file import hydraulic_params
            params = hydraulic_params(meta)
        return HydraulicActuator(spec, params)
    raise PlantError(f"actuator must be 'thesis' or 'hydraulic', got {name!r}")


def build_plant(values: dict | None = None, spec: MachineSpec | None = None) -> Plant:
    """The plant for parameter values (``spec``: the machine spec file they name, already loaded)."""
    v = validate(values)
    spec, effects, meta = load_machine(v, spec)
    spec = scaled_spec(spec, v['friction_scale'], v['lsp_mass_scale'], v['gain_scale'])
    contact_effects = [e for e in effects if hasattr(e, 'adjust_contact')]
    effects = [e for e in effects if not hasattr(e, 'adjust_contact')]
    if v['obstacle_stiffness_n_per_m'] > 0.0:
        effects.append(Obstacle(v['obstacle_stiffness_n_per_m'], v['obstacle_gap_m']))
    actuator = make_actuator(v['actuator'], spec, v['gain_scale'], meta)
    plant = Plant(spec, actuator=actuator, effects=effects,
                  mold_mass_kg=v['mold_mass_kg'] * v['lsp_mass_scale'], clamp_percent=v['clamp_percent'],
                  q0_m=v['initial_position_m'], dt_s=v['sample_period_s'], substeps=v['substeps'] or None)
    if contact_effects:
        adjust_contact(plant.model.contact, contact_effects)
        for e in plant.model.effects:               # the obstacle is placed from the (adjusted) contact
            if hasattr(e, 'bind'):
                e.bind(plant.model.contact.contact_position_m, plant.model.tables)
    return plant


def die_kiss_position(values: dict | None = None, spec: MachineSpec | None = None) -> float:
    """Crosshead position of die-kiss contact for plant parameters, without building the plant's tables
    (``spec``: the machine spec file they name, already loaded)."""
    from .contact import ClampContact
    from .kinematics import Kinematics
    v = validate(values)
    spec, effects, _ = load_machine(v, spec)
    kin = Kinematics(spec.geometry)
    contact = adjust_contact(ClampContact(spec.compliance, spec.clamping,
                                          kin.lsp_position(spec.clamping.lock_position_m), v['clamp_percent']),
                             effects)
    return contact.crosshead_contact_position(kin, spec.profile.open_position_m)
