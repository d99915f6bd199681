# /io/counters: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# I/O rack counters (cumulative counts; faulted 0/1), every 100 ticks
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
float64 tick
float64 commands_received
float64 commands_lost
float64 commands_late
float64 commands_duplicate
float64 commands_superseded
float64 commands_rejected_nonfinite
float64 commands_rejected_range
float64 commands_rejected_malformed
float64 watchdog_trips
float64 commands_dropped_injected
float64 measurements_dropped_injected
float64 measurements_sent
float64 analog_missing
float64 faulted
