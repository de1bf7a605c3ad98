"""The result of reading a point-cloud file: points, per-point time and what else the format has."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

# Optional per-point columns and the dtype each is stored in.
OPTIONAL_FIELDS = {"time_ns": np.int64, "reflectivity": np.uint8, "tag": np.uint8, "line": np.uint8,
                   "return_index": np.uint8}


@dataclass
class PointRecording:
    """Points as read from a file, in the file's (sensor's) frame.

    points: (N, 3) float64 metres. times: (N,) float64 seconds; formats that store integer
    nanoseconds (LVX, LVX2, Livox CSV, ROS bags) give ``time_ns`` (absolute, int64) and
    ``times = (time_ns - metadata["time_origin_ns"]) * 1e-9``; other formats give their time
    field as stored, in seconds. Optional per-point columns are None where the format has none.
    device: type, serial and extrinsics where known; metadata: what else the reader found
    (format, version, time source, counts).
    """

    points: np.ndarray
    times: np.ndarray
    time_ns: Optional[np.ndarray] = None
    reflectivity: Optional[np.ndarray] = None
    tag: Optional[np.ndarray] = None
    line: Optional[np.ndarray] = None
    return_index: Optional[np.ndarray] = None
    device: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64)
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {self.points.shape}")
        n = self.points.shape[0]
        self.times = np.asarray(self.times, dtype=np.float64)
        if self.times.shape != (n,):
            raise ValueError(f"times must have shape ({n},), got {self.times.shape}")
        for name, dtype in OPTIONAL_FIELDS.items():
            v = getattr(self, name)
            if v is None:
                continue
            v = np.asarray(v)
            if v.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {v.shape}")
            setattr(self, name, v.astype(dtype, copy=False))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times.max() - self.times.min()) if len(self) else 0.0

    def columns(self) -> dict:
        """The per-point arrays present, by name (points, times and the optional ones)."""
        cols = {"points": self.points, "times": self.times}
        cols.update({k: getattr(self, k) for k in OPTIONAL_FIELDS if getattr(self, k) is not None})
        return cols

    def subset(self, index) -> "PointRecording":
        """The points selected by a boolean mask, index array or slice (other fields follow)."""
        cols = {k: v[index] for k, v in self.columns().items()}
        return replace(self, **cols, device=dict(self.device), metadata=dict(self.metadata))

    def sorted_by_time(self) -> "PointRecording":
        """The same points in non-decreasing time (stable); self if already so."""
        if len(self) < 2 or not (np.diff(self.times) < 0).any():
            return self
        return self.subset(np.argsort(self.times, kind="stable"))

    def valid(self) -> np.ndarray:
        """Mask of real returns: finite, and not (0, 0, 0), which Livox writes where a beam got no echo."""
        return np.isfinite(self.points).all(axis=1) & np.any(self.points != 0.0, axis=1)

    def frames(self, frame_duration: float = 0.05, **kwargs):
        """Cut into fixed-duration frames with ``sprintblur.frames.split_frames``.

        Points are put in time order first (multi-device files interleave); a frame's
        ``source_indices`` then index the time-sorted recording, ``self.sorted_by_time()``.
        """
        from ..frames import split_frames

        rec = self.sorted_by_time()
        return split_frames(rec.points, rec.times, frame_duration, **kwargs)


# Field names that formats with named per-point fields (PCD, PLY, CSV, NPZ, PointCloud2) use.
TIME_NAMES = ("t", "time", "times", "timestamp", "offset_time", "gps_time")
REFLECTIVITY_NAMES = ("reflectivity", "intensity")
LINE_NAMES = ("line", "ring", "laser_id", "channel")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def _pick(names, wanted):
    low = {n.lower(): n for n in names}
    for w in wanted:
        if w in low:
            return low[w]
    return None


def recording_from_fields(fields: dict, *, source: str, fmt: str, time_field=None, time_unit=None,
                          require_time: bool = False, metadata=None) -> PointRecording:
    """Build a PointRecording from named per-point columns (x, y, z and friends).

    The time is the first of ``TIME_NAMES`` present (or ``time_field``); float columns are
    seconds and integer columns nanoseconds unless ``time_unit`` ('s', 'ms', 'us', 'ns') says
    otherwise. An integer time in ns also becomes ``time_ns``; a ``time_ns`` column is taken
    as such. Without any time the times are zero and ``metadata["time_source"]`` is None
    (refused instead with ``require_time``). Fields not understood are kept in
    ``metadata["fields"]``; a ``frame`` column (written by ``writers``) in ``metadata["frame"]``.
    """
    names = list(fields)
    axes = [_pick(names, (a,)) for a in "xyz"]
    if None in axes:
        raise ValueError(f"{source}: no {'/'.join(a for a, n in zip('xyz', axes) if n is None)} field "
                         f"(fields: {', '.join(names)})")
    n = len(fields[axes[0]])
    points = np.empty((n, 3), np.float64)
    for i, a in enumerate(axes):
        points[:, i] = fields[a]
    used = set(axes)
    meta = {"format": fmt, **(metadata or {})}
    tname = time_field if time_field is not None else _pick(names, TIME_NAMES)
    if time_field is not None and time_field not in fields:
        raise ValueError(f"{source}: no time field {time_field!r} (fields: {', '.join(names)})")
    ns_name = _pick(names, ("time_ns",))
    time_ns = None
    if ns_name is not None:
        time_ns = np.asarray(fields[ns_name]).astype(np.int64)
        used.add(ns_name)
    if tname is not None:
        col = np.asarray(fields[tname])
        unit = time_unit or ("s" if np.issubdtype(col.dtype, np.floating) else "ns")
        if unit not in TIME_UNITS:
            raise ValueError(f"time_unit must be one of {', '.join(TIME_UNITS)}, got {unit!r}")
        times = col.astype(np.float64) * TIME_UNITS[unit]
        if unit == "ns" and np.issubdtype(col.dtype, np.integer) and time_ns is None:
            time_ns = col.astype(np.int64)
            origin = int(time_ns.min()) if n else 0
            times = (time_ns - origin) * 1e-9
            meta["time_origin_ns"] = origin
        meta["time_source"] = f"field {tname} ({unit})"
        used.add(tname)
    elif time_ns is not None:
        origin = int(time_ns.min()) if n else 0
        times = (time_ns - origin) * 1e-9
        meta["time_origin_ns"] = origin
        meta["time_source"] = f"field {ns_name} (ns)"
    else:
        if require_time:
            raise ValueError(f"{source}: no time field (looked for {', '.join(TIME_NAMES)}; fields: {', '.join(names)})")
        times = np.zeros(n)
        meta["time_source"] = None
    if times.size and not np.isfinite(times).all():
        raise ValueError(f"{source}: time field holds NaN or inf")
    opt = {}
    for key, cands in (("reflectivity", REFLECTIVITY_NAMES), ("tag", ("tag",)), ("line", LINE_NAMES),
                       ("return_index", ("return_index",))):
        name = _pick(names, cands)
        if name is None:
            continue
        v = np.asarray(fields[name])
        lossy = v.size and (np.nanmin(v) < 0 or np.nanmax(v) > 255 or
                            (np.issubdtype(v.dtype, np.floating) and not (v == np.round(v)).all()))
        if lossy:   # not a byte (e.g. a 16-bit or normalised intensity): also kept whole in metadata
            meta[f"{key}_rounded_from"] = name
            meta.setdefault("fields", {})[name] = v
        opt[key] = np.clip(np.nan_to_num(np.rint(v) if np.issubdtype(v.dtype, np.floating) else v), 0, 255)
        used.add(name)
    frame = _pick(names, ("frame",))
    if frame is not None:
        meta["frame"] = np.asarray(fields[frame]).astype(np.int64)
        used.add(frame)
    rest = {k: np.asarray(v) for k, v in fields.items() if k not in used}
    if rest:
        meta.setdefault("fields", {}).update(rest)
    return PointRecording(points, times, time_ns=time_ns, metadata=meta, **opt)
