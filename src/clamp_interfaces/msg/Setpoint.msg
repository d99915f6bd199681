# /reference/setpoint: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# R_k telegram: v_ref [m/s], a_ref [m/s^2], phase code (index in PHASE_NAMES), differential 0/1, done 0/1,
# target position [m] of the final position loop (NaN: none)
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 seq
float64 tick
float64 v_ref_mps
float64 a_ref_mps2
float64 phase_code
float64 differential_on
float64 done
float64 target_position_m
