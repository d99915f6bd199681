"""A stand-in machine for issue 13 must-show 5: a plant that is NOT the twin, attached to the emulator only
through the plant interface (clamp_plant.interface: ``dt_s``, ``output``, ``step(valve_v, differential_on)``).

It composes the project's hydraulic plant (clamp_plant.build.build_plant on a deviated copy of the split-A
fitted-model file, the twin of the measured machine A) and adds, around it:

* spool hysteresis (play): a play of width ``spool_play`` (a fraction of the full opening, u_full =
  cylinder.input_limit_v = 10 V: 3 % = 0.3 V) between the valve command and the spool: the command the spool
  follows, u_s, moves only once the command u has left the band u_s +- b(u)/2, u_s <- clip(u_s, u - b(u)/2,
  u + b(u)/2), u clipped to +-u_full (the spool's stroke) first; the project's spool lag then acts on u_s. A
  reversing command therefore moves the spool only after it has travelled the play. The width is full from
  |u| >= ``play_knee_v`` (1 V, 10 % opening) and falls linearly to 0 at 0 V, b(u) = b min(1, |u| / u_knee): the
  spool is spring-centred (a proportional solenoid's force hysteresis grows with its current; at no current the
  centring springs hold the spool in the middle). A constant play down to 0 V would leave the critically lapped
  spool open by b/2 at "0 V": measured, the sidecar stock controller's hold (no position loop) then pushes the
  crosshead out of the plant's range (-15 mm) already at 1 % play and to a lock of -5.6 mm at 0.2 %, so the
  stock controller could not have run that machine; the recordings come from it. Applied to the command handed to
  the plant's ``step`` (the interface's input): the project plant is not edited. OUTSIDE the candidate library:
  clamp_analysis/candidates.py (force-gain channel: deadband, delay, lag, gain, pressure-flow, pump limit,
  compliance; clearance_backlash is the APL's mechanical play in the clamp chain, not the valve) and
  hydraulic_channel.HYDRAULIC_CANDIDATES (spool lag, command delay, spool overlap = a memoryless deadband, oil
  compliance, valve flow, pump flow, changeover, pump droop, piston leakage) have no hysteresis, no memory in the
  command path;
* a laminar seal leak across the piston, A <-> B: Q_leak = C_L (p_A - p_B) [m^3/s] taken out of chamber A and
  put into chamber B, dp_A = -beta / V_A Q_leak dt, dp_B = +beta / V_B Q_leak dt (the chamber mass balances of
  clamp_plant.hydraulics with one more flow). It is applied between the plant's periods (Lie splitting over the
  1 ms period, the exact relaxation of the two-volume exchange: unconditionally stable), on the plant's public
  state list ``x`` (spool, p_A, p_B, ... from ``n_base``). The project's plant is not edited and does not know it.
  Since the stand-in was made, the project plant has a piston leakage (HydraulicParams
  leakage_conductance_m3_per_s_pa, Q = G (p_A - p_B): the same law) and the library its candidate
  `piston_leakage`: for the leak the fit is a recall check (is it found, with what G against C_L);
* pressure-sensor noise (Gaussian, 0.15 bar, the sample-to-sample scatter of M01's hold: 0.16 / 0.18 bar) on the
  sampled chamber pressures; the cylinder force it reports is p_A A_A - p_B A_B of the noisy pressures (what a
  machine with pressure transducers measures). Position, velocity and the forces are the true ones (the summaries
  judge zone speeds on them).

Deviations of the stand-in from the split-A twin, set before any fit (the Monte-Carlo band of must-show 4 for
comparison; "eroding" = the direction that costs safety margin against the zones):

| quantity | stand-in | Monte-Carlo band | why that direction should erode the margin (the claim, set before any fit) | measured alone (closing 10 t, margins MP / DK; base 164.1 / 53.7 mm) |
|---|---|---|---|---|
| viscous friction (spec mu, both bodies) and the fitted Coulomb / viscous effects | +20 % | +-10 % | a larger load takes pressure drop from the meter-in edge: the feed-forward (nominal drop) opens too little, the PI winds up on the fast stroke and the deceleration starts from a wound-up integrator | 142.0 / 18.6 mm: erodes both (opposite -20 %: 182.5 / 83.4) |
| LSP + mold mass and crosshead mass | +10 % | +-5 % | more inertia to brake before the mold-protection and die-kiss zones with the same valve and oil column | 151.2 / 56.3 mm: erodes MP, not DK (opposite: 177.0 / 59.3) |
| valve flow (all four edges) | -15 % | +-10 % | less braking authority of the meter-out edge; must-show 4's Monte-Carlo lost its die-kiss margin at valve flow ~ -9 % | 160.5 / -35.0 mm, a die-kiss violation: erodes (opposite +15 %: 165.1 / 94.3) |
| spool time constant | +50 % | +-30 % | the valve follows the deceleration command later | 163.1 / 73.7 mm: does NOT erode (adds DK margin; the opposite x0.5 gives 165.1 / 45.8) |
| bulk modulus | -40 % | -30 / +20 % | a softer oil column: lower frequency, less damping, a larger surge at the differential switch | 166.1 / 70.6 mm: does NOT erode (opposite x1.4: 162.5 / 57.7) |
| pump flow | 0 % | +-5 % | not changed (a smaller pump flow slows the pump-limited stroke: it would add margin) | - |
| seal leak A <-> B (laminar) | C_L = 1.0e-11 m^3/(s Pa): 0.1 l/s at 100 bar | not modelled | outside the candidate library when made; now the library's `piston_leakage` (a recall check) | 162.0 / 59.0 mm (about neutral); it lets the stock controller's hold (no position loop) drift through the lock |
| spool hysteresis (play) | 3 % of the full opening: 0.3 V (from 1 V on; 0 at 0 V) | not modelled (outside the library) | a reversing (braking) command reaches the spool 0.3 V later: the meter-out edge opens later at each deceleration | stage `directions` (reports/standin/report.md) |
| all together | | | | 1.0 / -44.2 mm, 2 violations (the split-A-tuned flow-valve controller, no refit) |

The last column: `benchmarks/standin_deploy.py` stage `directions` (reports/standin/report.md), the flow-valve
controller with the hydraulic profile and the split-A feed-forward, each deviation alone on the split-A twin through
this wrapper. Two of the five claimed directions (spool lag, bulk modulus) did not hold there; the deviations were
not changed after the measurement (they are the ones the recordings, the fit and the tuning were made with).
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from clamp_plant.build import build_plant
from clamp_plant.params import validate as plant_values

ROOT = Path(__file__).resolve().parents[2]
BASE_MODEL = ROOT / 'reports' / 'validation' / 'split_A' / 'fitted_model.json'   # the twin of machine A
MACHINE_ID = 'standin'       # the recordings' machine_id (clamp validate refuses two machines in one fit)
BAR = 1.0e5


@dataclass(frozen=True)
class Deviations:
    """The stand-in's deviations from the base twin (factors; leak coefficient in m^3/(s Pa))."""

    friction: float = 1.20
    mass: float = 1.10
    valve_flow: float = 0.85
    spool_lag: float = 1.50
    bulk_modulus: float = 0.60
    pump_flow: float = 1.00
    leak_m3_per_s_pa: float = 1.0e-11
    pressure_noise_pa: float = 0.15 * BAR
    spool_play: float = 0.03          # play (hysteresis width) between command and spool, fraction of full opening
    play_knee_v: float = 1.0          # the play's full width from this |command| on; 0 at 0 V (spring-centred)

    def table(self) -> list[dict]:
        """The deviations as rows (for the report), with the Monte-Carlo band they exceed."""
        return [{'quantity': 'friction', 'factor': self.friction, 'band': '+-10 %'},
                {'quantity': 'mass (LSP + mold, crosshead)', 'factor': self.mass, 'band': '+-5 %'},
                {'quantity': 'valve flow', 'factor': self.valve_flow, 'band': '+-10 %'},
                {'quantity': 'spool time constant', 'factor': self.spool_lag, 'band': '+-30 %'},
                {'quantity': 'bulk modulus', 'factor': self.bulk_modulus, 'band': '-30 / +20 %'},
                {'quantity': 'pump flow', 'factor': self.pump_flow, 'band': '+-5 %'},
                {'quantity': 'seal leak A<->B [m^3/(s Pa)]', 'factor': self.leak_m3_per_s_pa, 'band': 'none'},
                {'quantity': 'spool play (hysteresis) [fraction of full opening]', 'factor': self.spool_play,
                 'band': 'none'}]


