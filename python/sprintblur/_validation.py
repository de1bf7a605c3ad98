"""Input checks shared by the public API: one place that turns bad input into clear errors."""
from __future__ import annotations

import numpy as np


def as_points(points, name: str = "points") -> tuple[np.ndarray, np.dtype]:
    """Return (C-contiguous float64 (N, 3) array, dtype to give results back in)."""
    arr = np.asarray(points)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must hold real numbers (float32 or float64), got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    out_dtype = arr.dtype if arr.dtype in (np.float32, np.float64) else np.dtype(np.float64)
    data = np.ascontiguousarray(arr, dtype=np.float64)
    if data.size and not np.isfinite(data).all():
        bad = int(np.flatnonzero(~np.isfinite(data).all(axis=1))[0])
        raise ValueError(f"{name} contains NaN or inf (first at row {bad})")
    return data, out_dtype


def as_times(times, n: int, name: str = "times") -> np.ndarray:
    """Per-point timestamps in seconds: finite, one per point, non-decreasing."""
    arr = np.asarray(times)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must be numeric seconds, got dtype {arr.dtype}")
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n},) to match the points, got {arr.shape}")
    t = arr.astype(np.float64)
    if t.size and not np.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf (first at index {int(np.flatnonzero(~np.isfinite(t))[0])})")
    if t.size > 1:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0])
            raise ValueError(f"{name} must be non-decreasing: times[{i + 1}] = {t[i + 1]!r} < times[{i}] = {t[i]!r}")
    return t


def as_nonnegative(value, name: str) -> float:
    """A radius or limit: a number >= 0, inf allowed, NaN refused."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}") from None
    if np.isnan(v) or v < 0:
        raise ValueError(f"{name} must be >= 0 (inf allowed), got {v!r}")
    return v


def as_positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)
