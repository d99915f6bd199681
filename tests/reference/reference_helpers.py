"""Helpers of the clamp_reference tests (imported by module name; conftest.py keeps the fixtures)."""
from clamp_reference.profile import ProfileGenerator

PERIOD_S = 1e-3


def follow_ideally(params, scenario, q0_m, n_max=20000):
    """Run the generator against an ideal follower: q_{k+1} = q_k + v_ref,k T; the generator sees M_{k-1}.

    Returns the list of (t_s, measured_q_m, Reference) until done (or n_max ticks).
    """
    gen = ProfileGenerator(params, scenario)
    q_true = q0_m
    measured_prev = q0_m
    out = []
    for k in range(n_max):
        t = k * PERIOD_S
        ref = gen.step(t, measured_prev)
        out.append((t, measured_prev, ref))
        measured_prev = q_true          # M_k = q(t_k), used at tick k+1
        q_true += ref.v_ref_mps * PERIOD_S
        if ref.done:
            break
    return out