NOMINAL = Deviations()
NONE = Deviations(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0)     # the base twin itself, through the same wrapper


def deviated_model_doc(base_model: Path, dev: Deviations, mold_mass_kg: float = 0.0) -> dict:
    """The base fitted-model document with the library-expressible deviations applied (friction effects scaled,
    the mass errors raised by (mass - 1) x the total masses: crosshead, LSP + ``mold_mass_kg``; the hydraulic
    actuator scaled as tune.varied_model_file does). The spec's viscous friction goes through the plant parameter
    friction_scale (build_plant); the masses through the MassError entry (the plant refuses a mold above 15 t, so
    the mold's 10 % are LSP mass, where the mold sits)."""
    from clamp_plant.build import load_machine
    from clamp_plant.hydraulics import HydraulicParams
    from clamp_plant.model_file import hydraulic_params
    doc = json.loads(Path(base_model).read_text())
    spec, _, meta = load_machine({'fitted_model': str(base_model), 'machine_spec': '', 'mold_mass_kg': 0.0,
                                  'lsp_mass_scale': 1.0, 'actuator': 'hydraulic'})
    hp = hydraulic_params(meta) if meta.get('hydraulic_parameters') else HydraulicParams()
    flow_scale = float(meta.get('spec_changes', {}).get('hydraulics.valve_flow_scale', 1.0))
    crosshead_total = spec.bodies.crosshead.mass_kg
    lsp_total = spec.bodies.lsp.mass_kg + mold_mass_kg
    for e in doc['effects']:
        p = e.get('parameters') or {}
        if e.get('class') in ('CoulombFriction', 'ViscousFriction', 'StretchFriction', 'StribeckFriction'):
            for k in ('force_n', 'coefficient_ns_per_m', 'coulomb_n', 'static_n'):
                if k in p:
                    p[k] = p[k] * dev.friction
        if e.get('class') == 'MassError':
            crosshead_total += p.get('crosshead_kg', 0.0)
            lsp_total += p.get('lsp_kg', 0.0)
    for e in doc['effects']:
        if e.get('class') == 'MassError':
            e['parameters']['crosshead_kg'] += (dev.mass - 1.0) * crosshead_total
            e['parameters']['lsp_kg'] += (dev.mass - 1.0) * lsp_total
    doc['effects'].append({
        'name': 'standin_deviation', 'class': None, 'category': 'valve_pressure_flow', 'channel': 'actuator',
        'actuator': 'hydraulic', 'parameters': {}, 'uncertainty': {},
        'spec_changes': {'hydraulics.valve_flow_scale': flow_scale * dev.valve_flow,
                         'hydraulics.pump_max_flow_m3s': spec.hydraulics.pump_max_flow_m3s * dev.pump_flow},
        'hydraulic_parameters': {'spool_time_constant_s': hp.spool_time_constant_s * dev.spool_lag,
                                 'bulk_modulus_pa': hp.bulk_modulus_pa * dev.bulk_modulus}})
    doc['provenance'] = {**(doc.get('provenance') or {}), 'standin': {'base_model': str(base_model),
                                                                      'deviations': dev.__dict__}}
    return doc


