# /plant/analog: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# Y_k = y(t_k) as analog signals: q [m], chamber gauge pressures [Pa] (NaN when the actuator model has none),
# cylinder force F_cyl = p_A A_A - p_B A_B [N]
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 tick
float64 crosshead_position_m
float64 p_a_pa
float64 p_b_pa
float64 cylinder_force_n
