"""The head vertex and the lateral/vertical thresholds y_t, z_t (paper III-A-2, Fig. 3).

The head region is placed from the body centroid: points at least ``min_height`` above it
and within ``radius`` of it horizontally; the highest point there is the head vertex. The
frame-to-frame |dy| and |dz| of the vertex, smoothed by a moving average, are y_t and z_t.
"""
from __future__ import annotations

import numpy as np


def head_vertex(points, centroid, min_height: float = 0.2, radius: float = 0.6) -> np.ndarray:
    """The highest point of the head region, or NaNs when the region is empty."""
    p = np.asarray(points, dtype=np.float64)
    c = np.asarray(centroid, dtype=np.float64)
    if p.shape[0] == 0 or not np.isfinite(c).all():
        return np.full(3, np.nan)
    horiz = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    region = (p[:, 2] >= c[2] + min_height) & (horiz <= radius)
    if not region.any():
        return np.full(3, np.nan)
    cand = p[region]
    return cand[int(np.argmax(cand[:, 2]))]


def head_track(frames, centroids, min_height: float = 0.2, radius: float = 0.6) -> np.ndarray:
    """(F, 3) head vertex of every frame (NaN rows where no head region was found)."""
    return np.array([head_vertex(getattr(f, "points", f), c, min_height, radius)
                     for f, c in zip(frames, centroids)]).reshape(-1, 3)


def moving_average(values, window: int) -> np.ndarray:
    """Centred moving average; near the ends the window shrinks to the samples there are."""
    v = np.asarray(values, dtype=np.float64)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if v.size == 0:
        return v.copy()
    half_lo = (window - 1) // 2
    half_hi = window // 2
    csum = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(v.size)
    lo = np.maximum(idx - half_lo, 0)
    hi = np.minimum(idx + half_hi + 1, v.size)
    return (csum[hi] - csum[lo]) / (hi - lo)


def _fill_gaps(values) -> np.ndarray:
    """Linear interpolation over NaNs (ends held constant)."""
    v = np.asarray(values, dtype=np.float64).copy()
    ok = np.isfinite(v)
    if not ok.any():
        raise ValueError("no frame has a head vertex: check the head region parameters")
    if not ok.all():
        idx = np.arange(v.size)
        v[~ok] = np.interp(idx[~ok], idx[ok], v[ok])
    return v


def interframe_change(series) -> np.ndarray:
    """|s[k+1] - s[k]| given to frame k; the last frame repeats the one before (F values)."""
    s = _fill_gaps(series)
    if s.size < 2:
        raise ValueError("thresholds need at least two frames")
    d = np.abs(np.diff(s))
    return np.concatenate([d, d[-1:]])


def lateral_vertical_thresholds(head, window: int = 5, floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(y_t, z_t) per frame from a (F, 3) head track."""
    h = np.asarray(head, dtype=np.float64)
    if h.ndim != 2 or h.shape[1] != 3:
        raise ValueError(f"head track must have shape (F, 3), got {h.shape}")
    y_t = np.maximum(moving_average(interframe_change(h[:, 1]), window), floor)
    z_t = np.maximum(moving_average(interframe_change(h[:, 2]), window), floor)
    return y_t, z_t
