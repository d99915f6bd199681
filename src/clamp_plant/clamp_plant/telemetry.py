"""The plant's message payloads (layouts of clamp_io.topics), shared by node.py and the in-process harness,
so a lockstep ROS run and an in-process run record the same values."""
from __future__ import annotations

from clamp_io import topics

from .plant import PlantOutput

assert topics.ANALOG_FIELDS == ('tick', 'crosshead_position_m', 'p_a_pa', 'p_b_pa', 'cylinder_force_n')
assert topics.FORCES_FIELDS == ('tick', 'clamp_force_n', 'apl_force_n', 'cylinder_force_n')


def analog_row(k: int, o: PlantOutput) -> list:
    """/plant/analog tick k: Y_k = y(t_k) (`o` is the output at t_k)."""
    return [float(k), o.crosshead_position_m, o.p_a_pa, o.p_b_pa, o.cylinder_force_n]


def forces_row(k: int, o: PlantOutput) -> list:
    return [float(k), o.clamp_force_n, o.apl_force_n, o.cylinder_force_n]


def joint_state_values(o: PlantOutput) -> tuple:
    """The six values of /plant/state in `joint_state`'s order: position, velocity, effort of each joint."""
    return (o.crosshead_position_m, o.lsp_position_m, o.crosshead_velocity_mps, o.lsp_velocity_mps,
            o.cylinder_force_n, o.clamp_force_n)


def joint_state_from_values(v) -> tuple:
    """The (position, velocity, effort) lists of /plant/state from its six values (`joint_state_values`)."""
    return [v[0], v[1]], [v[2], v[3]], [v[4], v[5]]


def joint_state(o: PlantOutput) -> tuple:
    """(position, velocity, effort) lists of /plant/state for JOINT_NAMES = (crosshead, lsp)."""
    return joint_state_from_values(joint_state_values(o))
