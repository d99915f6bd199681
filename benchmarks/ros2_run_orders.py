"""Every one of the 24 start orders of the four nodes, started from a colcon install as `ros2 run` starts them,
with the clock-master executable (the CI test runs the 4 rotations): how many form the graph, run 20 ticks and end
cleanly on SIGINT. Prints one line per order and the count, and writes them as it goes to OUT (default
reports/ros2_run/start_orders.txt; OUT.partial until the last order is done, then the file says `# complete: true`),
with the date, the commit and the load average at the start and at the end.

    nice .venv/bin/python benchmarks/ros2_run_orders.py [--orders N] [--out FILE]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests' / 'packaging'))

from test_ros2_run import ORDERS, check_start_order  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--orders', type=int, default=len(ORDERS), help='how many of the 24 orders (default all)')
    ap.add_argument('--out', type=Path, default=ROOT / 'reports' / 'ros2_run' / 'start_orders.txt',
                    help='the report (default reports/ros2_run/start_orders.txt)')
    args = ap.parse_args()
    partial = args.out.with_name(args.out.name + '.partial')
    partial.parent.mkdir(parents=True, exist_ok=True)
    report = partial.open('w')

    def out(line: str) -> None:
        print(line, flush=True)
        report.write(line + '\n')
        report.flush()
    commit = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', 'HEAD'], capture_output=True,
                            text=True).stdout.strip()
    out(f'# benchmarks/ros2_run_orders.py, {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, commit {commit}, '
        f'{os.cpu_count()} CPUs, load average at the start {_load()}')
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        colcon = Path(sys.executable).parent / 'colcon'
        # ament_cmake and rosidl (clamp_interfaces) are the venv's, as in tests/conftest.py's colcon_install
        env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix,
                   PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ.get("PATH", "")}')
        t0 = time.monotonic()
        subprocess.run([str(colcon), 'build', '--base-paths', str(ROOT / 'src'), '--build-base', str(base / 'build'),
                        '--install-base', str(base / 'install')], cwd=base, check=True, capture_output=True, env=env)
        out(f'# colcon build --base-paths src: {time.monotonic() - t0:.0f} s')
        ok = 0
        for n, order in enumerate(ORDERS[:args.orders]):
            run_dir = base / f'order{n}'
            run_dir.mkdir()
            t0 = time.monotonic()
            try:
                check_start_order(base / 'install', order, run_dir)
                verdict = 'ok'
                ok += 1
            except AssertionError as exc:
                verdict = f'FAILED: {str(exc).splitlines()[0][:300]}'
            out(f'order {order}: {verdict} ({time.monotonic() - t0:.1f} s)')
        out(f'{ok} of {min(args.orders, len(ORDERS))} start orders formed the graph, ran and ended cleanly')
    out(f'# load average at the end {_load()}')
    out('# complete: true')
    report.close()
    partial.replace(args.out)
    return 0 if ok == min(args.orders, len(ORDERS)) else 1


def _load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


if __name__ == '__main__':
    sys.exit(main())
