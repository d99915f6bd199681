# /supervisor/events: generated from clamp_io.topics by scripts/gen_interfaces.py (edit the table, not this file)
# tick k, source (node name), event (snake_case name), detail (a JSON object as text)
# header.stamp: t_k = tick * 1 ms, the simulated time of the tick the message belongs to (0 when the tick is not
# a finite number >= 0); frame_id empty
std_msgs/Header header
int64 tick
string source
string event
string detail
