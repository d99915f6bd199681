# /plant/forces: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# tick k: true forces at t_{k+1} [N] (after integrating V_k): clamp (>= 0, pushes LSP open), APL (eq. 2.7),
# cylinder
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 tick
float64 clamp_force_n
float64 apl_force_n
float64 cylinder_force_n
