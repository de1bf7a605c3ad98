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


# Empty frames cost a few hundred bytes each; a stray timestamp days away must not allocate millions.
MAX_FRAMES = 100_000   # 83 minutes of 50 ms frames


def _span_error(t: np.ndarray, start: float, frame_duration: float, n_frames: int, max_frames: int) -> str:
    msg = (f"the times span {t[-1] - start:.6g} s, {n_frames} frames of {frame_duration:g} s, more than "
           f"max_frames = {max_frames}")
    if t.size > 1:
        gaps = np.diff(t)
        i = int(np.argmax(gaps))
        if gaps[i] > 0.5 * (t[-1] - t[0]):
            msg += (f"; almost all of it is one gap of {gaps[i]:.6g} s after point {i} (t = {t[i]:.6g} s): "
                    f"a stray or corrupt timestamp?")
    msg += ("; times in milliseconds, microseconds or nanoseconds given as seconds? "
            "Pass keep_empty=False to skip empty frames, or raise max_frames")
    return msg


def split_frames(points, times, frame_duration: float = 0.05, t0: Optional[float] = None,
                 n_frames: Optional[int] = None, *, keep_empty: bool = True,
                 max_frames: int = MAX_FRAMES) -> list[Frame]:
    """Split a stream into consecutive frames of ``frame_duration`` seconds starting at ``t0``.

    ``t0`` defaults to the first timestamp; frames run to the last point unless ``n_frames``
    is given. Frames without points are kept (as empty frames) so frame k always starts at
    ``t0 + k * frame_duration``; more than ``max_frames`` of them is refused (a time span that
    long is almost always a unit or timestamp error). With ``keep_empty=False`` only frames
    holding points are returned (their ``index`` still says where they lie), so gaps in time
    cost nothing. A point exactly on a boundary belongs to the later frame.
    """
    data, dtype = as_points(points)
    t = as_times(times, data.shape[0])
    return split_checked(data if dtype == data.dtype else data.astype(dtype), t, frame_duration, t0, n_frames,
                         keep_empty=keep_empty, max_frames=max_frames)


def split_checked(src: np.ndarray, t: np.ndarray, frame_duration: float = 0.05, t0: Optional[float] = None,
                  n_frames: Optional[int] = None, *, keep_empty: bool = True,
                  max_frames: int = MAX_FRAMES) -> list[Frame]:
    """``split_frames`` on points and times already checked (``as_points`` / ``as_times``)."""
    if not (isinstance(frame_duration, (int, float, np.floating, np.integer)) and not isinstance(frame_duration, bool)
            and np.isfinite(frame_duration) and frame_duration > 0):
        raise ValueError(f"frame_duration must be a finite number > 0, got {frame_duration!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
        raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer))):
        raise ValueError(f"n_frames must be an integer >= 0, got {n_frames!r}")
    if src.shape[0] == 0 and n_frames is None:
        return []
    start = float(t[0]) if t0 is None else float(t0)
    if not np.isfinite(start):
        raise ValueError(f"t0 must be finite, got {t0!r}")
    if n_frames is None:
        if start > t[-1]:
            raise ValueError(f"t0 = {start!r} s is after the last time ({float(t[-1])!r} s): no point falls in a frame")
        n_frames = int(np.floor((t[-1] - start) / frame_duration)) + 1
    if n_frames < 0:
        raise ValueError(f"n_frames must be >= 0, got {n_frames}")
    if not keep_empty:
        return _occupied_frames(src, t, start, frame_duration, int(n_frames))
    if n_frames > max_frames:
        raise ValueError(_span_error(t, start, frame_duration, n_frames, max_frames))
    edges = start + frame_duration * np.arange(n_frames + 1)
    cuts = np.searchsorted(t, edges, side="left")
    frames = []
    for k in range(n_frames):
        lo, hi = int(cuts[k]), int(cuts[k + 1])
        idx = np.arange(lo, hi)
        frames.append(Frame(k, float(edges[k]), float(edges[k + 1]), src[lo:hi], t[lo:hi], idx))
    return frames


def frame_numbers(t: np.ndarray, start: float, frame_duration: float) -> np.ndarray:
    """The frame each time falls in (int64), frames starting at ``start``."""
    k = np.floor((t - start) / frame_duration).astype(np.int64)
    # floor() and the edges computed as start + k * d can disagree by one ulp at a boundary:
    # place each point by the same edges the kept-empty path uses.
    k -= (t < start + frame_duration * k)
    k += (t >= start + frame_duration * (k + 1))
    return k


def _occupied_frames(src, t, start, frame_duration, n_frames) -> list[Frame]:
    """The frames that hold points, without visiting the empty ones between them."""
    lo_all = int(np.searchsorted(t, start, side="left"))
    k = frame_numbers(t[lo_all:], start, frame_duration)
    k = k[k < n_frames]
    ids, first = np.unique(k, return_index=True)
    bounds = np.append(first, k.size) + lo_all
    frames = []
    for j, kk in enumerate(ids):
        lo, hi = int(bounds[j]), int(bounds[j + 1])
        e0, e1 = start + frame_duration * kk, start + frame_duration * (kk + 1)
        frames.append(Frame(int(kk), float(e0), float(e1), src[lo:hi], t[lo:hi], np.arange(lo, hi)))
    return frames


class TimeSummary:
    """What a stream's times say, gathered piece by piece without keeping them: the first and last
    time, how many, whether they ever go back, and the largest step forward (for a note on a
    pause of the sensor)."""

    def __init__(self, long_gap: float = 1.0):
        self.long_gap = long_gap
        self.count = 0
        self.first = self.last = None
        self.monotonic = True
        self.largest_gap = 0.0
        self.largest_gap_after = 0.0   # s from the first time to the point before that gap
        self.long_gaps = 0             # steps over long_gap

    def add(self, t: np.ndarray) -> bool:
        """Takes the next piece's times; False once they have gone back anywhere."""
        if t.size == 0:
            return self.monotonic
        steps = np.diff(t)
        if self.last is not None:
            steps = np.r_[t[0] - self.last, steps]
            before = np.r_[self.last, t[:-1]]
        else:
            self.first = float(t[0])
            before = t[:-1]
        if steps.size and steps.min() < 0:
            self.monotonic = False
        if steps.size and self.monotonic:
            i = int(np.argmax(steps))
            if steps[i] > self.largest_gap:
                self.largest_gap = float(steps[i])
                self.largest_gap_after = float(before[i] - self.first)
            self.long_gaps += int(np.count_nonzero(steps > self.long_gap))
        self.count += int(t.size)
        self.last = float(t[-1])
        return self.monotonic

    @property
    def span(self) -> float:
        return 0.0 if self.first is None else self.last - self.first
