"""Python-side benchmark: sprintblur's C++ core against vectorised NumPy/SciPy implementations of
the same definitions, timed in the same process on the same runner-like clouds.

    python benchmarks/bench_correct_frame.py [--repeats 7] [--sizes 1000,2000,10000]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

import sprintblur
from sprintblur import _core
from sprintblur.synthetic import runner_like_cloud


def scipy_correction(points, r, y_t, z_t):
    """The constrained centroid with SciPy's kd-tree: all pairs within r, then the y/z limits."""
    tree = cKDTree(points)
    pairs = tree.query_pairs(r, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(len(points))])
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(len(points))])
    d = points[j] - points[i]
    ok = (np.abs(d[:, 1]) <= y_t) & (np.abs(d[:, 2]) <= z_t)
    i, j = i[ok], j[ok]
    counts = np.bincount(i, minlength=len(points))
    sums = np.stack([np.bincount(i, weights=points[j, a], minlength=len(points)) for a in range(3)], axis=1)
    return sums / counts[:, None]


def scipy_sor(points, k=10, ratio=2.0):
    dist, _ = cKDTree(points).query(points, k + 1)
    mean = dist[:, 1:].mean(axis=1)
    return mean <= mean.mean() + ratio * mean.std(ddof=1)


def median_s(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sizes", default="1000,2000,10000,100000")
    ap.add_argument("--r", type=float, default=0.4)
    ap.add_argument("--yt", type=float, default=0.05)
    ap.add_argument("--zt", type=float, default=0.05)
    args = ap.parse_args()
    print(f"single thread, median of {args.repeats}; r_t={args.r} y_t={args.yt} z_t={args.zt}; times in ms")
    print(f"{'points':>8} {'correct':>9} {'scipy':>9} {'ratio':>7} {'sor':>8} {'scipy':>8} {'ratio':>7} {'pcl':>8} {'ratio':>7}")
    for n in [int(s) for s in args.sizes.split(",")]:
        pts = runner_like_cloud(n, seed=1)
        reps = max(2, args.repeats // 3) if n >= 50000 else args.repeats
        ours = median_s(lambda: sprintblur.correct_frame(pts, args.r, args.yt, args.zt), reps)
        ref = median_s(lambda: scipy_correction(pts, args.r, args.yt, args.zt), reps)
        np.testing.assert_allclose(sprintblur.correct_frame(pts, args.r, args.yt, args.zt),
                                   scipy_correction(pts, args.r, args.yt, args.zt), atol=1e-9)
        sor = median_s(lambda: sprintblur.statistical_outlier_mask(pts), reps)
        sor_ref = median_s(lambda: scipy_sor(pts), reps)
        pcl = median_s(lambda: _core.pcl_statistical_outlier_mask(pts, 10, 2.0), reps)
        print(f"{n:8d} {ours * 1e3:9.3f} {ref * 1e3:9.3f} {ref / ours:7.1f} {sor * 1e3:8.3f} {sor_ref * 1e3:8.3f} "
              f"{sor_ref / sor:7.1f} {pcl * 1e3:8.3f} {pcl / sor:7.2f}")
    print("ratio = reference time / sprintblur time (higher is better for sprintblur)")


if __name__ == "__main__":
    main()
