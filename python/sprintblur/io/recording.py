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

    @property
    def has_time(self) -> bool:
        """Whether the file gave per-point times (False: ``times`` are all zero, ``time_source`` None)."""
        return self.metadata.get("time_source") is not None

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


INT64_MAX = np.iinfo(np.int64).max
INT64_MIN = np.iinfo(np.int64).min


def integer_ns(values, *, source, what) -> np.ndarray:
    """Integer nanoseconds as int64, refusing values int64 cannot hold (instead of wrapping them)."""
    v = np.asarray(values)
    if not np.issubdtype(v.dtype, np.integer):
        return float_seconds_to_ns(v, 1e-9, source=source, what=what)
    if v.size and v.dtype.kind == "u" and int(v.max()) > INT64_MAX:
        raise ValueError(f"{source}: {what} holds {int(v.max())} ns, beyond int64 nanoseconds (year 2262)")
    return v.astype(np.int64)


def float_seconds_to_ns(values, unit_s: float = 1.0, *, source, what) -> np.ndarray:
    """Times in ``unit_s`` seconds (float) as int64 ns, refusing NaN, inf and values beyond int64 ns."""
    v = np.asarray(values, dtype=np.float64)
    if not v.size:
        return np.zeros(v.shape, np.int64)
    if not np.isfinite(v).all():
        raise ValueError(f"{source}: {what} holds NaN or inf")
    with np.errstate(over="ignore"):   # an overflow to inf is refused just below
        ns = v * (unit_s * 1e9)
    # 2**63 is exact in float64; anything at or beyond it would wrap to INT64_MIN.
    if ns.max() >= 2.0 ** 63 or ns.min() < -(2.0 ** 63):
        raise ValueError(f"{source}: {what} holds {float(v[np.argmax(np.abs(ns))]):g} "
                         f"({'s' if unit_s == 1.0 else f'x {unit_s:g} s'}), beyond int64 nanoseconds (+-292 years)")
    return np.rint(ns).astype(np.int64)


def add_ns(base, offsets, *, source, what) -> np.ndarray:
    """``base + offsets`` in int64 ns (``base`` a Python int or an array broadcast against ``offsets``),
    refused where the sum would pass int64 instead of wrapping."""
    o = np.asarray(offsets)
    if isinstance(base, (int, np.integer)):
        b_lo = b_hi = int(base)
    else:
        b = np.asarray(base)
        if not b.size:
            return np.zeros(np.broadcast_shapes(b.shape, o.shape), np.int64)
        b_lo, b_hi = int(b.min()), int(b.max())
    if not o.size:
        return np.zeros(o.shape, np.int64)
    hi, lo = b_hi + int(o.max()), b_lo + int(o.min())
    if hi > INT64_MAX or lo < INT64_MIN:
        raise ValueError(f"{source}: {what} {b_hi if hi > INT64_MAX else b_lo} ns plus the point offsets passes "
                         f"the int64 nanosecond range (2**63 ns, year 2262); a damaged timestamp?")
    return np.asarray(base, dtype=np.int64) + o.astype(np.int64)


def seconds_since(time_ns, origin: int, *, source) -> np.ndarray:
    """``(time_ns - origin) * 1e-9``, refused where the difference would wrap int64 (times more
    than 292 years apart: a damaged timestamp)."""
    t = np.asarray(time_ns, dtype=np.int64)
    if t.size and (int(t.max()) - int(origin) > INT64_MAX or int(t.min()) - int(origin) < INT64_MIN):
        raise ValueError(f"{source}: point times from {int(t.min())} to {int(t.max())} ns lie more than 2**63 ns "
                         f"(292 years) from the time origin {int(origin)}; a damaged timestamp?")
    return (t - np.int64(origin)) * 1e-9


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
    for a in axes:
        v = np.asarray(fields[a])
        if v.shape != (n,) or v.dtype.kind not in "biuf":
            raise ValueError(f"{source}: field {a} must be numbers, one a point; got {v.dtype} {v.shape}")
    points = np.empty((n, 3), np.float64)
    for i, a in enumerate(axes):
        points[:, i] = fields[a]
    # Other columns of another length or kind are not per-point data: kept aside, not used.
    odd = {k: np.asarray(v) for k, v in fields.items() if k not in axes and
           (np.asarray(v).shape != (n,) or np.asarray(v).dtype.kind not in "biuf")}
    fields = {k: v for k, v in fields.items() if k not in odd}
    names = list(fields)
    used = set(axes)
    meta = {"format": fmt, **(metadata or {})}
    tname = time_field if time_field is not None else _pick(names, TIME_NAMES)
    if time_field is not None and time_field not in fields:
        if time_field in odd:
            raise ValueError(f"{source}: time field {time_field!r} is not numbers, one a point "
                             f"({odd[time_field].dtype} {odd[time_field].shape})")
        raise ValueError(f"{source}: no time field {time_field!r} (fields: {', '.join(names)})")
    ns_name = _pick(names, ("time_ns",))
    time_ns = None
    if ns_name is not None:
        time_ns = integer_ns(fields[ns_name], source=source, what=f"field {ns_name}")
        used.add(ns_name)
    if tname is not None:
        col = np.asarray(fields[tname])
        unit = time_unit or ("s" if np.issubdtype(col.dtype, np.floating) else "ns")
        if unit not in TIME_UNITS:
            raise ValueError(f"time_unit must be one of {', '.join(TIME_UNITS)}, got {unit!r}")
        if col.dtype.kind not in "iuf":
            raise ValueError(f"{source}: time field {tname} is not numeric ({col.dtype})")
        times = col.astype(np.float64) * TIME_UNITS[unit]
        if unit == "ns" and np.issubdtype(col.dtype, np.integer) and time_ns is None:
            time_ns = integer_ns(col, source=source, what=f"time field {tname}")
            origin = int(time_ns.min()) if n else 0
            times = seconds_since(time_ns, origin, source=source)
            meta["time_origin_ns"] = origin
        meta["time_source"] = f"field {tname} ({unit})"
        used.add(tname)
    elif time_ns is not None:
        origin = int(time_ns.min()) if n else 0
        times = seconds_since(time_ns, origin, source=source)
        meta["time_origin_ns"] = origin
        meta["time_source"] = f"field {ns_name} (ns)"
    else:
        if require_time:
            raise ValueError(f"{source}: no time field (looked for {', '.join(TIME_NAMES)}; fields: {', '.join(names)})")
        times = np.zeros(n)
        meta["time_source"] = None
    if times.size and not np.isfinite(times).all():
        raise ValueError(f"{source}: time field {tname or ns_name} holds NaN or inf")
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
    rest.update(odd)
    if rest:
        meta.setdefault("fields", {}).update(rest)
    return PointRecording(points, times, time_ns=time_ns, metadata=meta, **opt)