class StandinMachine:
    """Builds stand-in plants (one per run: mold mass, clamp setting, start position) for the deviations ``dev``;
    the deviated model file (the stand-in's truth, not known to the twin) is written into ``folder``."""

    def __init__(self, folder: Path, dev: Deviations = NOMINAL, base_model: Path = BASE_MODEL, seed: int = 0):
        self.dev = dev
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.base_model = Path(base_model)
        self.model_file = self.truth_file(0.0)
        self._seed = seed
        self._runs = 0

    def truth_file(self, mold_mass_kg: float) -> Path:
        """The deviated model file of a mold mass (the stand-in's truth; written once, atomically)."""
        key = hashlib.sha256((json.dumps(self.dev.__dict__, sort_keys=True) + str(self.base_model)).encode())
        path = self.folder / f'standin_truth_{key.hexdigest()[:10]}_{mold_mass_kg:.0f}kg.json'
        if not path.exists():
            tmp = path.with_suffix('.tmp')
            tmp.write_text(json.dumps(deviated_model_doc(self.base_model, self.dev, mold_mass_kg), indent=1) + '\n')
            tmp.replace(path)
        return path

    def contact_position_m(self, mold_mass_kg: float, clamp_percent: float = 100.0) -> float:
        """Where the mold halves touch on this machine (the set-up an operator knows: the reference's q_contact)."""
        from clamp_plant.build import die_kiss_position
        return die_kiss_position(plant_values({'actuator': 'hydraulic', 'clamp_percent': clamp_percent,
                                               'fitted_model': str(self.truth_file(mold_mass_kg))}))

    def plant(self, mold_mass_kg: float, clamp_percent: float = 100.0, q0_m: float = 1.62) -> 'StandinPlant':
        values = plant_values({'actuator': 'hydraulic', 'fitted_model': str(self.truth_file(mold_mass_kg)),
                               'mold_mass_kg': mold_mass_kg, 'clamp_percent': clamp_percent,
                               'initial_position_m': q0_m, 'friction_scale': self.dev.friction})
        self._runs += 1
        return StandinPlant(build_plant(values), self.dev, np.random.default_rng([self._seed, self._runs]))


