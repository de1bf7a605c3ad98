"""Per-frame filters: statistical outlier removal and the paper's constrained-centroid correction.

The work is done in the C++ core (a uniform grid, or nanoflann's kd-tree where a grid does not
fit; GIL released); this module checks the input and restores the caller's dtype.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from . import _core
from ._validation import as_nonnegative, as_points, as_positive_int, as_threads

SOR_DEFINITIONS = ("pcl", "open3d")


def correct_frame(points, r_t: float, y_t: float = math.inf, z_t: float = math.inf, *,
                  threads: int = 1, return_counts: bool = False):
    """The proposed dynamic noise correction (paper, section III-A).

    Every point P_i is replaced by the centroid of the points P_j of the input with
    ``|P_j - P_i| <= r_t``, ``|y_j - y_i| <= y_t`` and ``|z_j - z_i| <= z_t`` (P_i included, so a
    point with no other neighbour keeps its place). With ``y_t = z_t = inf`` this is the previous
    method of the paper's reference [12], the sphere alone.

    Returns an (N, 3) array of the input's dtype; with ``return_counts`` also the number of
    points averaged for each point.
    """
    data, dtype = as_points(points)
    r_t = as_nonnegative(r_t, "r_t")
    y_t = as_nonnegative(y_t, "y_t")
    z_t = as_nonnegative(z_t, "z_t")
    out, counts = _core.constrained_centroid(data, r_t, y_t, z_t, threads=as_threads(threads))
    out = out.astype(dtype, copy=False)
    return (out, counts) if return_counts else out


def correct_frame_previous(points, r_t: float, **kwargs):
    """The previous method [12]: the centroid inside the sphere of radius r_t, no y/z limits."""
    return correct_frame(points, r_t, math.inf, math.inf, **kwargs)


def _check_sor_args(k, std_ratio, definition):
    k = as_positive_int(k, "k")
    try:
        std_ratio = float(std_ratio)
    except (TypeError, ValueError):
        raise ValueError(f"std_ratio must be a finite number, got {std_ratio!r}") from None
    if not math.isfinite(std_ratio):
        raise ValueError(f"std_ratio must be a finite number, got {std_ratio!r}")
    if definition not in SOR_DEFINITIONS:
        raise ValueError(f"definition must be one of {SOR_DEFINITIONS}, got {definition!r}")
    return k, std_ratio


def statistical_outlier_mask(points, k: int = 10, std_ratio: float = 2.0, definition: str = "pcl", *,
                             threads: int = 1, return_details: bool = False):
    """Statistical outlier removal; returns a bool mask, True = kept.

    ``definition="pcl"`` (default): mean distance to the k nearest *other* points, sample std,
    kept when ``mean_i <= mu + std_ratio * sigma``, exactly as ``pcl::StatisticalOutlierRemoval``.
    ``definition="open3d"``: as Open3D's ``remove_statistical_outlier`` (the point itself is one
    of its k neighbours; kept when ``0 < mean_i < threshold``).

    An empty cloud gives an empty mask. ``return_details`` adds the per-point mean distances and
    the threshold.
    """
    data, _ = as_points(points)
    k, std_ratio = _check_sor_args(k, std_ratio, definition)
    if data.shape[0] == 0:
        mask, mean, thr = np.zeros(0, bool), np.zeros(0), float("nan")
    else:
        mask, mean, thr = _core.statistical_outlier_removal(data, k, std_ratio, definition, threads=as_threads(threads))
    return (mask, mean, thr) if return_details else mask


def remove_statistical_outliers(points, k: int = 10, std_ratio: float = 2.0, definition: str = "pcl"):
    """The inliers of ``statistical_outlier_mask``, in the input's order and dtype."""
    arr = np.asarray(points)
    mask = statistical_outlier_mask(arr, k, std_ratio, definition)
    return arr[mask]


def statistical_outlier_masks(frames: Sequence, k: int = 10, std_ratio: float = 2.0, definition: str = "pcl", *,
                              threads: int = 0) -> list[np.ndarray]:
    """``statistical_outlier_mask`` for many frames at once, in parallel (0 threads = all cores)."""
    k, std_ratio = _check_sor_args(k, std_ratio, definition)
    datas = [as_points(f, f"frame {i}")[0] for i, f in enumerate(frames)]
    masks: list = [None] * len(datas)
    busy = [i for i, d in enumerate(datas) if d.shape[0] > 0]
    for i in range(len(datas)):
        if datas[i].shape[0] == 0:
            masks[i] = np.zeros(0, bool)
    results = _core.statistical_outlier_removal_frames([datas[i] for i in busy], k, std_ratio, definition,
                                                      threads=as_threads(threads))
    for i, (mask, _, _) in zip(busy, results):
        masks[i] = mask
    return masks


def correct_frames(frames: Sequence, r_t, y_t, z_t, *, threads: int = 0) -> list[np.ndarray]:
    """``correct_frame`` for many frames with per-frame r_t, y_t, z_t, in parallel."""
    checked = [as_points(f, f"frame {i}") for i, f in enumerate(frames)]
    n = len(checked)
    params = []
    for name, values in (("r_t", r_t), ("y_t", y_t), ("z_t", z_t)):
        raw = np.asarray(values)
        if raw.dtype.kind not in "fiu":
            raise ValueError(f"{name} must be numbers (one, or one per frame), got dtype {raw.dtype}")
        try:
            arr = np.broadcast_to(raw.astype(np.float64), (n,))
        except ValueError:
            raise ValueError(f"{name} must be one number or one per frame ({n}), got shape {raw.shape}") from None
        params.append([as_nonnegative(v, f"{name}[{i}]") for i, v in enumerate(arr)])
    results = _core.constrained_centroid_frames([d for d, _ in checked], *params, threads=as_threads(threads))
    return [out.astype(dtype, copy=False) for (out, _), (_, dtype) in zip(results, checked)]
