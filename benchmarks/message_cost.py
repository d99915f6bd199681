"""Cost per message of the loop's wire format: the clamp_interfaces row message sent pre-serialized
(clamp_io.cdr.RowCodec, what the nodes do now) against the path it replaced, std_msgs/Float64MultiArray with the
field names in layout.dim[0].label sent pre-serialized (clamp_io.cdr.Float64ArrayEncoder), and, for scale, the
same clamp_interfaces message as a Python object (rclpy serializes it). Interleaved in one run: each round sends
`--batch` messages on each path in turn, so a load change on the host hits every path alike.

    nice .venv/bin/python benchmarks/message_cost.py            # -> reports/ros2_run/message_cost.txt

Per message, median over the rounds (and the 10-90 % range of the rounds):
  publish: thread CPU time of building the bytes (or message) and `publish()` in the sending node;
  receive: thread CPU time of the executor delivering the batch to a raw subscription (the bytes handed to the
           callback) plus decoding the row from them (for the Python-object path: rclpy deserializes, the
           callback reads the fields by name);
  codec:   encode + decode of the row alone, no ROS (pure Python, the same code).
Both nodes are in this one process on rclpy's EventsExecutor, as the project's nodes run (rmw_fastrtps_cpp,
intra-host, no intra-process shortcut),
the topic /controller/command's row of 9 values; the load average is written with the result.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / 'reports' / 'ros2_run' / 'message_cost.txt'


def _row(k: int) -> list[float]:
    return [float(k), float(k), 1.25 - 1e-4 * k, 0.0, -0.21, 0.03, 1.22, -0.2, 0.0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rounds', type=int, default=30, help='interleaved rounds (default 30)')
    ap.add_argument('--batch', type=int, default=200, help='messages per path per round (default 200)')
    ap.add_argument('--out', type=Path, default=OUT, help=f'report file (default {OUT.relative_to(REPO)})')
    args = ap.parse_args(argv)
    if args.rounds < 3 or args.batch < 10:
        print('message_cost: --rounds >= 3 and --batch >= 10', file=sys.stderr)
        return 2

    load_start = os.getloadavg()
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64MultiArray

    from clamp_interfaces.msg import CommandTelegram
    from clamp_io import cdr, endpoints, topics

    topic = topics.CONTROLLER_COMMAND
    fields = topic.fields
    qos = topics.qos_profile('loop')
    codec = cdr.row_codec(topic)
    old = cdr.Float64ArrayEncoder(fields)

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('CLAMP_BENCH_DOMAIN', '187')))
    pub_node = rclpy.create_node('message_cost_pub', context=ctx, start_parameter_services=False)
    sub_node = rclpy.create_node('message_cost_sub', context=ctx, start_parameter_services=False)
    got = {'old': 0, 'row': 0, 'object': 0}
    sink = []

    def on_old(buf):
        sink.append(cdr.float64_values(buf)[1])
        got['old'] += 1

    def on_row(buf):
        sink.append(codec.decode(buf)[1])
        got['row'] += 1

    def on_object(msg):
        sink.append([getattr(msg, f) for f in fields][1])
        got['object'] += 1

    pubs = {'old': endpoints.create_publisher(pub_node, Float64MultiArray, '/bench/old', qos),
            'row': endpoints.create_publisher(pub_node, CommandTelegram, '/bench/row', qos),
            'object': endpoints.create_publisher(pub_node, CommandTelegram, '/bench/object', qos)}
    endpoints.create_subscription(sub_node, Float64MultiArray, '/bench/old', on_old, qos, raw=True)
    endpoints.create_subscription(sub_node, CommandTelegram, '/bench/row', on_row, qos, raw=True)
    endpoints.create_subscription(sub_node, CommandTelegram, '/bench/object', on_object, qos)
    ex = EventsExecutor(context=ctx)        # the nodes' executor (clamp_io.endpoints.run_node)
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    deadline = time.monotonic() + 10
    while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)

    def send_old(k):
        pubs['old'].publish(old.encode(_row(k)))

    def send_row(k):
        pubs['row'].publish(codec.encode(_row(k)))

    def send_object(k):
        msg = CommandTelegram(**dict(zip(fields, _row(k))))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        pubs['object'].publish(msg)

    senders = {'old': send_old, 'row': send_row, 'object': send_object}
    costs = {name: {'publish': [], 'receive': []} for name in senders}
    depth = topics.QOS_PROFILES['loop'].depth
    step = min(args.batch, depth // 2)          # never more in flight than the queue holds (reliable, keep last)
    k = 0
    for r in range(args.rounds):
        for name, send in senders.items():
            pub_s = recv_s = 0.0
            sent = 0
            while sent < args.batch:
                n = min(step, args.batch - sent)
                start = got[name]
                t0 = time.thread_time()
                for _ in range(n):
                    send(k)
                    k += 1
                t1 = time.thread_time()
                spin_deadline = time.monotonic() + 5
                while got[name] < start + n and time.monotonic() < spin_deadline:
                    ex.spin_once(timeout_sec=0.01)
                recv_s += time.thread_time() - t1
                pub_s += t1 - t0
                if got[name] < start + n:
                    print(f'message_cost: {name}: {start + n - got[name]} messages not delivered', file=sys.stderr)
                    return 1
                sent += n
            costs[name]['publish'].append(pub_s / args.batch)
            costs[name]['receive'].append(recv_s / args.batch)
        print(f'round {r + 1}/{args.rounds}', file=sys.stderr, flush=True)
    ex.shutdown()
    pub_node.destroy_node()
    sub_node.destroy_node()
    rclpy.shutdown(context=ctx)

    codec_us = {}
    for name, enc, dec in (('old', old.encode, cdr.float64_values), ('row', codec.encode, codec.decode)):
        samples = []
        for _ in range(args.rounds):
            t0 = time.thread_time()
            for i in range(args.batch):
                dec(enc(_row(i)))
            samples.append((time.thread_time() - t0) / args.batch * 1e6)
        codec_us[name] = statistics.median(samples)

    def q(values, p):
        s = sorted(values)
        return s[min(len(s) - 1, int(p * len(s)))]

    labels = {'old': 'Float64MultiArray, pre-serialized (before)', 'row': 'clamp_interfaces row, pre-serialized (now)',
              'object': 'clamp_interfaces, Python message object'}
    load = os.getloadavg()
    lines = ['# Cost per message: clamp_interfaces rows against the pre-serialized Float64MultiArray path',
             f'# command: nice .venv/bin/python benchmarks/message_cost.py --rounds {args.rounds} --batch {args.batch}',
             f'# date: {time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}; host cores {os.cpu_count()}; '
             f'load average (1 min) at the start {load_start[0]:.2f}, at the end {os.getloadavg()[0]:.2f}',
             f'# topic /controller/command ({len(fields)} float64 values), row bytes: before '
             f'{len(old.encode(_row(1)))}, now {len(codec.encode(_row(1)))}',
             '# per message, thread CPU time [us]: median over the rounds (10 %-90 % of the rounds)', '',
             f'{"path":46s} {"publish":>22s} {"receive":>22s} {"codec":>8s}']
    for name in senders:
        pub, rec = [x * 1e6 for x in costs[name]['publish']], [x * 1e6 for x in costs[name]['receive']]
        codec_text = f'{codec_us[name]:8.2f}' if name in codec_us else f'{"-":>8s}'
        lines.append(f'{labels[name]:46s} {statistics.median(pub):7.2f} ({q(pub, .1):5.2f}-{q(pub, .9):6.2f}) '
                     f'{statistics.median(rec):7.2f} ({q(rec, .1):5.2f}-{q(rec, .9):6.2f}) {codec_text}')
    med = {n: statistics.median(costs[n]['publish']) + statistics.median(costs[n]['receive']) for n in senders}
    lines += ['', f'publish + receive, now against before: {med["row"] * 1e6:.2f} us vs {med["old"] * 1e6:.2f} us '
              f'({(med["row"] / med["old"] - 1) * 100:+.1f} %); the Python-object path: {med["object"] * 1e6:.2f} us',
              f'load average (1, 5, 15 min) at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}',
              'complete: true', '']
    text = '\n'.join(lines)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix('.tmp')
    tmp.write_text(text)
    tmp.replace(args.out)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
