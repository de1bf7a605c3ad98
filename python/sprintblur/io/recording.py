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
        """Mask of real returns: Livox writes (0, 0, 0) where a beam got no echo."""
        return np.any(self.points != 0.0, axis=1)

    def frames(self, frame_duration: float = 0.05, **kwargs):
        """Cut into fixed-duration frames with ``sprintblur.frames.split_frames``.

        Points are put in time order first (multi-device files interleave); a frame's
        ``source_indices`` then index the time-sorted recording, ``self.sorted_by_time()``.
        """
        from ..frames import split_frames

        rec = self.sorted_by_time()
        return split_frames(rec.points, rec.times, frame_duration, **kwargs)
