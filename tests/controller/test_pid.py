"""Discrete 20-sim PID: terms, anti-windup, bumpless transfer, gain validation."""
import math

import numpy as np
import pytest

from clamp_controller.errors import PidError
from clamp_controller.pid import Pid, PidGains

T = 1e-3


def test_proportional_and_output_limit():
    pid = Pid(PidGains(kp=2.0, u_max=5.0))
    assert pid.step(1.5, T).command == pytest.approx(3.0)
    out = pid.step(4.0, T)
    assert out.command == 5.0 and out.saturated
    assert pid.step(-4.0, T).command == -5.0


def test_integral_ramps_with_kp_over_tau_i():
    pid = Pid(PidGains(kp=2.0, tau_i=0.5, u_max=100.0))
    e = 0.3
    u = [pid.step(e, T).command for _ in range(1001)]
    # u_k = Kp e + Kp/tau_i e k T (forward Euler: the integral enters one sample later)
    assert u[0] == pytest.approx(2.0 * e)
    assert u[1000] == pytest.approx(2.0 * e + 2.0 / 0.5 * e * 1000 * T, rel=1e-12)


def test_filtered_derivative_matches_continuous_response():
    kp, td, beta = 1.0, 0.1, 0.2
    pid = Pid(PidGains(kp=kp, tau_d=td, beta=beta, u_max=1e6))
    pid.step(0.0, T)
    slope = 2.0   # ramp error: D -> Kp td slope (1 - exp(-t / (beta td)))
    d = [pid.step(slope * k * T, T).d for k in range(1, 201)]
    t = np.arange(1, 201) * T
    cont = kp * td * slope * (1 - np.exp(-t / (beta * td)))
    assert d[-1] == pytest.approx(kp * td * slope, rel=1e-3)
    assert np.max(np.abs(np.array(d) - cont)) < 0.03 * kp * td * slope   # backward-Euler error


def test_derivative_on_measurement_has_no_setpoint_kick():
    pid = Pid(PidGains(kp=1.0, tau_d=0.05, beta=0.1, u_max=100.0))
    pid.step(0.0, T, derivative_error=0.0)
    kick = pid.step(1.0, T).d                          # setpoint step through the error
    pid2 = Pid(PidGains(kp=1.0, tau_d=0.05, beta=0.1, u_max=100.0))
    pid2.step(0.0, T, derivative_error=0.0)
    no_kick = pid2.step(1.0, T, derivative_error=0.0).d   # measurement unchanged
    assert kick > 1.0 and no_kick == 0.0


def _windup_recovery(mode):
    pid = Pid(PidGains(kp=1.0, tau_i=0.05, u_max=1.0, anti_windup=mode, tt=0.02))
    for _ in range(500):
        pid.step(2.0, T)          # saturated for 0.5 s
    for k in range(5000):
        if pid.step(-0.2, T).command < 1.0 - 1e-9:
            return k
    return 5000


def test_anti_windup_shortens_the_recovery_from_saturation():
    none, back, clamp = (_windup_recovery(m) for m in ('none', 'back_calculation', 'clamping'))
    assert back < none / 5 and clamp < none / 5, (none, back, clamp)


def test_clamping_freezes_the_integrator_only_in_the_saturating_direction():
    pid = Pid(PidGains(kp=1.0, tau_i=0.1, u_max=1.0, anti_windup='clamping'))
    for _ in range(100):
        pid.step(5.0, T)
    frozen = pid.integral
    pid.step(5.0, T)
    assert pid.integral == frozen
    pid.step(-0.1, T)
    assert pid.integral < frozen


def test_bumpless_enable():
    pid = Pid(PidGains(kp=4.0, tau_i=0.2, tau_d=0.01, u_max=10.0))
    pid.disable()
    assert pid.step(0.3, T, u_offset=1.0).command == 1.0
    pid.enable(command=3.5, error=0.3, u_offset=1.0)
    assert pid.step(0.3, T, u_offset=1.0).command == pytest.approx(3.5)


def test_bumpless_gain_change():
    pid = Pid(PidGains(kp=2.0, tau_i=0.3, tau_d=0.02, beta=0.2, u_max=10.0))
    e = [0.2 + 0.1 * math.sin(k * T * 20) for k in range(300)]
    u = [pid.step(x, T).command for x in e[:150]]
    pid.set_gains(PidGains(kp=6.0, tau_i=0.1, tau_d=0.05, beta=0.2, u_max=10.0))
    u += [pid.step(x, T).command for x in e[150:]]
    jumps = np.abs(np.diff(u))
    assert jumps[149] < 5 * np.max(jumps[:148])     # no jump at the change
    hard = Pid(PidGains(kp=2.0, tau_i=0.3, tau_d=0.02, beta=0.2, u_max=10.0))
    v = [hard.step(x, T).command for x in e[:150]]
    hard.set_gains(PidGains(kp=6.0, tau_i=0.1, tau_d=0.05, beta=0.2, u_max=10.0), bumpless=False)
    v.append(hard.step(e[150], T).command)
    assert abs(v[-1] - v[-2]) > 0.5                  # without bumpless transfer it does jump


@pytest.mark.parametrize('kwargs, name', [
    (dict(kp=-1.0), 'kp'), (dict(kp=1.0, tau_i=0.0), 'tau_i'), (dict(kp=1.0, tau_d=-0.1), 'tau_d'),
    (dict(kp=1.0, beta=0.0), 'beta'), (dict(kp=1.0, beta=1.5), 'beta'), (dict(kp=1.0, tt=0.0), 'tt'),
    (dict(kp=1.0, anti_windup='magic'), 'anti_windup'), (dict(kp=1.0, u_max=0.0), 'u_max')])
def test_gains_validate_themselves(kwargs, name):
    with pytest.raises(PidError, match=name):
        PidGains(**kwargs)


def test_no_integral_with_infinite_tau_i_and_bad_dt():
    pid = Pid(PidGains(kp=1.0, tau_i=math.inf))
    for _ in range(100):
        out = pid.step(0.5, T)
    assert out.command == pytest.approx(0.5)
    with pytest.raises(PidError, match='dt'):
        pid.step(0.5, 0.0)
