"""Cycle-to-cycle tuning (clamp_harness.tune): the step rule, and C2C on a small closed-loop case."""
import math

import pytest

from clamp_harness.scenarios import RunOptions
from clamp_controller.pid import Pid, PidGains
from clamp_harness.tune import (CycleVariation, Model, RobustBand, StepRule, TuneError, is_step_safe, local_model,
                                pessimistic_margin, propose, tune)
from clamp_reference.errors import ProfileError
from clamp_reference.profile import ProfileParams

RULE = StepRule()


# ------------------------------------------------------------------------------- the step rule
def test_slope_from_the_last_two_cycles():
    # closing point: moving it DOWN 50 mm cost 60 mm of margin -> slope 1.2 per metre towards the zone
    model = local_model([(0.75, 0.150), (0.70, 0.090)], later_sign=-1.0, rule=RULE)
    assert model.measured_slope and model.slope == pytest.approx(1.2)
    assert model.margin_m == 0.090
    # opening point (later = up): +40 mm cost 12 mm
    model = local_model([(1.35, 0.070), (1.39, 0.058)], later_sign=+1.0, rule=RULE)
    assert model.slope == pytest.approx(0.3)


def test_step_predicted_unsafe_is_refused():
    """Data of the last cycles say the margin drops 3 mm per mm: a 10 mm step from a 25 mm margin is
    predicted to end below zero and is refused; propose() never returns a step the rule calls unsafe."""
    model = local_model([(0.640, 0.055), (0.630, 0.025)], later_sign=-1.0, rule=RULE)
    assert model.slope == pytest.approx(3.0)
    assert pessimistic_margin(model, 0.010, RULE) < 0.0
    assert not is_step_safe(model, 0.010, RULE)
    p = propose(model, target_m=-0.05, rule=RULE)          # a target that would pull it into the zone
    assert p.limited_by in ('safety', 'refused')
    assert is_step_safe(model, p.d_m, RULE)
    assert pessimistic_margin(model, p.d_m, RULE) >= RULE.guard_m - 1e-12
    # a margin already below the guard moves the point away from the zone
    low = Model(margin_m=0.002, slope=1.0, sigma_m=0.001, measured_slope=True)
    back = propose(low, target_m=0.030, rule=RULE)
    assert back.d_m < 0.0 and back.limited_by == 'back_off'


def test_step_is_limited_and_aims_at_the_target():
    far = Model(margin_m=0.150, slope=1.0, sigma_m=0.0015, measured_slope=True)
    p = propose(far, 0.030, RULE)
    assert p.d_m == pytest.approx(RULE.max_step_m) and p.limited_by == 'max_step'
    near = Model(margin_m=0.040, slope=1.0, sigma_m=0.0015, measured_slope=True)
    assert propose(near, 0.030, RULE).d_m == pytest.approx(0.010)


def test_bad_rule_and_tune_arguments_are_named():
    with pytest.raises(TuneError, match='max_step_m'):
        StepRule(max_step_m=0.0)
    with pytest.raises(TuneError, match='cycles'):
        tune('closing', RunOptions(), 0)
    with pytest.raises(TuneError, match='sideways'):
        tune('sideways', RunOptions(), 3)


def test_band_corners_span_every_nonzero_axis():
    corners = RobustBand(friction_fraction=0.1, mass_fraction=0.05, gain_fraction=0.0).corners()
    assert len(corners) == 4
    assert {c['friction_scale'] for c in corners} == {0.9, 1.1}
    assert {c['lsp_mass_scale'] for c in corners} == {0.95, 1.05}
    assert all('gain_scale' not in c for c in corners)
    with pytest.raises(TuneError, match='friction_fraction'):
        RobustBand(friction_fraction=0.6)


