#!/usr/bin/env python3
"""Benchmark (issue 18, the die-kiss violation under late ticks): what a burst of lost measurements in the die-kiss
approach does to the true speed there, in the in-process loop (the cores of the graph, deterministic).

A late real-time tick whose plant answer Y_k is not in sends a lost marker instead of M_k (clamp_io.rack), as one
that skipped ticks leaves a gap: the controller computes U_{k+1} without M_k. Here the rack drops its measurement
M_k for `n` consecutive ticks (n = 1..4, below the 5-period watchdog) starting at ticks spread over the die-kiss
approach (q < 0.27 m until the die-kiss contact) of a closing; each run's highest true speed in the die-kiss zone
(clamp_harness.summary.run_summary, the 0.24 m/s limit) is reported, worst over the start ticks per burst length,
with the lockstep run without a burst as the reference.

    nice .venv/bin/python benchmarks/die_kiss_lost_bursts.py [--lengths 1,2,3,4] [--starts 20] [--out F.md]

Progress on stderr; Ctrl-C keeps the rows finished so far (the file says complete: false).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault('CLAMP_PURE_PYTHON', '1')     # the plain modules (equal sample for sample): the loop's hook
from clamp_harness import loop  # noqa: E402
from clamp_harness.loop import run_in_process  # noqa: E402
from clamp_harness.scenarios import RunOptions  # noqa: E402
from clamp_harness.summary import run_summary  # noqa: E402
from clamp_io.rack import lost_marker  # noqa: E402
from clamp_io.telegram import pack  # noqa: E402

DIE_KISS_LIMIT_MPS = 0.24


class _Burst:
    """The loop's /io/measurement rows (clamp_io.rack.measurement_rows) with M_k replaced by the rack's lost marker
    for ticks k in [start, start + n): what the receivers get when the rack had no fresh analog sample."""

    def __init__(self, start: int, n: int):
        self.start, self.n = start, n
        self._original = loop.measurement_rows

    def __enter__(self):
        original, start, n = self._original, self.start, self.n

        def rows(out):
            return [pack(lost_marker(out.tick))] if start <= out.tick < start + n else original(out)
        loop.measurement_rows = rows
        return self

    def __exit__(self, *exc):
        loop.measurement_rows = self._original


def one_run(start: int | None, n: int) -> dict:
    if start is None:
        r = run_in_process('closing', RunOptions())
    else:
        with _Burst(start, n):
            r = run_in_process('closing', RunOptions())
    s = run_summary(r)
    return {'speed_at_die_kiss_mps': s['speed_at_die_kiss_mps'],
            'violations': [v['kind'] for v in s.get('limit_violations', [])], 'failure': r.failure}


def zone_ticks(reference: dict) -> tuple[int, int]:
    """The first tick with q < 0.27 m on the closing stroke and the tick of the die-kiss contact (clamp force > 0)
    of the run without a burst."""
    r = run_in_process('closing', RunOptions())
    from clamp_harness.summary import run_trace
    tr = run_trace(r)
    import numpy as np
    first = int(np.nonzero(tr.q_m < 0.27)[0][0])
    contact = int(np.nonzero(tr.clamp_force_n > 0.0)[0][0])
    return int(round(tr.t_s[first] * 1e3)), int(round(tr.t_s[contact] * 1e3))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--lengths', default='1,2,3,4', help='burst lengths [ticks], comma-separated')
    ap.add_argument('--starts', type=int, default=20, help='burst start ticks spread over the die-kiss approach')
    ap.add_argument('--out', type=Path, help='also write the report here')
    a = ap.parse_args()
    lengths = [int(x) for x in a.lengths.split(',') if x]
    lines = [f'# die-kiss speed under bursts of lost measurements (in-process closing, lockstep cores)',
             f'# command: nice .venv/bin/python benchmarks/die_kiss_lost_bursts.py --lengths {a.lengths} '
             f'--starts {a.starts}',
             f'# {time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}; load average {os.getloadavg()[0]:.2f}']
    base = one_run(None, 0)
    k0, k1 = zone_ticks(base)
    lines.append(f'no burst: speed_at_die_kiss_mps {base["speed_at_die_kiss_mps"]:.4f} (die-kiss zone ticks {k0}-{k1})')
    starts = [k0 + (k1 - k0) * i // a.starts for i in range(a.starts)]
    complete = False
    try:
        for n in lengths:
            rows = []
            for i, start in enumerate(starts):
                rows.append((start, one_run(start, n)))
                print(f'die_kiss_lost_bursts: length {n}: {i + 1}/{len(starts)}', file=sys.stderr, flush=True)
            worst = max(rows, key=lambda r: r[1]['speed_at_die_kiss_mps'])
            over = sum(bool(r[1]['violations']) for r in rows)
            lines.append(f'burst of {n}: worst speed_at_die_kiss_mps {worst[1]["speed_at_die_kiss_mps"]:.4f} '
                         f'(burst from tick {worst[0]}), over the {DIE_KISS_LIMIT_MPS} m/s limit in {over} of '
                         f'{len(rows)} start ticks, median '
                         f'{sorted(r[1]["speed_at_die_kiss_mps"] for r in rows)[len(rows) // 2]:.4f}')
            print(lines[-1], flush=True)
        complete = True
    except KeyboardInterrupt:
        print('die_kiss_lost_bursts: interrupted, the rows so far', file=sys.stderr)
    lines.append(f'complete: {str(complete).lower()}')
    text = '\n'.join(lines) + '\n'
    print(text, end='')
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
