# /io/valve: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# V_k = DAC(U_{k-1}) [V] (+-10 V, zero-order hold over [t_k, t_{k+1})), differential 0/1
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 seq
float64 tick
float64 valve_v
float64 differential_on
