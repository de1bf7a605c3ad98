"""Python-side benchmark: sprintblur's C++ core against vectorised NumPy/SciPy implementations of
the same definitions (SciPy's cKDTree), PCL's own SOR (through the core's reference target) and
Open3D where it is installed, on the same runner-like clouds in the same process.

Candidates run interleaved, round after round, and each figure is the median of thread CPU time,
so that a busy machine slows them alike; every figure is printed with its ratio to the baseline
(baseline time / sprintblur time: higher is better for sprintblur).

    python benchmarks/bench_correct_frame.py [--repeats 21] [--sizes 1000,2000,10000]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

import sprintblur
from sprintblur import _core
from sprintblur.sim.synthetic import runner_like_cloud

try:  # optional baseline
    import open3d as o3d
except ImportError:  # pragma: no cover - not installed here
    o3d = None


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


def open3d_sor(points, k=10, ratio=2.0):
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return cloud.remove_statistical_outlier(nb_neighbors=k, std_ratio=ratio)


def medians_ms(fns, repeats):
    """Each candidate's median thread CPU time in ms, the candidates interleaved."""
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.thread_time()
            fn()
            times[name].append(time.thread_time() - t)
    return {name: 1e3 * float(np.median(v)) for name, v in times.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--sizes", default="1000,2000,10000,100000")
    ap.add_argument("--r", type=float, default=0.4)
    ap.add_argument("--yt", type=float, default=0.05)
    ap.add_argument("--zt", type=float, default=0.05)
    args = ap.parse_args()
    print(f"single thread, median of {args.repeats} interleaved runs (thread CPU time); "
          f"r_t={args.r} y_t={args.yt} z_t={args.zt}; times in ms, (x) = baseline / sprintblur")
    r, yt, zt = args.r, args.yt, args.zt
    for n in [int(s) for s in args.sizes.split(",")]:
        pts = runner_like_cloud(n, seed=1)
        reps = max(3, args.repeats // 5) if n >= 50000 else args.repeats
        np.testing.assert_allclose(sprintblur.correct_frame(pts, r, yt, zt), scipy_correction(pts, r, yt, zt),
                                   atol=1e-9)
        assert np.array_equal(sprintblur.statistical_outlier_mask(pts), scipy_sor(pts))

        def chain():
            keep = sprintblur.statistical_outlier_mask(pts)
            return sprintblur.correct_frame(pts[keep], r, yt, zt)

        def scipy_chain():
            keep = scipy_sor(pts)
            return scipy_correction(pts[keep], r, yt, zt)

        fns = {
            "sor": lambda: sprintblur.statistical_outlier_mask(pts),
            "sor_scipy": lambda: scipy_sor(pts),
            "sor_pcl": lambda: _core.pcl_statistical_outlier_mask(pts, 10, 2.0),
            "correct": lambda: sprintblur.correct_frame(pts, r, yt, zt),
            "correct_scipy": lambda: scipy_correction(pts, r, yt, zt),
            "chain": chain,
            "chain_scipy": scipy_chain,
        }
        if o3d is not None:
            fns["sor_open3d"] = lambda: open3d_sor(pts)
        t = medians_ms(fns, reps)
        line = (f"{n:7d} pts | SOR {t['sor']:8.3f} (SciPy {t['sor_scipy'] / t['sor']:5.2f}x, "
                f"PCL {t['sor_pcl'] / t['sor']:5.2f}x")
        if "sor_open3d" in t:
            line += f", Open3D {t['sor_open3d'] / t['sor']:5.2f}x"
        line += (f") | proposed {t['correct']:8.3f} (SciPy {t['correct_scipy'] / t['correct']:6.1f}x) | "
                 f"SOR+proposed {t['chain']:8.3f} (SciPy {t['chain_scipy'] / t['chain']:6.1f}x)")
        print(line)
    if o3d is None:
        print("Open3D is not installed: no Open3D figures")


if __name__ == "__main__":
    main()