class StandinPlant:
    """The in-process plant interface around a project hydraulic plant plus the spool play, the seal leak and the
    pressure noise."""

    def __init__(self, inner, dev: Deviations, rng: np.random.Generator):
        self._inner = inner
        self.dt_s = inner.dt_s
        self._dev = dev
        self._rng = rng
        m = inner.model
        self._act = m.actuator
        self._i_pa = m.n_base + self._act.state_names.index('p_a_pa')
        self._i_pb = m.n_base + self._act.state_names.index('p_b_pa')
        self._beta = self._act.params.bulk_modulus_pa
        self._floor = self._act.params.cavitation_pressure_pa
        self._i_spool = m.n_base + self._act.state_names.index('spool')
        self.full_opening_v = self._act.full_opening_v
        self.play_v = dev.spool_play * self.full_opening_v       # the backlash width b [V]
        self.spool_command_v = 0.0           # u_s: the command the spool follows (at rest: centred)
        self.leak_volume_m3 = 0.0            # oil passed A -> B so far (for the report)
        self.output = self._sensed(inner.output)

    def _sensed(self, out):
        s = self._dev.pressure_noise_pa
        if s <= 0.0:
            return out
        p_a = out.p_a_pa + s * float(self._rng.standard_normal())
        p_b = out.p_b_pa + s * float(self._rng.standard_normal())
        a_a, a_b = self._act.area_a_m2, self._act.area_b_m2
        return replace(out, p_a_pa=p_a, p_b_pa=p_b, cylinder_force_n=p_a * a_a - p_b * a_b)

    def _leak(self) -> None:
        c = self._dev.leak_m3_per_s_pa
        if c <= 0.0:
            return
        x = self._inner.x
        q = x[0]
        v_a, v_b = self._act.chamber_volumes_m3(q)
        p_a, p_b = max(x[self._i_pa], self._floor), max(x[self._i_pb], self._floor)
        rate = c * self._beta * (1.0 / v_a + 1.0 / v_b)       # relaxation rate of p_A - p_B [1/s]
        volume = c * (p_a - p_b) * (1.0 - math.exp(-rate * self.dt_s)) / rate   # oil A -> B over the period
        x[self._i_pa] -= self._beta / v_a * volume
        x[self._i_pb] += self._beta / v_b * volume
        self._inner.x = x
        self.leak_volume_m3 += volume

    @property
    def spool_opening(self) -> float:
        """The spool's opening x in [-1, 1] (the project plant's state: what the play acts on)."""
        return float(self._inner.x[self._i_spool])

    def _played(self, valve_v: float) -> float:
        """The play: u_s <- clip(u_s, u - b(u)/2, u + b(u)/2), b(u) = b min(1, |u| / u_knee), u clipped to the
        spool's stroke first."""
        if self.play_v <= 0.0 or not math.isfinite(valve_v):
            return valve_v                    # (a non-finite command: the project plant refuses it)
        u = min(max(valve_v, -self.full_opening_v), self.full_opening_v)
        half = 0.5 * self.play_v * min(1.0, abs(u) / self._dev.play_knee_v)
        self.spool_command_v = min(max(self.spool_command_v, u - half), u + half)
        return self.spool_command_v

    def step(self, valve_v: float, differential_on: bool = False):
        self._leak()
        out = self._inner.step(self._played(valve_v), differential_on)
        self.output = self._sensed(out)
        return self.output
