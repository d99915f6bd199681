"""Lockstep ticks per second of the ROS 2 graph harness (clamp_harness.launcher).

    .venv/bin/python benchmarks/lockstep_ticks.py [--ticks N] [--real | --standin]
    .venv/bin/python benchmarks/lockstep_ticks.py --real --runs 5 [--baseline /path/to/worktree] [--json out.json]

Default: both, one line each: the project's nodes (what `clamp launch --mode lockstep` runs) and the four
stand-in nodes of tests/harness (same topics and protocol, trivial computation, but the SingleThreadedExecutor:
measured slower than the real nodes, 225-275 against 407 ticks/s on 2026-12-13).

With --runs N: N graph runs, each in a fresh process, and the median ticks/s; with --baseline, the runs alternate
(this tree, the other worktree, ...: its src/* on PYTHONPATH, so the harness and every node process run its code,
under the same host load) and both medians are printed.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('clamp_io', 'clamp_plant', 'clamp_reference', 'clamp_controller', 'clamp_analysis', 'clamp_harness')


def one_run(kind: str, ticks: int) -> dict:
    sys.path.insert(0, str(REPO / 'tests' / 'harness'))
    import conftest  # noqa: F401,PLC0415  (stand-in specs; makes src/ importable if an install is missing)
    from clamp_harness.launcher import NODE_TABLE, LaunchConfig, run_graph  # noqa: PLC0415
    nodes = list(NODE_TABLE) if kind == 'real' else conftest.standin_nodes()
    with tempfile.TemporaryDirectory() as tmp:
        result = run_graph(LaunchConfig(bag=Path(tmp) / 'bench', nodes=nodes, max_ticks=ticks,
                                        stop_topic=None, log=lambda text: None))
    return {'nodes': kind, **result.timing}


def repeated(kind: str, ticks: int, runs: int, baseline: Path | None) -> dict:
    """{tree: [timing of each run]}, fresh processes, alternating trees."""
    trees = [('this', None)] + ([('baseline', baseline)] if baseline is not None else [])
    out = {label: [] for label, _ in trees}
    for i in range(runs):
        for label, tree in trees:
            env = dict(os.environ)
            if tree is not None:
                env['PYTHONPATH'] = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
            res = subprocess.run([sys.executable, __file__, '--one', kind, '--ticks', str(ticks)],
                                 capture_output=True, text=True, env=env, timeout=900)
            if res.returncode != 0:
                print(f'lockstep_ticks: {label} run {i + 1} failed: {res.stderr[-600:]}', file=sys.stderr)
                out[label].append({'error': res.stderr[-600:]})
                continue
            timing = json.loads(res.stdout.strip().splitlines()[-1])
            out[label].append(timing)
            print(f'  run {i + 1}/{runs} {label:9s} {timing["ticks_per_s"]:6.0f} ticks/s '
                  f'({timing["mean_round_trip_ms"]:.2f} ms per tick)', file=sys.stderr)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=2000)
    parser.add_argument('--real', action='store_true', help='only the project nodes')
    parser.add_argument('--standin', action='store_true', help='only the stand-in nodes')
    parser.add_argument('--runs', type=int, default=0, help='N fresh-process runs and their median')
    parser.add_argument('--baseline', type=Path, default=None, help='another worktree, runs alternating')
    parser.add_argument('--json', type=Path, default=None, help='with --runs: write every run here')
    parser.add_argument('--one', choices=('real', 'stand-in'), help=argparse.SUPPRESS)   # one run, as JSON
    args = parser.parse_args()
    if args.ticks < 1 or args.runs < 0:
        print(f'lockstep_ticks: --ticks must be >= 1 and --runs >= 0, got {args.ticks} and {args.runs}',
              file=sys.stderr)
        sys.exit(2)
    if args.baseline is not None and not (args.baseline / 'src' / 'clamp_harness').is_dir():
        print(f'lockstep_ticks: --baseline {args.baseline} is not a worktree of this project', file=sys.stderr)
        sys.exit(2)
    if args.one:
        print(json.dumps(one_run(args.one, args.ticks)))
        return
    kinds = ['real'] if args.real else ['stand-in'] if args.standin else ['real', 'stand-in']
    if args.runs:
        result = {'host': 'shared 2-core host (other sessions running)', 'ticks': args.ticks,
                  'load_average': os.getloadavg(), 'runs': {}}
        for kind in kinds:
            runs = repeated(kind, args.ticks, args.runs, args.baseline)
            result['runs'][kind] = runs
            for label, rs in runs.items():
                ok = [r['ticks_per_s'] for r in rs if 'ticks_per_s' in r]
                med = f'{statistics.median(ok):.0f}' if ok else 'n/a'
                print(f'lockstep ({kind} nodes) {label:9s}: median {med} ticks/s over {len(ok)} of {len(rs)} '
                      f'runs ({", ".join(f"{v:.0f}" for v in ok)})')
        result['load_average_after'] = os.getloadavg()
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=1) + '\n')
        return
    for kind in kinds:
        timing = one_run(kind, args.ticks)
        print(json.dumps(timing))
        print(f'lockstep ({kind} nodes): {timing["ticks_per_s"]:.0f} ticks/s ({timing["mean_round_trip_ms"]:.2f} ms '
              f'per tick, realtime factor {timing["realtime_factor"]:.2f})', file=sys.stderr)


if __name__ == '__main__':
    main()
