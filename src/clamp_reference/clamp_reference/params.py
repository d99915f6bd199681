"""THE parameter table of clamp_reference (name, type, default, unit, range, description).

Defaults are the machine builder's stock profile settings (``profile`` block of the measurement
sidecars, e.g. ../shared/measurements/M01.json), which is what the real machine runs. The ranges
here are plain sanity ranges; whether a set of values can be met by the machine and the safety
zones is checked by :class:`clamp_reference.profile.ProfileParams` (needs the machine spec).

Names follow the stock controller's profile keys (v_ = speed magnitude [m/s], t_ = duration [s],
q_ = crosshead position [m], d_pos_ = distance [m]) so that a sidecar's ``profile`` block maps 1:1.
Sidecar keys that belong to the controller / supervisor (kx_lock, kx_open, ti_pos, ti_pos_open,
t_lock_lead, tau_soft_stop, tau_pos_bias, f_mold_protect, diff_off_frac) and the zone limits
(x_mp, v_mp_limit, x_dk, v_dk_limit: taken from the machine spec) are not in this table:
:data:`SIDECAR_KEYS_NOT_HERE` lists them so a sidecar block can be filtered.

Used by the node (declare_on_node) and by the in-process harness (validate_params); the helper
:func:`profile_values` splits a validated dict into the ProfileParams fields.
"""
from __future__ import annotations

from typing import Any, Mapping

from clamp_io.paramtable import Param, validate_params

from .errors import ReferenceError

SCENARIOS = ('closing', 'opening', 'cycle')

