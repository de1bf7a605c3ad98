"""Grouping benchmark: the C++ farthest-point sampling and ball query against vectorised
pure-PyTorch versions of the same definitions, in the same process on the same batches
(the shapes of one PointNet++ SSG training step: batch 24, 1,024 -> 512 and 512 -> 128).

    python benchmarks/bench_grouping.py [--repeats 5] [--batch 24] [--threads 0]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from sprintblur.recognition import grouping


def best_of(fn, repeats):
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=24)
    ap.add_argument("--threads", type=int, default=0, help="C++ kernel threads (0 = all cores)")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.batch < 1:
        raise SystemExit("--repeats and --batch must be >= 1")
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} torch threads; best of {args.repeats}")
    print(f"{'kernel':34s} {'C++ [ms]':>10s} {'PyTorch [ms]':>13s} {'ratio':>7s}  equal")
    for n, m, r, k in ((1024, 512, 0.2, 32), (512, 128, 0.4, 64)):
        xyz = torch.rand(args.batch, n, 3) * 2 - 1
        t_cpp, fps_c = best_of(lambda: grouping.farthest_point_sample(xyz, m, threads=args.threads), args.repeats)
        t_pt, fps_t = best_of(lambda: grouping.farthest_point_sample_torch(xyz, m), args.repeats)
        same = torch.equal(fps_c, fps_t)
        print(f"{f'FPS {n} -> {m}':34s} {1e3 * t_cpp:10.2f} {1e3 * t_pt:13.2f} {t_pt / t_cpp:6.1f}x  {same}")
        centres = grouping.index_points(xyz, fps_c)
        t_cpp, bq_c = best_of(lambda: grouping.ball_query(xyz, centres, r, k, threads=args.threads), args.repeats)
        t_pt, bq_t = best_of(lambda: grouping.ball_query_torch(xyz, centres, r, k), args.repeats)
        same = torch.equal(bq_c, bq_t)
        print(f"{f'ball query {m} x {n}, r {r}, k {k}':34s} {1e3 * t_cpp:10.2f} {1e3 * t_pt:13.2f} "
              f"{t_pt / t_cpp:6.1f}x  {same}")


if __name__ == "__main__":
    main()
