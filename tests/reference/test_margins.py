"""Zone margins of a recorded closing stroke (C2C tuner input)."""
import numpy as np
import pytest

from clamp_reference.errors import MarginError
from clamp_reference.margins import closing_margins

T = 1e-4


def _trace(speed_of_q, q0=1.62, q_end=0.001, reopen=True):
    """Integrate dq/dt = -speed(q) from q0 down to q_end (then optionally open again fast)."""
    t, q, v = [0.0], [q0], [-speed_of_q(q0)]
    while q[-1] > q_end:
        s = speed_of_q(q[-1])
        q.append(q[-1] - s * T)
        t.append(t[-1] + T)
        v.append(-speed_of_q(q[-1]))
    if reopen:                      # the opening afterwards must not matter
        for _ in range(2000):
            q.append(q[-1] + 1.0 * T)
            t.append(t[-1] + T)
            v.append(1.0)
    return np.array(t), np.array(q), np.array(v)


def _piecewise(q, points):
    """Speed linear in position between (q, speed) points (q descending)."""
    qs = [p[0] for p in points][::-1]
    ss = [p[1] for p in points][::-1]
    return float(np.interp(q, qs, ss))


def test_margins_of_a_synthetic_trace():
    # 1.1 m/s down to 0.6 m, linear (in q) to 0.66 at 0.5 m, 0.66 to 0.35, to 0.2 at 0.30, 0.2 on
    prof = [(1.62, 1.1), (0.6, 1.1), (0.5, 0.66), (0.35, 0.66), (0.30, 0.2), (0.0, 0.2)]
    t, q, v = _trace(lambda x: _piecewise(x, prof))
    m = closing_margins(t, q, v)
    # analytic crossings: 0.68 at q = 0.5 + 0.1 * 0.02 / 0.44, 0.24 at q = 0.30 + 0.05 * 0.04 / 0.46
    assert m.margin_mp_m == pytest.approx(0.5 + 0.1 * 0.02 / 0.44 - 0.41, abs=2e-5)
    assert m.margin_dk_m == pytest.approx(0.30 + 0.05 * 0.04 / 0.46 - 0.27, abs=2e-5)
    assert not m.mold_protection.violated and not m.die_kiss.violated
    assert m.mold_protection.speed_at_zone_mps == pytest.approx(0.66, abs=1e-6)
    assert m.die_kiss.speed_at_zone_mps == pytest.approx(0.2, abs=1e-6)


def test_too_late_deceleration_gives_negative_margin_and_violation():
    # still 0.9 m/s at 0.41 m, 0.68 reached at 0.38 m
    prof = [(1.62, 1.1), (0.45, 1.1), (0.38, 0.68), (0.36, 0.5), (0.29, 0.23), (0.0, 0.23)]
    t, q, v = _trace(lambda x: _piecewise(x, prof))
    m = closing_margins(t, q, v)
    assert m.margin_mp_m == pytest.approx(0.38 - 0.41, abs=2e-5)
    assert m.mold_protection.violated
    assert m.mold_protection.speed_at_zone_mps > 0.68
    assert not m.die_kiss.violated and m.margin_dk_m > 0


def test_overshoot_back_above_the_limit_counts_from_the_last_crossing():
    # dips to 0.60 at 0.55 m, back to 0.70 at 0.50 m, down to 0.60 at 0.46 m
    prof = [(1.62, 1.1), (0.6, 1.1), (0.55, 0.60), (0.50, 0.70), (0.46, 0.60), (0.30, 0.2), (0.0, 0.2)]
    t, q, v = _trace(lambda x: _piecewise(x, prof))
    m = closing_margins(t, q, v)
    assert m.mold_protection.reached_position_m == pytest.approx(0.50 - 0.04 * 0.02 / 0.10, abs=2e-5)


def test_bad_input_is_named():
    with pytest.raises(MarginError, match='velocity_mps'):
        closing_margins([0, 1, 2], [1, 0.5, 0], [0, np.nan, 0])
    with pytest.raises(MarginError, match='lengths'):
        closing_margins([0, 1], [1, 0.5, 0], [0, 1, 0])
    with pytest.raises(MarginError, match='t_s'):
        closing_margins([0, 0, 1], [1, 0.5, 0], [0, 1, 0])
