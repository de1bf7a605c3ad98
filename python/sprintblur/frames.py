"""Cutting a timestamped point stream into fixed-duration frames (50 ms in the paper)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ._validation import as_points, as_times


@dataclass(frozen=True)
class Frame:
    """One frame: the points with t_start <= t < t_end, in stream order."""

    index: int
    t_start: float
    t_end: float
    points: np.ndarray          # (N, 3), the input's float dtype
    times: np.ndarray           # (N,) seconds
    source_indices: np.ndarray  # (N,) positions of these points in the input stream

    @property
    def t_ref(self) -> float:
        """The frame's reference time: its middle."""
        return 0.5 * (self.t_start + self.t_end)

    def __len__(self) -> int:
        return int(self.points.shape[0])


def split_frames(points, times, frame_duration: float = 0.05, t0: Optional[float] = None,
                 n_frames: Optional[int] = None) -> list[Frame]:
    """Split a stream into consecutive frames of ``frame_duration`` seconds starting at ``t0``.

    ``t0`` defaults to the first timestamp; frames run to the last point unless ``n_frames``
    is given. Frames without points are kept (as empty frames) so frame k always starts at
    ``t0 + k * frame_duration``. A point exactly on a boundary belongs to the later frame.
    """
    data, dtype = as_points(points)
    t = as_times(times, data.shape[0])
    if not (np.isfinite(frame_duration) and frame_duration > 0):
        raise ValueError(f"frame_duration must be a finite number > 0, got {frame_duration!r}")
    if data.shape[0] == 0 and n_frames is None:
        return []
    start = float(t[0]) if t0 is None else float(t0)
    if not np.isfinite(start):
        raise ValueError(f"t0 must be finite, got {t0!r}")
    if n_frames is None:
        n_frames = int(np.floor((t[-1] - start) / frame_duration)) + 1
    if n_frames < 0:
        raise ValueError(f"n_frames must be >= 0, got {n_frames}")
    edges = start + frame_duration * np.arange(n_frames + 1)
    cuts = np.searchsorted(t, edges, side="left")
    src = data if dtype == data.dtype else data.astype(dtype)
    frames = []
    for k in range(n_frames):
        lo, hi = int(cuts[k]), int(cuts[k + 1])
        idx = np.arange(lo, hi)
        frames.append(Frame(k, float(edges[k]), float(edges[k + 1]), src[lo:hi], t[lo:hi], idx))
    return frames