def test_pid_output_rescaled_keeps_force_continuous():
    """Differential switch: the plant gain rises 14100 -> 31300 N/V; the PID output must shrink by the
    same ratio so the force it stands for does not jump (the integrator carried it)."""
    pid = Pid(PidGains(kp=2.0, tau_i=0.1, tau_d=0.0, beta=0.1, u_max=10.0))
    for _ in range(50):
        before = pid.step(0.3, 1e-3).command
    pid.rescale_output(14100.0 / 31300.0)
    after = pid.step(0.3, 1e-3).command
    growth = pid.gains.kp / pid.gains.tau_i * 0.3 * 1e-3       # the integration step after `before`
    assert after == pytest.approx((before + growth) * 14100.0 / 31300.0, rel=1e-9)


# ------------------------------------------------------------------------- profile validation
@pytest.mark.parametrize('changes, name', [
    ({'q_dec1': 0.64, 'q_dec2': 0.50}, 'q_dec2'),    # restarts the ramp so early the reference is too fast at 0.41 m
    ({'q_dec1': 0.55, 'q_dec2': 0.50}, 't_dec1'),    # dec1 cannot bring the reference down to 0.68 m/s by 0.41 m
    ({'v_mp': 0.69}, 'v_mp'),                        # above the mold protection limit
])
def test_profile_that_cannot_be_met_is_rejected_naming_the_parameter(changes, name):
    with pytest.raises(ProfileError) as info:
        ProfileParams(**changes)
    assert info.value.parameter == name


# ------------------------------------------------------------------------------ closed loop C2C
def test_c2c_converges_without_violations_and_shortens_the_cycle():
    """Opening (the shorter stroke, ~0.4 s per cycle) with variation: converges on the 20 mm target,
    never violates, and the tuned cycle is shorter than the stock one."""
    lines = []
    opts = RunOptions(overrides={'plant': {'initial_position_m': 0.00512}, 'reference': {'q_open': 1.61178}},
                      use_ff=True)
    out = tune('opening', opts, 10, log=lines.append, seed=3, variation=CycleVariation(),
               band=RobustBand(friction_fraction=0.10, mass_fraction=0.0, gain_fraction=0.02))
    assert out['violations'] == 0
    assert out['converged'] and out['converged_cycle'] <= 10
    last = out['cycles'][-1]
    assert abs(last['robust_margins_m']['opening'] - 0.020) <= 0.002         # the worst of the band corners
    assert last['margins_m']['opening'] >= last['robust_margins_m']['opening']
    assert all(r['corner_violations'] == 0 for r in out['cycles'])
    assert out['cycles'][0]['decel_points_m']['q_open_dec'] == pytest.approx(1.35)      # stock start
    assert out['final_duration_s'] < out['baseline_duration_s'] - 0.1
    assert out['reduction_percent'] == pytest.approx(
        100 * (out['baseline_duration_s'] - out['final_duration_s']) / out['baseline_duration_s'])
    assert len(lines) >= len(out['cycles']) and lines[0].startswith('cycle 1/10')
    for row in out['cycles']:
        assert set(row) >= {'duration_s', 'decel_points_m', 'margins_m', 'violations'}
        assert math.isfinite(row['duration_s']) and row['margins_m']['opening'] > 0.0


def test_keyboard_interrupt_returns_the_finished_cycles():
    calls = []

    def log(msg):
        calls.append(msg)
        if msg.startswith('cycle 2/'):
            raise KeyboardInterrupt

    opts = RunOptions(overrides={'plant': {'initial_position_m': 0.00512}, 'reference': {'q_open': 1.61178}})
    out = tune('opening', opts, 5, log=log, variation=CycleVariation(0.0, 0.0, 0.0, 0.0), band=None)
    assert out['interrupted'] and len(out['cycles']) == 2 and out['violations'] == 0


def test_tune_refuses_a_profile_whose_zone_rules_are_waived():
    """allow_zone_violation (the override for running a deliberately bad profile, Table 4-1 run 3) is never a
    tuning start: refused before any cycle runs, naming the parameter."""
    with pytest.raises(TuneError, match='allow_zone_violation'):
        tune('closing', RunOptions(overrides={'reference': {'allow_zone_violation': 1.0}}), 1, log=lambda m: None)
