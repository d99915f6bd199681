# /io/measurement: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# M_k = ADC(Y_k) telegram: q [m] (0..2 m ADC), p_A, p_B [Pa] (0..250 bar ADC) or NaN, F_cyl [N] (+-2 MN ADC)
# only when the pressures are NaN, else NaN
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 seq
float64 tick
float64 crosshead_position_m
float64 p_a_pa
float64 p_b_pa
float64 cylinder_force_n
