"""What decoding LAZ in the worker process costs against decoding it in the calling process.

Writes a LAS 1.4 point-format-6 LAZ file of N points (as ``write_recording`` writes one: times,
reflectivity, tag, line) and reads it three ways in one process, interleaved, R times each:
in this process (``las.read_here``, what the worker itself runs), through the worker with a fresh
worker each time (its start included), and through a warm worker. Also ``iter_chunks`` through the
warm worker. Prints the medians and the ratios to the in-process read.

    python benchmarks/bench_laz_worker.py [--points 5000000] [--repeats 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=5_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args(argv)

    from sprintblur.io import las, laz_worker
    from sprintblur.io.read import iter_chunks, read
    from sprintblur.io.recording import PointRecording
    from sprintblur.io.writers import write_recording

    rng = np.random.default_rng(0)
    n = args.points
    rec = PointRecording(rng.uniform(-20, 20, (n, 3)), np.sort(rng.uniform(0, 60, n)),
                         reflectivity=rng.integers(0, 255, n), tag=rng.integers(0, 3, n), line=rng.integers(0, 6, n))
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "big.laz")
        write_recording(path, rec)
        size = os.path.getsize(path)
        laspy, limits = las._laspy(), las.resolve(None)

        def here():
            return las.read_here(laspy, path, None, limits)

        def cold():
            for w in laz_worker.Worker._idle:
                w._retire()
            laz_worker.Worker._idle.clear()
            return read(path)

        def warm():
            return read(path)

        def chunks():
            return sum(len(c.points) for c in iter_chunks(path, chunk_points=1_000_000))

        warm()   # a worker exists for the warm runs
        times = {k: [] for k in ("in process", "worker, cold", "worker, warm", "iter_chunks, warm")}
        for _ in range(args.repeats):
            for name, fn in zip(times, (here, cold, warm, chunks)):
                t = time.perf_counter()
                got = fn()
                times[name].append(time.perf_counter() - t)
                assert (got if isinstance(got, int) else len(got.points)) == n
        base = statistics.median(times["in process"])
        result = {"points": n, "file_bytes": size, "repeats": args.repeats,
                  "seconds": {k: statistics.median(v) for k, v in times.items()},
                  "ratio_to_in_process": {k: statistics.median(v) / base for k, v in times.items()}}
    print(f"{n:,} points, {size / 1e6:.1f} MB of LAZ; medians of {args.repeats}")
    for k in times:
        print(f"  {k:18s} {result['seconds'][k]:7.3f} s   {result['ratio_to_in_process'][k]:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
