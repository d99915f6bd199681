"""Lockstep ticks per second of the ROS 2 graph harness (clamp_harness.launcher).

    .venv/bin/python benchmarks/lockstep_ticks.py [--ticks N] [--real | --standin]

Default: both, one line each: the project's nodes (what `clamp launch --mode lockstep` runs) and the four
stand-in nodes of tests/harness (same topics and protocol, trivial computation, but the SingleThreadedExecutor:
measured slower than the real nodes, 225-275 against 407 ticks/s on 2026-12-13).
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'harness'))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=2000)
    parser.add_argument('--real', action='store_true', help='only the project nodes')
    parser.add_argument('--standin', action='store_true', help='only the stand-in nodes')
    args = parser.parse_args()
    import conftest  # noqa: F401  (stand-in specs; makes src/ importable if an install is missing)
    from clamp_harness.launcher import NODE_TABLE, LaunchConfig, run_graph
    kinds = ['real'] if args.real else ['stand-in'] if args.standin else ['real', 'stand-in']
    for kind in kinds:
        nodes = list(NODE_TABLE) if kind == 'real' else conftest.standin_nodes()
        with tempfile.TemporaryDirectory() as tmp:
            result = run_graph(LaunchConfig(bag=Path(tmp) / 'bench', nodes=nodes, max_ticks=args.ticks,
                                            stop_topic=None, log=lambda text: None))
        timing = result.timing
        print(json.dumps({'nodes': kind, **timing}))
        print(f'lockstep ({kind} nodes): {timing["ticks_per_s"]:.0f} ticks/s ({timing["mean_round_trip_ms"]:.2f} ms '
              f'per tick, realtime factor {timing["realtime_factor"]:.2f})', file=sys.stderr)


if __name__ == '__main__':
    main()
