"""Writing results: corrected frames and recordings as PCD, PLY, LAS, CSV or NPZ.

``write_frames`` writes one file a frame (into a directory, ``frame_00012.pcd``) or one file
for all frames (with a ``frame`` field), plus the per-frame parameters and metrics beside
them (``frames.csv`` and ``frames.json`` in the directory, or ``<name>.frames.csv/.json``
next to the single file). ``write_recording`` writes one PointRecording (or columns) to one
file. Outputs are published as a set (``atomic.output_folder`` / ``output_files``): the
directory appears whole, with its manifest, or not at all; an existing output is refused
unless ``overwrite=True``, and a directory holding files we did not write is never replaced;
the files a recording was read from (``metadata["source"]``) and any ``protect`` paths are
never written.

Columns: x, y, z (float64 m), t (float64 s) when times are known, time_ns (int64) where the
recording has it (not in PLY, which has no 64-bit integers), reflectivity, tag, line
(uint8), frame (int32). LAS stores coordinates at 0.1 mm, t as GPS time and reflectivity
as intensity, the rest as extra-bytes dimensions.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

from .atomic import atomic_open, atomic_path, check_target, output_files, output_folder
from .recording import PointRecording

FORMATS = {"pcd": ".pcd", "ply": ".ply", "las": ".las", "laz": ".laz", "csv": ".csv", "npz": ".npz"}
_U8 = ("reflectivity", "tag", "line", "return_index")


def _frame_columns(frame, times=None) -> dict:
    """Per-point columns of one frame given as an array, a Frame, a PointRecording or a dict."""
    if isinstance(frame, PointRecording):
        cols = dict(frame.columns())
    elif isinstance(frame, dict):
        cols = {k: v for k, v in frame.items() if v is not None}
    elif hasattr(frame, "points") and hasattr(frame, "times"):
        cols = {"points": frame.points, "times": frame.times}
    else:
        cols = {"points": frame}
    pts = np.asarray(cols["points"], dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"frame points must be (N, 3), got {pts.shape}")
    cols["points"] = pts
    if times is not None:
        cols["times"] = times
    for k, v in list(cols.items()):
        if k == "points":
            continue
        v = np.asarray(v)
        if v.shape != (len(pts),):
            raise ValueError(f"frame column {k} has shape {v.shape}, expected ({len(pts)},)")
        cols[k] = v
    return cols


def _flat(cols: dict, *, ints64=True) -> dict:
    """Named 1-D columns in the order files get them."""
    p = cols["points"]
    out = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
    if "times" in cols:
        out["t"] = cols["times"].astype(np.float64)
    if "time_ns" in cols and ints64:
        out["time_ns"] = cols["time_ns"].astype(np.int64)
    for k in _U8:
        if k in cols:
            out[k] = np.clip(cols[k], 0, 255).astype(np.uint8)
    if "frame" in cols:
        out["frame"] = cols["frame"].astype(np.int32)
    return out


def _encode_csv(f, flat: dict):
    names = list(flat)
    f.write((",".join(names) + "\n").encode())
    if not names or len(flat[names[0]]) == 0:
        return
    fmt = ",".join("%.17g" if flat[k].dtype.kind == "f" else "%d" for k in names)
    # Object stacking keeps int64 nanoseconds exact.
    table = np.empty((len(flat[names[0]]), len(names)), dtype=object)
    for i, k in enumerate(names):
        table[:, i] = flat[k]
    np.savetxt(f, table, fmt=fmt, delimiter=",")


def _write_one(path, cols: dict, fmt: str, overwrite: bool, protect, pcd_encoding: str, ply_binary: bool):
    from . import las, pcd, ply

    if fmt == "pcd":
        data = pcd.encode_pcd(_flat(cols), pcd_encoding)
        with atomic_open(path, "wb", overwrite, protect) as f:
            f.write(data)
    elif fmt == "ply":
        flat = _flat(cols, ints64=False)
        data = ply.encode_ply(flat, binary=ply_binary, comments=["written by sprintblur"])
        with atomic_open(path, "wb", overwrite, protect) as f:
            f.write(data)
    elif fmt in ("las", "laz"):
        with atomic_path(path, overwrite, protect) as tmp:
            las.write_las(tmp, cols, compress=fmt == "laz")
    elif fmt == "csv":
        with atomic_open(path, "wb", overwrite, protect) as f:
            _encode_csv(f, _flat(cols))
    elif fmt == "npz":
        with atomic_open(path, "wb", overwrite, protect) as f:
            np.savez(f, **{k: v for k, v in cols.items()})
    else:
        raise ValueError(f"unknown output format {fmt!r} (known: {', '.join(FORMATS)})")


def _format_of(path, fmt):
    if fmt is None:
        ext = os.path.splitext(os.fspath(path))[1].lower()
        fmt = next((k for k, e in FORMATS.items() if e == ext), None)
        if fmt is None:
            raise ValueError(f"{path}: cannot tell the output format from the extension; pass format=")
    if fmt not in FORMATS:
        raise ValueError(f"unknown output format {fmt!r} (known: {', '.join(FORMATS)})")
    return fmt


def _sources(items):
    return [x.metadata["source"] for x in items if isinstance(x, PointRecording) and x.metadata.get("source")]


def write_recording(path, recording, *, format=None, overwrite=False, protect=(), pcd_encoding="binary",
                    ply_binary=True) -> str:
    """Write one recording (a PointRecording, a dict of columns or an (N, 3) array) to one file."""
    fmt = _format_of(path, format)
    cols = _frame_columns(recording)
    if isinstance(recording, PointRecording) and "frame" in recording.metadata:
        cols["frame"] = np.asarray(recording.metadata["frame"])
    protect = list(protect) + _sources([recording])
    check_target(path, overwrite, protect)
    _write_one(os.fspath(path), cols, fmt, overwrite, protect, pcd_encoding, ply_binary)
    return os.fspath(path)


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _table_targets(base):
    return base + ".csv", base + ".json"


def write_table(base, parameters: dict, metrics=None, *, extra=None, overwrite=False, protect=()):
    """``<base>.csv`` (one row a frame: the parameters and per-frame metrics) and ``<base>.json``
    (parameters, metrics and ``extra``). Columns must be equal-length 1-D arrays."""
    params, per_frame, n = _table_columns(parameters, metrics)
    csv_path, json_path = _table_targets(os.fspath(base))
    with output_files([csv_path, json_path], overwrite, protect) as tmp:
        _write_table_files(tmp, os.path.basename(os.fspath(base)), per_frame, n, params, metrics, extra)
    return csv_path, json_path


def _write_table_files(folder, name, per_frame, n, params, metrics, extra):
    with open(os.path.join(folder, name + ".csv"), "w", newline="") as f:
        names = list(per_frame)
        f.write(",".join(names) + "\n")
        for i in range(n):
            cells = []
            for k in names:
                x = per_frame[k][i]
                cells.append(repr(float(x)) if np.issubdtype(per_frame[k].dtype, np.floating) else str(x))
            f.write(",".join(cells) + "\n")
    doc = {"parameters": _jsonable(params), "metrics": _jsonable(metrics or {}), **_jsonable(extra or {})}
    with open(os.path.join(folder, name + ".json"), "w") as f:
        json.dump(doc, f, indent=1, allow_nan=False)


def _table_columns(parameters, metrics):
    params = {k: np.asarray(v) for k, v in (parameters or {}).items()}
    lens = {k: v.shape for k, v in params.items()}
    if any(len(s) != 1 for s in lens.values()) or len({s[0] for s in lens.values()}) > 1:
        raise ValueError(f"parameters must be 1-D arrays of one length, got shapes {lens}")
    n = next(iter(lens.values()))[0] if lens else 0
    per_frame = dict(params)
    for k, v in (metrics or {}).items():
        a = np.asarray(v)
        if a.ndim == 1 and a.shape[0] == n and n:
            per_frame[f"metric_{k}" if k in params else k] = a
    return params, per_frame, n


def write_frames(out, frames, *, format=None, one_file=False, times=None, parameters=None, metrics=None,
                 overwrite=False, protect=(), pcd_encoding="binary", ply_binary=True, prefix="frame") -> dict:
    """Write corrected frames.

    frames: a sequence of (N_i, 3) arrays, ``sprintblur.frames.Frame`` objects, PointRecordings or
    dicts of per-point columns (points, times, reflectivity, ...). times: optional per-frame
    time arrays for frames given as plain arrays. format: pcd (default for a directory), ply, las,
    laz, csv or npz; for one file, the extension decides unless given. one_file: False -> ``out`` is a directory
    with ``<prefix>_<index:05d><ext>`` files; True -> ``out`` is one file with a ``frame`` field.
    parameters: per-frame values (dict of 1-D arrays, one entry a frame); metrics: scalars or
    per-frame arrays. Returns {"frames": [paths], "table": (csv, json) or None}.
    """
    fmt = _format_of(out, format) if one_file else (format or "pcd")
    if fmt not in FORMATS:
        raise ValueError(f"unknown output format {fmt!r} (known: {', '.join(FORMATS)})")
    frames = list(frames)
    if times is not None and len(times) != len(frames):
        raise ValueError(f"{len(times)} time arrays for {len(frames)} frames")
    cols = [_frame_columns(fr, None if times is None else times[i]) for i, fr in enumerate(frames)]
    index = [int(getattr(fr, "index", i)) if not isinstance(fr, dict) else int(fr.get("index", i))
             for i, fr in enumerate(frames)]
    if len(set(index)) != len(index):
        index = list(range(len(frames)))
    if parameters is not None:
        for k, v in parameters.items():
            if np.ndim(v) != 1 or len(v) != len(frames):
                raise ValueError(f"parameter {k} must have one value a frame ({len(frames)}), got shape {np.shape(v)}")
    protect = list(protect) + _sources(frames)
    out = os.fspath(out)
    if one_file:
        keys = set.intersection(*(set(c) for c in cols)) if cols else {"points"}
        merged = {k: np.concatenate([c[k] for c in cols]) if cols else np.zeros((0, 3)) for k in keys}
        merged["frame"] = np.concatenate([np.full(len(c["points"]), i, np.int32) for c, i in zip(cols, index)]) \
            if cols else np.zeros(0, np.int32)
        base = os.path.splitext(out)[0] + ".frames"
        names = [os.path.basename(out)]
    else:
        base = os.path.join(out, "frames")
        names = [f"{prefix}_{i:05d}{FORMATS[fmt]}" for i in index]
    with_table = parameters is not None or metrics is not None
    if with_table:
        params = {"frame_index": np.asarray(index), **{k: np.asarray(v) for k, v in (parameters or {}).items()}}
        params, per_frame, n = _table_columns(params, metrics)
        extra = {"format": fmt, "files": names, "points_per_frame": [len(c["points"]) for c in cols]}
    if one_file:
        tables = list(_table_targets(base)) if with_table else []
        with output_files(tables + [out], overwrite, protect) as tmp:
            _write_one(os.path.join(tmp, names[0]), merged, fmt, False, (), pcd_encoding, ply_binary)
            if with_table:
                _write_table_files(tmp, os.path.basename(base), per_frame, n, params, metrics, extra)
        targets = [out]
    else:
        with output_folder(out, overwrite, protect, kind="frames") as tmp:
            for name, c in zip(names, cols):
                _write_one(os.path.join(tmp, name), c, fmt, False, (), pcd_encoding, ply_binary)
            if with_table:
                _write_table_files(tmp, "frames", per_frame, n, params, metrics, extra)
        targets = [os.path.join(out, name) for name in names]
        tables = list(_table_targets(base)) if with_table else []
    return {"frames": targets, "table": tuple(tables) if tables else None}
