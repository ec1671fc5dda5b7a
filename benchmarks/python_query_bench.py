#!/usr/bin/env python3
"""Python query benchmark against the C++ query_bench, in the same run (docs/benchmarks.md).

Usage: PYTHONPATH=build/python /usr/bin/python3 benchmarks/python_query_bench.py --query-bench build/benchmarks/query_bench \
           [--db /tmp/fastcal_query_bench.h5] [--queries 10000] [--rounds 5] [--keep]

1. runs query_bench (which writes the full-size synthetic database if it is missing:
   4101 paraboloids x 11 temperatures x 2226 actuators) with --keep, and prints its figures;
2. in this process: fastcal.open() (wall time), then 10,000 random points over the cap
   (azimuth uniform, cos(zenith) uniform over the 40 deg cap, T uniform in -10..40 degC)
   as one query_batch call, --rounds times interleaved with the same batch into a reused
   array (out=): medians in queries/s; then 2000 of the points one db.query() call at a
   time (queries/s: the per-call overhead of Python);
3. removes the database unless --keep.
"""
import argparse
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

import fastcal


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--query-bench", required=True)
    p.add_argument("--db", default="/tmp/fastcal_query_bench.h5")
    p.add_argument("--queries", type=int, default=10000)
    p.add_argument("--keep", action="store_true")
    p.add_argument("--rounds", type=int, default=5)
    a = p.parse_args()

    print(f"load average {os.getloadavg()[0]:.2f}")
    print("== C++ query_bench")
    sys.stdout.flush()
    subprocess.run([a.query_bench, "--db", a.db, "--queries", str(a.queries), "--keep"], check=True)
    print("== Python (fastcal module)")
    t0 = time.perf_counter()
    db = fastcal.open(a.db)
    open_s = time.perf_counter() - t0
    print(f"fastcal.open: {open_s:.2f} s (the library's own figure: {db.open_s:.2f} s); load average {os.getloadavg()[0]:.2f}")
    rng = np.random.default_rng(7)
    n = a.queries
    az = rng.uniform(0, 360, n)
    zen = np.degrees(np.arccos(rng.uniform(math.cos(math.radians(40)), 1, n)))
    t = rng.uniform(-10, 40, n)
    db.query_batch(az[:1000], zen[:1000], t[:1000])  # warm-up
    # Interleaved rounds (the machine is shared: medians): a new result each call, and
    # the same batch written into one reused array (out=).
    out = np.empty((n, db.num_actuators))
    fresh, reused = [], []
    for _ in range(a.rounds):
        t0 = time.perf_counter()
        strokes, status = db.query_batch(az, zen, t)
        fresh.append(time.perf_counter() - t0)
        del strokes
        t0 = time.perf_counter()
        db.query_batch(az, zen, t, out=out)
        reused.append(time.perf_counter() - t0)
    refused = int(np.count_nonzero(status))
    for name, v in (("query_batch (new result)", fresh), ("query_batch (out=, reused)", reused)):
        print(f"{name}, {n} random points, one thread: median {n / statistics.median(v):.0f} queries/s "
              f"(rounds {', '.join(f'{n / x:.0f}' for x in v)}; {refused} refused; output {out.nbytes / 1048576:.0f} MB)")
    m = min(n, 2000)
    t0 = time.perf_counter()
    for i in range(m):
        db.query(float(az[i]), float(zen[i]), float(t[i]))
    single_s = time.perf_counter() - t0
    print(f"db.query one call per point, {m} points: {m / single_s:.0f} queries/s")
    print(f"load average after {os.getloadavg()[0]:.2f}")
    if not a.keep:
        os.remove(a.db)


if __name__ == "__main__":
    main()
