# /controller/command: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# U_k telegram: valve command [V] in [-10, 10], differential 0/1 (the rack reads these); then the controller's
# terms (named like control_toolbox's PidState): feedback = velocity estimate [m/s], PID and feed-forward terms
# of the valve command [V], setpoint = velocity set point [m/s], stopped 0/1, hold_request 0/1 (the controller
# has switched to hold by its own trigger and asks the reference to follow; the sidecar stock replica) (a
# telegram may end after the prefix)
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 seq
float64 tick
float64 valve_v
float64 differential_on
float64 feedback_mps
float64 pid_term_v
float64 feedforward_term_v
float64 setpoint_mps
float64 stopped
float64 hold_request
