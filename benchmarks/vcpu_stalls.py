#!/usr/bin/env python3
"""Benchmark (issue 3, real time): how late a bare 1 kHz loop wakes up on this machine, one loop pinned to each
CPU at SCHED_FIFO: CPUs halting when idle; the loop's CPU polling (the per-CPU PM QoS request the harness
makes for real-time runs, clamp_harness.launcher.cpu_latency_request); every CPU polling (/dev/cpu_dma_latency 0).

This is the floor under every real-time figure of the node graph: a CPU that the hypervisor takes away for
5 ms or more silences every node on it for the watchdogs' 5 periods, whatever the nodes do.

    .venv/bin/python benchmarks/vcpu_stalls.py [--seconds 15]

Needs SCHED_FIFO (root or CAP_SYS_NICE); prints one line per CPU and setting.
"""
import argparse
import multiprocessing as mp
import os
import time

from contextlib import contextmanager

import numpy as np

from clamp_harness.launcher import cpu_latency_request


@contextmanager
def every_cpu_polling():
    """/dev/cpu_dma_latency held at 0: no CPU halts when idle."""
    try:
        fd = os.open('/dev/cpu_dma_latency', os.O_WRONLY)
        os.write(fd, (0).to_bytes(4, 'little', signed=True))
    except OSError:
        fd = None
    try:
        yield fd is not None
    finally:
        if fd is not None:
            os.close(fd)


def _loop(cpu: int, seconds: float, out) -> None:
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except PermissionError:
        pass
    n = int(seconds * 1000)
    late = np.zeros(n)
    start = time.time() + 0.05
    for i in range(n):
        t = start + (i + 1) * 1e-3
        d = t - time.time()
        if d > 0:
            time.sleep(d)
        late[i] = time.time() - t
    out.put((cpu, late * 1e3, start))


def run(seconds: float) -> list:
    q = mp.Queue()
    procs = [mp.Process(target=_loop, args=(cpu, seconds, q)) for cpu in sorted(os.sched_getaffinity(0))]
    for p in procs:
        p.start()
    res = sorted(q.get() for _ in procs)
    for p in procs:
        p.join()
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=15.0)
    a = ap.parse_args()
    settings = (('idle CPUs halt', None), ('loop CPU polls', cpu_latency_request),
                ('every CPU polls', every_cpu_polling))
    for label, request in settings:
        if request is None:
            res = run(a.seconds)
        else:
            with request() as held:
                res = run(a.seconds)
            label += '' if held else ' (not permitted)'
        for cpu, late, start in res:
            stalls = (np.arange(late.size)[late > 5.0] * 1e-3)
            print(f'{label:24s} CPU{cpu}: wake-up lateness p50 {np.median(late) * 1e3:.0f} us, p99 '
                  f'{np.percentile(late, 99):.2f} ms, max {late.max():.1f} ms; > 0.5 ms {np.mean(late > 0.5) * 100:.2f} %, '
                  f'> 5 ms {int(np.sum(late > 5.0))} ticks at t = {np.unique(np.round(stalls, 1))[:8].tolist()} s',
                  flush=True)


if __name__ == '__main__':
    main()