PROFILE_TABLE: tuple[Param, ...] = (
    # ---- closing, zone A -> B (section 2.2.2), differential circuit on ----
    Param('v_fast', float, 1.25, 'm/s', 'closing top speed |dq/dt| with the differential circuit on', 0.01, 3.0),
    Param('t_acc', float, 0.25, 's', 'closing acceleration time 0 -> v_fast (cycloidal ramp in time); 0.25 s '
          '(sidecar 0.3, peak 2 v_fast / t_acc = 10 m/s^2): the empty machine reaches the valve limit +-10 V in 16 % '
          'of the ramp, i.e. it accelerates at the maximum possible (section 4.7); a 15 t mold saturates the valve '
          'with any ramp and keeps 92 / 125 mm margins', 0.001, 5.0),
    Param('q_dec1', float, 0.75, 'm', 'crosshead position where the deceleration v_fast -> v_mp starts (tunable)', 0.0, 2.0),
    Param('v_mp', float, 0.64, 'm/s', 'mold-protection speed reference (zone B -> C), <= the zone limit; 0.64 '
          '(sidecar 0.66): 0.66 leaves 0.02 m/s to the 0.68 limit, less than the velocity tracking error, so the '
          'plateau overshoots crossed the limit before the zone', 0.01, 3.0),
    Param('t_dec1', float, 0.21, 's', 'deceleration time v_fast -> v_mp (cycloidal ramp in time); 0.21 (sidecar 0.25): '
          'with 0.25 s the ramp needs 236 mm, so with the points tuned to 30 / 20 mm it is still unfinished when the '
          'deceleration to v_dk must start (~0.43 m) and the profile check leaves no room for both targets; 0.21 s '
          '(peak 5.8 m/s^2, 15 t mold: no violation, margins 93 / 104 mm stock) keeps the stock closing at 2.649 s',
          0.001, 5.0),
    Param('q_diff_off', float, 0.45, 'm', 'position at which the differential circuit is switched off at the latest '
          '(it also goes off when the deceleration to v_dk starts)', 0.0, 2.0),
    Param('q_dec2', float, 0.5, 'm', 'crosshead position where the deceleration v_mp -> v_dk starts (tunable)', 0.0, 2.0),
    Param('v_dk', float, 0.225, 'm/s', 'die-kiss entry speed reference, <= the die-kiss limit', 0.001, 3.0),
    Param('t_dec2', float, 0.36, 's', 'deceleration time v_mp -> v_dk (cycloidal ramp in time)', 0.001, 5.0),
    # ---- clamping, zone C -> D ----
    Param('q_contact', float, 0.1751, 'm', 'crosshead position of die-kiss contact (mold halves touch); depends on the '
          'mold height set for the clamp force (M01/M02/M04/M05 at 100 %: 0.1751, M03 at 60 %: 0.1466)', 0.0, 2.0),
    Param('clamp_margin', float, 0.003, 'm', 'clamping starts when q <= q_contact + clamp_margin (or on a contact flag)',
          0.0, 0.1),
    Param('v_clamp', float, 0.6, 'm/s', 'clamping speed that builds the clamp force', 0.001, 3.0),
    Param('t_clamp_acc', float, 0.1, 's', 'acceleration time v_dk -> v_clamp (cycloidal ramp in time)', 0.001, 5.0),
    Param('k_lock', float, 20.0, '1/s', 'lock approach: |v_ref| = min(v_clamp, k_lock (q - q_lock))', 0.01, 1000.0),
    Param('q_lock', float, 0.001, 'm', 'lock position (toggle just below stretched), final position when clamped',
          0.0, 0.1),
    Param('d_pos_lock', float, 0.003, 'm', 'last distance before q_lock positioned by the controller PI position loop '
          '(hold phase, target_position_m = q_lock)', 1e-5, 0.1),
    Param('t_hold', float, 1.0, 's', 'hold time at the lock position (cycle); the closing scenario ends t_settle '
          'after the hold starts', 0.001, 600.0),
    # ---- opening, zone D -> C -> A (section 2.2.3) ----
    Param('v_ease0', float, 0.02, 'm/s', 'easing (clamp-force release) start speed', 0.0, 3.0),
    Param('v_ease1', float, 0.5, 'm/s', 'easing end speed (linear ramp in time from v_ease0)', 0.001, 3.0),
    Param('t_ease', float, 0.35, 's', 'easing ramp time v_ease0 -> v_ease1', 0.001, 5.0),
    Param('release_margin', float, 0.01, 'm', 'opening starts when q >= q_contact + release_margin', 0.0, 0.5),
    Param('v_open', float, 1.0, 'm/s', 'opening top speed', 0.01, 3.0),
    Param('t_acc_open', float, 0.3, 's', 'opening acceleration time v_ease1 -> v_open (cycloidal ramp in time)',
          0.001, 5.0),
    Param('q_open_dec', float, 1.35, 'm', 'position where the opening deceleration starts (S-curve in position, '
          'tunable)', 0.0, 2.0),
    Param('v_open_low', float, 0.2, 'm/s', 'speed at the end of the opening S-curve', 0.001, 3.0),
    Param('d_pos_open', float, 0.012, 'm', 'last distance before q_open: |v_ref| = v_open_low (q_open - q) / d_pos_open '
          '(k_open_pos: another gain), target_position_m = q_open (PI position loop)', 1e-5, 0.5),
    Param('q_open', float, 1.62, 'm', 'configured opening (final open position)', 0.1, 2.0),
    Param('pos_tolerance', float, 0.0002, 'm', 'final opening positioning counts as arrived at q >= q_open - '
          'pos_tolerance (M01: arrival recorded at the first ADC sample >= q_open, 0.37 mm short did not count; '
          'not a stock key)', 1e-6, 0.01),
    Param('dec1_overlap', float, 0.0, '-', '1: when q_dec2 fires while the ramp to v_mp is unfinished, that ramp keeps '
          'acting and the reference is the slower of both (the ramp to v_dk restarts from the current value with zero '
          'slope and alone stalls the deceleration at the mold-protection zone: with tuned points it left the reference '
          'at 0.66 m/s there); 0: stock behaviour (M01), the new ramp replaces the old', 0.0, 1.0),
    Param('hold_by_controller', float, 0.0, '-', '1: the hold starts when the controller asks for it (its command '
          'telegram\'s hold_request: the sidecar stock replica switches to hold by its own lock lead trigger on its '
          'velocity estimate, the machine\'s rule; docs/stock_controller.md), the hold time counted from the '
          'controller\'s tick; q <= q_lock is then the only position trigger (fallback); 0: at q - q_lock <= '
          'd_pos_lock (a request of the controller is followed as well)', 0.0, 1.0),
    Param('allow_zone_violation', float, 0.0, '-', '1: the zone rules of the profile check are waived (a deceleration '
          'point inside or after the zone it protects, the reference above a zone\'s limit speed where the zone starts: '
          'accepted); only to run a deliberately bad profile on purpose, the thesis\'s Table 4-1 run 3 ("too late", a '
          'limit violated), whose violation the supervisor and the run summary then show; refused by the tuner; '
          '0: every zone rule applies (the default of simulate, launch and tune)', 0.0, 1.0),
    Param('d_lock_law_end', float, 0.0, 'm', 'the lock law goes on in the hold: from the hold start (at d_pos_lock) '
          'v_ref = -k_lock (q - q_lock), target_position_m q_lock, until q - q_lock <= d_lock_law_end, then v_ref 0 (no '
          'step of v_ref at the switch; the lock declared at d_pos_lock while the approach goes on as the lock law: '
          'the flow-valve chain, docs/hydraulic_control.md); 0: v_ref 0 from the hold start (stock); < d_pos_lock',
          0.0, 0.1),
    Param('k_open_pos', float, 0.0, '1/s', 'final opening positioning from q_open - d_pos_open: |v_ref| = '
          'min(v_open_low, k_open_pos (q_open - q)); 0: v_open_low / d_pos_open (the linear law, stock)', 0.0, 1000.0),
    Param('t_settle', float, 0.3, 's', 'time at the final position (q_open, or lock in the closing scenario) '
          'before done', 0.001, 60.0),
)

