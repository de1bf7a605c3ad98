"""NumPy files: ``.npy`` arrays and ``.npz`` archives of named per-point arrays.

.npy: (N, 3) points; (N, 4+) points and time in seconds in column 3 (a 5th column, if
any, as the reflectivity); or a structured array with named fields (x, y, z, t, ...).
Memory-mapped (``mmap_mode="r"``), so only the float64 result is held in memory.
.npz: keys ``points`` (N, 3) and ``times`` (N,) (or ``time_ns``), optional
``reflectivity``, ``tag``, ``line``, ``return_index``, ``frame``; other arrays of length N
go to ``metadata["fields"]``, everything else to ``metadata["arrays"]``.
"""
from __future__ import annotations

import os

import numpy as np

from .recording import OPTIONAL_FIELDS, PointRecording, recording_from_fields


def read_npy(path, *, time_unit="s", require_time=False) -> PointRecording:
    path = os.fspath(path)
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ValueError(f"{path}: not a readable .npy file ({e})") from None
    if arr.dtype.names:
        return recording_from_fields({k: arr[k] for k in arr.dtype.names}, source=path, fmt="npy",
                                     time_unit=time_unit, require_time=require_time)
    if arr.ndim != 2 or arr.shape[1] < 3 or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{path}: .npy array must be numeric (N, 3) or (N, 4+), got {arr.dtype} {arr.shape}")
    fields = {"x": arr[:, 0], "y": arr[:, 1], "z": arr[:, 2]}
    if arr.shape[1] >= 4:
        fields["t"] = arr[:, 3]
    if arr.shape[1] >= 5:
        fields["reflectivity"] = arr[:, 4]
    return recording_from_fields(fields, source=path, fmt="npy", time_unit=time_unit, require_time=require_time)


def read_npz(path, *, require_time=False) -> PointRecording:
    path = os.fspath(path)
    # A damaged zip archive can fail in many ways (BadZipFile, zlib.error, NotImplementedError
    # for a mangled compression method, RuntimeError, ...): all of them mean "cannot read".
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:
        raise ValueError(f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from None
    with z:
        try:
            data = {k: z[k] for k in z.files}
        except Exception as e:
            raise ValueError(f"{path}: corrupt .npz member ({type(e).__name__}: {e})") from None
    if "points" not in data:
        raise ValueError(f"{path}: .npz has no 'points' array (keys: {', '.join(data) or 'none'})")
    pts = data.pop("points")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{path}: .npz 'points' must be (N, 3), got {pts.shape}")
    n = pts.shape[0]
    fields = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}
    arrays = {}
    for k, v in data.items():
        if v.ndim == 1 and v.shape[0] == n:
            fields[k] = v
        else:
            if k in ("times", "time_ns", *OPTIONAL_FIELDS):
                raise ValueError(f"{path}: .npz '{k}' has shape {v.shape}, expected ({n},)")
            arrays[k] = v
    rec = recording_from_fields(fields, source=path, fmt="npz", time_field="times" if "times" in fields else None,
                                require_time=require_time)
    if arrays:
        rec.metadata["arrays"] = arrays
    return rec
