"""Every one of the 24 start orders of the four nodes, started from a colcon install as `ros2 run` starts them,
with the clock-master executable (the CI test runs the 4 rotations): how many form the graph, run 20 ticks and end
cleanly on SIGINT. Prints one line per order and the count.

    .venv/bin/python benchmarks/ros2_run_orders.py [--orders N]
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
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        colcon = Path(sys.executable).parent / 'colcon'
        # ament_cmake and rosidl (clamp_interfaces) are the venv's, as in tests/conftest.py's colcon_install
        env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix,
                   PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ.get("PATH", "")}')
        subprocess.run([str(colcon), 'build', '--base-paths', str(ROOT / 'src'), '--build-base', str(base / 'build'),
                        '--install-base', str(base / 'install')], cwd=base, check=True, capture_output=True, env=env)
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
            print(f'order {order}: {verdict} ({time.monotonic() - t0:.1f} s)', flush=True)
        print(f'{ok} of {min(args.orders, len(ORDERS))} start orders formed the graph, ran and ended cleanly')
        return 0 if ok == min(args.orders, len(ORDERS)) else 1


if __name__ == '__main__':
    sys.exit(main())