NODE_TABLE: tuple[Param, ...] = (
    Param('scenario', str, 'cycle', '-', 'closing | opening | cycle', choices=SCENARIOS),
    Param('machine_spec', str, '', '-', 'machine spec YAML path (empty: the spec shipped with clamp_plant)'),
)

PARAM_TABLE: tuple[Param, ...] = PROFILE_TABLE + NODE_TABLE

PROFILE_KEYS = tuple(p.name for p in PROFILE_TABLE)

SIDECAR_KEYS_NOT_HERE = ('diff_off_frac', 'x_mp', 'v_mp_limit', 'x_dk', 'v_dk_limit', 'f_mold_protect',
                         'kx_lock', 't_lock_lead', 'kx_open', 'tau_soft_stop', 'tau_pos_bias', 'ti_pos', 'ti_pos_open')


class ParamTableError(ReferenceError):
    """A parameter value is unknown, of the wrong type or out of its table range (message names the key)."""


def validate(values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Complete ``values`` with the defaults and check types/ranges against :data:`PARAM_TABLE`."""
    return validate_params(PARAM_TABLE, values, error=ParamTableError)


def profile_values(values: Mapping[str, Any]) -> dict[str, float]:
    """The ProfileParams fields of a (validated) parameter dict."""
    return {k: float(values[k]) for k in PROFILE_KEYS if k in values}


#: the reference's own laws that a sidecar's profile block does not name, at the stock's value (the table's default): a
#: sidecar profile is the stock reference, whatever another actuator's planned profile sets (scenarios.HYDRAULIC_PROFILE)
STOCK_LAW_KEYS = ('d_lock_law_end', 'k_open_pos')


def from_sidecar_profile(block: Mapping[str, Any], hold_by_controller: bool = False) -> dict[str, float]:
    """The profile keys of a measurement sidecar's ``profile`` block (other keys dropped), with :data:`STOCK_LAW_KEYS`
    at the stock's value. ``hold_by_controller``: the hold at the controller's request (the block's t_lock_lead is the
    controller's trigger; for a run with the sidecar stock replica, which makes that request)."""
    defaults = {p.name: p.default for p in PROFILE_TABLE}
    values = {k: float(defaults[k]) for k in STOCK_LAW_KEYS}
    values.update({k: float(v) for k, v in block.items() if k in PROFILE_KEYS})
    if hold_by_controller:
        values['hold_by_controller'] = 1.0
    return values
