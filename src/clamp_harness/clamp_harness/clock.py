"""`ros2 run clamp_harness clock`: the lockstep clock master and recorder for a graph the user started.

The user starts the four nodes with `ros2 run` (any order, `use_sim_time:=true`, one params file); this waits
until every node's endpoints are in the graph and matched (`launcher.ClockMaster.graph_missing`), then clocks
them on the tick schedule of docs/DESIGN.md (/clock k, wait for every node's tick-k answer, k+1) and records
every topic of the project's table into a bag, until the reference reports done or ``--max-ticks``. It is the
`clamp launch --mode lockstep` loop (`launcher.GraphRun`) with ``attach``: no processes started, the
environment's ROS_DOMAIN_ID and DDS set-up. ``--namespace /m1``: a graph started under /m1 (each node with
`-r __ns:=/m1 -r /clock:=/m1/clock`): the clock master listens there and clocks it on /m1/clock
(launch_config.graph_clock_topic). Exit 0 when the run ended as asked, 1 when a node did not answer
or the run was interrupted, 2 on bad input.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from . import jsonout
from .errors import Interrupted, RunFailed

PROG = 'clock'


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description='Lockstep clock master and recorder for nodes started with ros2 run '
        '(use_sim_time:=true). Example: ros2 run clamp_harness clock --bag bags/mine')
    p.add_argument('--bag', type=Path, default=None,
                   help='record the run into this new bag folder (default: bags/attached-<time>)')
    p.add_argument('--max-ticks', type=int, default=15_000,
                   help='stop after this many 1 ms ticks if the reference has not reported done (default 15000)')
    p.add_argument('--wait', type=float, default=120.0,
                   help='seconds to wait for the four nodes to appear and match (default 120)')
    p.add_argument('--settle', type=float, default=0.3,
                   help='seconds the graph must stay complete in the clock master\'s view before tick 0 (default '
                   '0.3; each node holds its first tick until its own links are matched)')
    p.add_argument('--tick-timeout', type=float, default=5.0,
                   help='seconds of wall time a node may take to answer a tick before the run fails (default 5)')
    p.add_argument('--max-rate', type=float, default=0.0, metavar='TICKS_PER_S',
                   help='at most this many ticks per second of wall time, to watch a run (e.g. 1000 for a sim time '
                   'that keeps pace with the wall clock when the graph is fast enough; default 0: as fast as the '
                   'nodes answer)')
    p.add_argument('--namespace', default='', metavar='NS',
                   help='the ROS namespace the nodes were started in (-r __ns:=NS); they take their clock from NS/clock '
                   '(-r /clock:=NS/clock) (default: the root namespace, /clock)')
    p.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from .launcher import LaunchConfig, run_graph  # noqa: PLC0415  (rclpy-dependent)
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    bag = args.bag or Path('bags') / time.strftime('attached-%Y%m%d-%H%M%S')
    try:
        if args.max_ticks <= 0 or args.wait <= 0 or args.tick_timeout <= 0 or args.settle < 0 or args.max_rate < 0:
            raise ValueError('--max-ticks, --wait and --tick-timeout must be positive, --settle and --max-rate >= 0')
        config = LaunchConfig(bag=bag, mode='lockstep', attach=True, max_ticks=args.max_ticks,
                              discovery_timeout_s=args.wait, tick_timeout_s=args.tick_timeout,
                              settle_s=args.settle, pace_s=1.0 / args.max_rate if args.max_rate > 0 else 0.0,
                              run_config={'clock': 'attached'}, log=jsonout.progress, namespace=args.namespace)
        result = run_graph(config)
    except (RunFailed, Interrupted) as exc:
        jsonout.error(PROG, str(exc))
        if not args.json:
            print(f'FAILED: {str(exc).splitlines()[0]} (bag {bag})', flush=True)
        return 1
    except (ValueError, FileNotFoundError) as exc:
        jsonout.error(PROG, str(exc))
        return 2
    out = {'bag': result.bag, 'ticks': result.ticks, 'stopped_by': result.stopped_by, 'messages': result.messages,
           'timing': result.timing, 'domain_id': result.domain_id}
    if args.json:
        jsonout.emit(out, True)
    else:
        print(f'ok: {result.ticks} ticks, stopped by {result.stopped_by}, domain {result.domain_id}, '
              f'bag {result.bag}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
