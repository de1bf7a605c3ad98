"""Independent brute-force references for the tests: plain NumPy, no kd-tree."""
import numpy as np


def brute_correction(points, r, y_t, z_t):
    p = np.asarray(points, dtype=np.float64)
    d = p[None, :, :] - p[:, None, :]          # d[i, j] = P_j - P_i
    inside = ((np.abs(d[..., 1]) <= y_t) & (np.abs(d[..., 2]) <= z_t)
              & ((d[..., 0] ** 2 + d[..., 1] ** 2) + d[..., 2] ** 2 <= r * r))
    counts = inside.sum(axis=1)
    return (inside[..., None] * p[None, :, :]).sum(axis=1) / counts[:, None], counts


def sorted_distances(points):
    p = np.asarray(points, dtype=np.float64)
    return np.sort(np.sqrt(((p[None] - p[:, None]) ** 2).sum(-1)), axis=1)


def brute_sor_pcl(points, k, ratio):
    dist = sorted_distances(points)
    mean = dist[:, 1:k + 1].mean(axis=1)
    thr = mean.mean() + ratio * mean.std(ddof=1)
    return mean <= thr, mean, thr


def brute_sor_open3d(points, k, ratio):
    dist = sorted_distances(points)
    mean = dist[:, :k].mean(axis=1)
    pos = mean > 0
    mu = mean[pos].sum() / mean.size
    sigma = np.sqrt(((mean[pos] - mu) ** 2).sum() / (mean.size - 1))
    thr = mu + ratio * sigma
    return pos & (mean < thr), mean, thr


def clusters_with_outliers(n, seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 0.03, (n, 3)) + rng.choice([[0, 0, 1], [0.5, 0, 1.2], [0.2, 0.3, 0.8]], n)
    far = rng.random(n) < 0.05
    pts[far] = rng.uniform(-2, 2, (far.sum(), 3))
    return pts
