# /diagnostics/timing: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# per node every 50 ticks: node code (index in NODE_NAMES), last tick, wall clock [s], worst step duration [s]
# and lateness after t_k [s] of the window, window ticks, steps over the 500 us budget, missed ticks, ticks run
# without the command of the tick before (real-time rack), the worst step in CPU time [s]; the I/O rack in real
# time then lists each tick's lateness [s] (tick_lateness_s)
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 node_code
float64 tick
float64 wall_stamp_s
float64 step_duration_s
float64 lateness_s
float64 window_ticks
float64 window_over_budget
float64 window_missed
float64 window_command_late
float64 cpu_step_s
float64[] tick_lateness_s
