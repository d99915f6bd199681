# /controller/command: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# U_k telegram: valve command [V] in [-10, 10], differential 0/1 (the rack reads these); then the controller's
# terms: velocity estimate [m/s], PID and feed-forward parts of the valve command [V], velocity set point [m/s],
# stopped 0/1 (a telegram may end after the prefix)
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 seq
float64 tick
float64 valve_v
float64 differential_on
float64 v_est_mps
float64 u_pid_v
float64 u_ff_v
float64 v_set_mps
float64 stopped
