#!/usr/bin/env python3
"""A STREAM-like probe of this machine's memory bandwidth, at 1 and 2 threads.

    python benchmarks/stream.py [--mb 400] [--repeat 10] [--threads 1 2]

McCalpin's four STREAM kernels (copy c = a, scale b = s c, add c = a + b, triad
a = b + s c) and a read-only sum, written as numba prange loops like the solver's kernels,
over float64 arrays of --mb MB each together (far larger than the L3, so the numbers are
DRAM's). Bytes are counted as STREAM counts them (copy and scale 16 B an element, add and
triad 24 B, sum 8 B; the write-allocate read of a store is not counted), and the best of
--repeat runs is kept, as STREAM does. Each thread count runs in a process of its own.

docs/performance.md sets the DPM kernels' bytes per particle-step against these figures.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time

from machine import machine_line


def _probe(threads: int, mb: int, repeat: int) -> dict:
    os.environ["NUMBA_NUM_THREADS"] = str(max(threads, 1))
    import numba
    import numpy as np
    from numba import njit, prange

    numba.set_num_threads(threads)

    @njit(parallel=True)
    def copy(a, c):
        for i in prange(a.size):
            c[i] = a[i]

    @njit(parallel=True)
    def scale(b, c, s):
        for i in prange(b.size):
            b[i] = s * c[i]

    @njit(parallel=True)
    def add(a, b, c):
        for i in prange(a.size):
            c[i] = a[i] + b[i]

    @njit(parallel=True)
    def triad(a, b, c, s):
        for i in prange(a.size):
            a[i] = b[i] + s * c[i]

    @njit(parallel=True, fastmath=True)     # reassociation lets the reduction vectorise
    def total(a):
        s = 0.0
        for i in prange(a.size):
            s += a[i]
        return s

    n = mb * 1024 * 1024 // (3 * 8)
    a, b, c = np.full(n, 1.0), np.full(n, 2.0), np.zeros(n)
    runs = {"copy": (lambda: copy(a, c), 16), "scale": (lambda: scale(b, c, 3.0), 16),
            "add": (lambda: add(a, b, c), 24), "triad": (lambda: triad(a, b, c, 3.0), 24),
            "sum": (lambda: total(a), 8)}
    best = {}
    for name, (fn, nbytes) in runs.items():
        fn()                                    # compile, and touch every page once
        t = min(_timed(fn) for _ in range(repeat))
        best[name] = nbytes * n / t / 1e9
    return best


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="examples:\n  python benchmarks/stream.py\n"
                                        "  python benchmarks/stream.py --mb 800 --threads 1")
    ap.add_argument("--mb", type=int, default=400,
                    help="MB of the three arrays together (default %(default)s)")
    ap.add_argument("--repeat", type=int, default=10,
                    help="runs of each kernel; the best is kept (default %(default)s)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                    help="thread counts to probe (default %(default)s)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.mb < 64:
        ap.error(f"--mb = {args.mb} is not allowed: must be >= 64 (the arrays must not fit "
                 "in the cache)")
    if args.repeat < 1:
        ap.error(f"--repeat = {args.repeat} is not allowed: must be >= 1")
    if any(t < 1 for t in args.threads):
        ap.error(f"--threads = {args.threads} is not allowed: every count must be >= 1")
    print(machine_line(), flush=True)
    ctx = multiprocessing.get_context("spawn")
    for t in args.threads:
        with ctx.Pool(1) as pool:
            best = pool.apply(_probe, (t, args.mb, args.repeat))
        print(f"stream threads={t} " + " ".join(f"{k}_GBps={v:.2f}" for k, v in best.items()),
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
