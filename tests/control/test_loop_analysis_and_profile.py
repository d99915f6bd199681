import math

import pytest

from clamp_controller.loop_analysis import margin_table, plant_position_tf
from clamp_reference.errors import ProfileError
from clamp_reference.profile import ProfileParams


def test_default_gains_have_positive_margins_on_the_grid():
    rows = margin_table()
    assert len(rows) == 10
    for r in rows:
        assert r.phase_margin_deg > 40.0, r
        assert r.gain_margin_db > 6.0, r
        assert 30.0 < r.crossover_rad_s < 90.0, r      # the schedule keeps the crossover ~constant


def test_too_high_crossover_loses_the_phase_margin():
    rows = margin_table(controller_values={'velocity_crossover_rad_s': 200.0})
    assert min(r.phase_margin_deg for r in rows) < 20.0


def test_plant_tf_dc_behaviour_is_an_integrator_with_gain_over_damping():
    import numpy as np
    b, a = plant_position_tf(4000.0, 40000.0, 31300.0, 1e-3)
    # velocity step response: x(z) (z-1)/T at z -> 1 equals g / c
    v_gain = np.polyval(b, 1.0) / np.polyval(np.polydiv(a, [1.0, -1.0])[0], 1.0) / 1e-3
    assert math.isclose(v_gain, 31300.0 / 40000.0, rel_tol=1e-6)


@pytest.mark.parametrize('kwargs, name', [
    ({'q_dec1': 0.40}, 'q_dec1'),                  # deceleration point inside the zone
    ({'v_fast': 2.0}, 'v_fast'),                   # above the pump-flow maximum
    ({'t_dec2': 2.0}, 't_dec2'),                   # cannot decelerate before the die-kiss position
    ({'v_mp': 0.70}, 'v_mp'),                      # above the zone limit
])
def test_impossible_profiles_are_rejected_naming_the_parameter(kwargs, name):
    with pytest.raises(ProfileError) as exc:
        ProfileParams(**kwargs)
    assert name in str(exc.value)


def test_unfinished_dec1_keeps_acting_after_q_dec2_with_overlap():
    """Tuned points (q_dec2 above the zone interrupts the ramp to v_mp): the stock restart of the ramp
    leaves the reference above 0.68 m/s at the zone (refused, naming q_dec2); with dec1_overlap the
    unfinished ramp keeps acting and the ideally followed reference is below v_mp + 0.02 there."""
    from clamp_reference.profile import ProfileGenerator
    with pytest.raises(ProfileError) as exc:
        ProfileParams(q_dec1=0.595, q_dec2=0.429)
    assert exc.value.parameter == 'q_dec2'
    params = ProfileParams(q_dec1=0.595, q_dec2=0.429, dec1_overlap=1.0)
    gen = ProfileGenerator(params, 'closing')
    q, t, at_zone = 1.62, 0.0, None
    while q > 0.30:
        r = gen.step(t, q)
        q += r.v_ref_mps * 1e-3
        t += 1e-3
        if at_zone is None and q <= 0.41:
            at_zone = -r.v_ref_mps
    assert at_zone <= params.v_mp + 0.02
