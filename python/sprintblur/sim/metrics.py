"""Metrics of a (corrected or raw) runner frame against the simulation's ground truth.

All inputs are in track axes (x running direction, y left, z up). A frame's truth is a
``FrameTruth``: for each input point of the frame the body-surface point it came from,
carried to the frame's reference time (NaN where the point is not on the runner), and a
dense sample of the true body surface at the reference time with a visibility flag (seen
from the sensor, not hidden by the body itself).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class FrameTruth:
    index: int                  # frame number
    t_ref: float                # reference time (recording clock, s)
    truth: np.ndarray           # (M, 3) per input point, NaN where none
    label: np.ndarray           # (M,) labels of the frame's input points
    surface: np.ndarray         # (S, 3) true body surface at t_ref
    visible: np.ndarray         # (S,) seen from the sensor


def _as_points(a, name):
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be an (N, 3) array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def chamfer(a, b):
    """Symmetric Chamfer distance (mean of the two mean nearest-neighbour distances)."""
    a = _as_points(a, "a")
    b = _as_points(b, "b")
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (float(da.mean()) + float(db.mean()))


def depth_along_x(points, robust=True):
    """Extent of a cloud along x (the running direction); robust: 2nd to 98th percentile."""
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return float("nan")
    if robust:
        lo, hi = np.percentile(p[:, 0], [2.0, 98.0])
        return float(hi - lo)
    return float(p[:, 0].max() - p[:, 0].min())


def frame_metrics(points, truth: FrameTruth, index=None) -> dict:
    """Compare a frame's points (raw or corrected, track axes) with the ground truth.

    points: (N, 3). index: (N,) indices of these points into the frame's input points
    (for a method that drops points, e.g. the kept indices after outlier removal); None
    means the points correspond one to one to the frame's input points.

    Returns: n_points; n_truth (points with a body-surface truth); mean_error and
    p95_error (distance of each such point to its truth); chamfer_visible (Chamfer
    distance to the visible true surface) and chamfer_surface (to the whole surface);
    surface_to_points (mean distance from the visible surface to the nearest point);
    depth (apparent extent along x, robust) against depth_true, the same extent of the
    truth of all the frame's input points that have one (the body points the beams hit,
    at the reference time: the same sampling, without the blur); depth_error = depth -
    depth_true; depth_surface, the extent of the visible true surface (area-uniform).
    """
    p = _as_points(points, "points")
    m = len(truth.truth)
    if index is None:
        if len(p) != m:
            raise ValueError(f"{len(p)} points but the frame has {m} input points; pass index=")
        idx = np.arange(m)
    else:
        idx = np.asarray(index)
        if idx.shape != (len(p),) or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError("index must be an integer array with one entry per point")
        if len(idx) and (idx.min() < 0 or idx.max() >= m):
            raise ValueError(f"index out of range for a frame of {m} input points")
    t = truth.truth[idx]
    has = np.all(np.isfinite(t), axis=1)
    err = np.linalg.norm(p[has] - t[has], axis=1)
    vis = truth.surface[truth.visible]
    out = {
        "n_points": int(len(p)),
        "n_truth": int(has.sum()),
        "mean_error": float(err.mean()) if len(err) else float("nan"),
        "p95_error": float(np.percentile(err, 95)) if len(err) else float("nan"),
        "chamfer_visible": chamfer(p, vis) if len(p) and len(vis) else float("nan"),
        "chamfer_surface": chamfer(p, truth.surface) if len(p) else float("nan"),
        "surface_to_points": float(cKDTree(p).query(vis)[0].mean()) if len(p) and len(vis) else float("nan"),
        "depth": depth_along_x(p),
        "depth_true": depth_along_x(truth.truth[np.all(np.isfinite(truth.truth), axis=1)]),
        "depth_surface": depth_along_x(vis),
    }
    out["depth_error"] = out["depth"] - out["depth_true"]
    return out


def summarize(per_frame: list, halves=True) -> dict:
    """Means of per-frame metrics over the run and, if ``halves``, its first and second half."""
    keys = [k for k in per_frame[0] if isinstance(per_frame[0][k], (int, float))] if per_frame else []

    def mean_of(rows):
        return {k: float(np.nanmean([r[k] for r in rows])) for k in keys} if rows else {}

    out = {"all": mean_of(per_frame)}
    if halves:
        h = len(per_frame) // 2
        out["first_half"] = mean_of(per_frame[:h])
        out["second_half"] = mean_of(per_frame[h:])
    return out
