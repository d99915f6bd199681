"""Machine specification: load and validate the machine YAML into frozen dataclasses.

Every node and every core reads the machine through `MachineSpec.load(path)`; a missing key or a
non-physical value raises `SpecError` naming the key (dotted path). Units: SI (see the YAML header).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path

import yaml

from .errors import SpecError

# yaml.safe_load's loader, in C when PyYAML is built with libyaml (the same documents, parsed ~10x faster:
# every node and controller set-up loads the machine spec)
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

BAR_PA = 1.0e5
LPM_M3S = 1.0e-3 / 60.0


def default_spec_path() -> Path:
    """The machine spec shipped with the package (a copy of shared/machine/s12000.yaml)."""
    return Path(str(resources.files('clamp_plant') / 'data' / 's12000.yaml'))


def _get(tree: dict, dotted: str):
    node = tree
    for part in dotted.split('.'):
        if not isinstance(node, dict) or part not in node:
            raise SpecError(f'machine spec: missing key {dotted!r}')
        node = node[part]
    return node


def _num(tree: dict, dotted: str, *, positive: bool = False, nonneg: bool = False) -> float:
    value = _get(tree, dotted)
    if isinstance(value, str):          # YAML 1.1 reads '8.0e9' (no exponent sign) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f'machine spec: {dotted!r} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise SpecError(f'machine spec: {dotted!r} must be finite, got {value}')
    if positive and value <= 0.0:
        raise SpecError(f'machine spec: {dotted!r} must be > 0, got {value}')
    if nonneg and value < 0.0:
        raise SpecError(f'machine spec: {dotted!r} must be >= 0, got {value}')
    return value


@dataclass(frozen=True)
class Geometry:
    """Appendix B structure (top half), lengths in m."""

    l1_m: float   # crosshead pin height
    l2_m: float   # crosshead link, pin 1 -> knee 2
    l4_m: float   # rear link, APL pivot 4 -> knee 2
    l6_m: float   # front link, knee 2 -> LSP pin 5
    y4_m: float   # APL pivot height
    y5_m: float   # LSP pin height
    x_offset_m: float   # X1 at q = 0 (eq. B.1)


@dataclass(frozen=True)
class Body:
    mass_kg: float
    inertia_kgm2: float = 0.0


@dataclass(frozen=True)
class Bodies:
    crosshead: Body
    l2: Body
    l4: Body
    l6: Body
    lsp: Body
    apl: Body
    mold_max_on_lsp_kg: float


@dataclass(frozen=True)
class Compliance:
    tie_bar_stiffness_n_per_m: float
    tie_bar_damping_ns_per_m: float
    l4_stiffness_n_per_m: float
    l6_stiffness_n_per_m: float
    toggle_damping_ns_per_m: float
    die_kiss_stiffness: float       # K of eq. 2.4, N/m^0.5
    die_kiss_damping_ns_per_m: float
    apl_clearance_m: float
    # Table 3-1 terms the rigid-linkage plant leaves out (clamp_analysis.linkage measures their effect)
    apl_bearing_y_stiffness_n_per_m: float
    apl_bearing_y_damping_ns_per_m: float
    toggle_y_stiffness_n_per_m: tuple          # (L2, L4, L6)
    toggle_y_damping_ns_per_m: float

    @property
    def toggle_stiffness_n_per_m(self) -> float:
        """Four springs in series in L4 + L6 (section 2.4.3, eq. 2.2): two per bar."""
        return 1.0 / (2.0 / self.l4_stiffness_n_per_m + 2.0 / self.l6_stiffness_n_per_m)

    @property
    def linear_stiffness_n_per_m(self) -> float:
        """Tie bars ('holmrek', eq. 2.1) in series with the toggle bars."""
        return 1.0 / (1.0 / self.tie_bar_stiffness_n_per_m + 1.0 / self.toggle_stiffness_n_per_m)


@dataclass(frozen=True)
class Friction:
    mu_crosshead_s_per_m: float
    mu_lsp_s_per_m: float
    g_mps2: float


@dataclass(frozen=True)
class Clamping:
    max_clamp_force_n: float
    lock_position_m: float


@dataclass(frozen=True)
class Cylinder:
    piston_diameter_m: float
    rod_diameter_m: float
    stroke_m: float
    input_limit_v: float
    gain_n_per_v: float
    gain_differential_n_per_v: float

    @property
    def area_a_m2(self) -> float:
        return math.pi / 4.0 * self.piston_diameter_m ** 2

    @property
    def area_b_m2(self) -> float:
        return math.pi / 4.0 * (self.piston_diameter_m ** 2 - self.rod_diameter_m ** 2)


@dataclass(frozen=True)
class Hydraulics:
    supply_pressure_pa: float
    pump_max_flow_m3s: float
    tank_pressure_pa: float
    valve_nominal_flow_m3s: dict    # edge -> flow at the nominal pressure drop per edge
    valve_nominal_dp_pa: float


@dataclass(frozen=True)
class Io:
    sample_rate_hz: float
    io_delay_s: float
    adc_bits: int
    dac_bits: int
    position_range_m: tuple
    position_sensor_resolution_m: float
    valve_range_v: tuple
    pressure_range_pa: tuple


@dataclass(frozen=True)
class ProfileLimits:
    open_position_m: float
    mold_protection_start_m: float
    mold_protection_speed_mps: float
    die_kiss_position_m: float
    die_kiss_speed_mps: float
    margin_mold_protection_m: float
    margin_die_kiss_m: float
    mold_protection_force_limit_n: float


@dataclass(frozen=True)
class MachineSpec:
    geometry: Geometry
    bodies: Bodies
    compliance: Compliance
    friction: Friction
    clamping: Clamping
    cylinder: Cylinder
    hydraulics: Hydraulics
    io: Io
    profile: ProfileLimits
    source: str = field(default='', compare=False)
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def digest(self) -> str:
        """sha256 of the machine data as loaded (key order and YAML formatting do not count): the machine's
        identity, exchanged by the nodes when the graph forms (/graph/ready)."""
        import hashlib
        import json
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True, default=str).encode()).hexdigest()

    @classmethod
    def load(cls, path: str | Path | None = None) -> 'MachineSpec':
        path = Path(path) if path is not None else default_spec_path()
        try:
            text = path.read_text()
        except OSError as exc:
            raise SpecError(f'machine spec: cannot read {path}: {exc.strerror}') from exc
        try:
            tree = yaml.load(text, Loader=_SAFE_LOADER)
        except yaml.YAMLError as exc:
            raise SpecError(f'machine spec {path}: malformed YAML: {exc}') from exc
        if not isinstance(tree, dict):
            raise SpecError(f'machine spec {path}: top level must be a mapping')
        return cls.from_dict(tree, source=str(path))

    @classmethod
    def from_dict(cls, t: dict, source: str = '<dict>') -> 'MachineSpec':
        g = Geometry(
            l1_m=_num(t, 'geometry.L1_crosshead_pin_height', positive=True),
            l2_m=_num(t, 'geometry.L2_crosshead_link', positive=True),
            l4_m=_num(t, 'geometry.L4_rear_link', positive=True),
            l6_m=_num(t, 'geometry.L6_front_link', positive=True),
            y4_m=_num(t, 'geometry.Y4_apl_pivot_height'),
            y5_m=_num(t, 'geometry.Y5_lsp_pin_height'),
            x_offset_m=_num(t, 'geometry.x_offset', positive=True))

        def body(name, inertia=True):
            return Body(_num(t, f'bodies.{name}.mass', positive=True),
                        _num(t, f'bodies.{name}.inertia', nonneg=True) if inertia else 0.0)

        b = Bodies(crosshead=body('crosshead', False), l2=body('L2'), l4=body('L4'), l6=body('L6'),
                   lsp=body('lsp', False), apl=body('apl', False),
                   mold_max_on_lsp_kg=_num(t, 'bodies.mold.max_on_lsp', nonneg=True))
        c = Compliance(
            tie_bar_stiffness_n_per_m=_num(t, 'compliance.tie_bars.stiffness', positive=True),
            tie_bar_damping_ns_per_m=_num(t, 'compliance.tie_bars.damping', nonneg=True),
            l4_stiffness_n_per_m=_num(t, 'compliance.toggle_bars_x.L4', positive=True),
            l6_stiffness_n_per_m=_num(t, 'compliance.toggle_bars_x.L6', positive=True),
            toggle_damping_ns_per_m=_num(t, 'compliance.toggle_bars_x.damping', nonneg=True),
            die_kiss_stiffness=_num(t, 'compliance.die_kiss.stiffness', positive=True),
            die_kiss_damping_ns_per_m=_num(t, 'compliance.die_kiss.damping', nonneg=True),
            apl_clearance_m=_num(t, 'compliance.apl_adjustment_clearance', nonneg=True),
            apl_bearing_y_stiffness_n_per_m=_num(t, 'compliance.apl_bearing_y.stiffness', positive=True),
            apl_bearing_y_damping_ns_per_m=_num(t, 'compliance.apl_bearing_y.damping', nonneg=True),
            toggle_y_stiffness_n_per_m=tuple(_num(t, f'compliance.toggle_bars_y.{bar}', positive=True)
                                             for bar in ('L2', 'L4', 'L6')),
            toggle_y_damping_ns_per_m=_num(t, 'compliance.toggle_bars_y.damping', nonneg=True))
        f = Friction(_num(t, 'friction.mu_crosshead', nonneg=True), _num(t, 'friction.mu_lsp', nonneg=True),
                     _num(t, 'friction.g', positive=True))
        cl = Clamping(_num(t, 'clamping.max_clamp_force', positive=True),
                      _num(t, 'clamping.lock_position', nonneg=True))
        cy = Cylinder(_num(t, 'cylinder.piston_diameter', positive=True), _num(t, 'cylinder.rod_diameter', positive=True),
                      _num(t, 'cylinder.stroke', positive=True), _num(t, 'cylinder.input_limit_v', positive=True),
                      _num(t, 'cylinder.gain_n_per_v', positive=True),
                      _num(t, 'cylinder.gain_differential_n_per_v', positive=True))
        if cy.rod_diameter_m >= cy.piston_diameter_m:
            raise SpecError('machine spec: cylinder.rod_diameter must be smaller than cylinder.piston_diameter')
        flows = _get(t, 'hydraulics.valve.nominal_flow_l_per_min_at_35bar_per_edge')
        if not isinstance(flows, dict):
            raise SpecError('machine spec: hydraulics.valve.nominal_flow_l_per_min_at_35bar_per_edge must be a mapping')
        edges = {}
        for edge in ('P_A', 'A_T', 'P_B', 'B_T'):
            edges[edge] = _num(t, f'hydraulics.valve.nominal_flow_l_per_min_at_35bar_per_edge.{edge}',
                               positive=True) * LPM_M3S
        h = Hydraulics(_num(t, 'hydraulics.supply_pressure_bar', positive=True) * BAR_PA,
                       _num(t, 'hydraulics.pump_max_flow_l_per_min', positive=True) * LPM_M3S,
                       _num(t, 'hydraulics.tank_pressure_bar', nonneg=True) * BAR_PA, edges, 35.0 * BAR_PA)

        def pair(dotted, scale=1.0):
            v = _get(t, dotted)
            if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)
                    and v[0] < v[1]):
                raise SpecError(f'machine spec: {dotted!r} must be [low, high] with low < high, got {v!r}')
            return (float(v[0]) * scale, float(v[1]) * scale)

        def bits(dotted):
            v = _get(t, dotted)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 24:
                raise SpecError(f'machine spec: {dotted!r} must be an integer in 1..24, got {v!r}')
            return v

        io = Io(_num(t, 'io.sample_rate_hz', positive=True), _num(t, 'io.io_delay_s', nonneg=True),
                bits('io.adc_bits'), bits('io.dac_bits'), pair('io.position_range_m'),
                _num(t, 'io.position_sensor_resolution_m', positive=True), pair('io.valve_range_v'),
                pair('io.pressure_range_bar', BAR_PA))
        p = ProfileLimits(_num(t, 'profile.open_position', positive=True),
                          _num(t, 'profile.mold_protection_start', positive=True),
                          _num(t, 'profile.mold_protection_speed', positive=True),
                          _num(t, 'profile.die_kiss_position', positive=True),
                          _num(t, 'profile.die_kiss_speed', positive=True),
                          _num(t, 'profile.safety_margins_m.mold_protection', nonneg=True),
                          _num(t, 'profile.safety_margins_m.die_kiss', nonneg=True),
                          _num(t, 'profile.mold_protection_force_limit_n', positive=True))
        if not p.die_kiss_position_m < p.mold_protection_start_m < p.open_position_m:
            raise SpecError('machine spec: need profile.die_kiss_position < profile.mold_protection_start '
                            '< profile.open_position')
        if p.open_position_m > cy.stroke_m:
            raise SpecError('machine spec: profile.open_position lies beyond cylinder.stroke')
        spec = cls(g, b, c, f, cl, cy, h, io, p, source=source, raw=t)
        # Import here: kinematics depends on this module's dataclasses only.
        from .errors import AssemblyError
        from .kinematics import Kinematics
        try:
            Kinematics(g).check_assembles(0.0, max(p.open_position_m, cy.stroke_m), key_hint='geometry')
        except AssemblyError as exc:
            msg = str(exc) if str(exc).startswith('machine spec') else f'machine spec geometry: {exc}'
            raise SpecError(msg) from None
        return spec

    def with_changes(self, **sections) -> 'MachineSpec':
        """A copy with whole sections replaced (e.g. `with_changes(friction=Friction(...))`)."""
        names = {f.name for f in fields(self)}
        for key in sections:
            if key not in names:
                raise SpecError(f'machine spec: unknown section {key!r}')
        return replace(self, **sections)


def spec_digest(path: str | Path | None = None) -> str:
    """`MachineSpec.digest` of the spec file a node's ``machine_spec`` parameter names ('' or None: the shipped
    one)."""
    return MachineSpec.load(path or None).digest()
