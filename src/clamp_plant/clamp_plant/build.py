"""Build a `Plant` from the plant parameter table (the one mapping shared by node.py and the harness)."""
from __future__ import annotations

from dataclasses import replace

from .actuators import ThesisActuator
from .effects import Obstacle
from .errors import PlantError
from .params import validate
from .plant import Plant
from .spec import MachineSpec


def load_machine(values: dict):
    """(spec, effects, metadata) for validated plant parameters: the spec file, optionally a fitted model."""
    if values['fitted_model']:
        from .model_file import load_fitted_model
        spec, effects, meta = load_fitted_model(values['fitted_model'])
        return spec, list(effects), meta
    spec = MachineSpec.load(values['machine_spec'] or None)
    return spec, [], {}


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


def make_actuator(name: str, spec, gain_scale: float = 1.0):
    if name == 'thesis':
        return ThesisActuator(spec.cylinder, gain_scale)
    if name == 'hydraulic':
        from .hydraulics import HydraulicActuator
        return HydraulicActuator(spec)
    raise PlantError(f"actuator must be 'thesis' or 'hydraulic', got {name!r}")


def build_plant(values: dict | None = None) -> Plant:
    v = validate(values)
    spec, effects, _ = load_machine(v)
    spec = scaled_spec(spec, v['friction_scale'], v['lsp_mass_scale'], v['gain_scale'])
    if v['obstacle_stiffness_n_per_m'] > 0.0:
        effects.append(Obstacle(v['obstacle_stiffness_n_per_m'], v['obstacle_gap_m']))
    actuator = make_actuator(v['actuator'], spec, v['gain_scale'])
    return Plant(spec, actuator=actuator, effects=effects,
                 mold_mass_kg=v['mold_mass_kg'] * v['lsp_mass_scale'], clamp_percent=v['clamp_percent'],
                 q0_m=v['initial_position_m'], dt_s=v['sample_period_s'], substeps=v['substeps'] or None)


def die_kiss_position(values: dict | None = None) -> float:
    """Crosshead position of die-kiss contact for plant parameters, without building the plant's tables."""
    from .contact import ClampContact
    from .kinematics import Kinematics
    v = validate(values)
    spec, _, _ = load_machine(v)
    kin = Kinematics(spec.geometry)
    contact = ClampContact(spec.compliance, spec.clamping, kin.lsp_position(spec.clamping.lock_position_m),
                           v['clamp_percent'])
    return contact.crosshead_contact_position(kin, spec.profile.open_position_m)
