"""Forward motion from a measured sprint: a trace of time and distance (or time and velocity, as a
radar gives it) read from CSV, for the simulated body's reference point to follow instead of the
mono-exponential model.

The trace's own clock is kept apart from the simulator's: sprint time 0 is the trace's onset,
the first sample more than ``ONSET_M`` past where it starts; distance is counted from there. The
distance samples are averaged over ``SMOOTH_S`` (a trace stored to the millimetre at 1 kHz steps
in 1 mm jumps), made non-decreasing (the body does not run backwards) and interpolated by a
monotone cubic, whose derivative is the velocity: within-step speed changes the distance curve
holds are kept. A velocity trace is integrated first. Past the trace's end the body goes on at its
last speed.
"""
from __future__ import annotations

import hashlib
import os

import numpy as np

ONSET_M = 0.01
SMOOTH_S = 0.02
MAX_ROWS = 2_000_000
MAX_SPEED = 15.0      # m/s: beyond any sprinter
MAX_DISTANCE = 400.0  # m


class ForwardTrace:
    """Distance and velocity of a measured sprint at any sprint time (s, 0 at its onset)."""

    def __init__(self, t, distance, source: str = ""):
        t = np.asarray(t, dtype=np.float64)
        d = np.asarray(distance, dtype=np.float64)
        from scipy.interpolate import PchipInterpolator

        self.source = source
        self.t, self.d = t, d
        self._f = PchipInterpolator(t, d, extrapolate=False)
        self._v = self._f.derivative()
        self.end_t, self.end_d = float(t[-1]), float(d[-1])
        self.end_v = float(max(self._v(t[-1]), 0.0))
        self.top_speed = float(np.max(self._v(np.linspace(0.0, t[-1], 2000))))

    def distance(self, t):
        t = np.asarray(t, dtype=np.float64)
        inside = np.clip(t, 0.0, self.end_t)
        out = self._f(inside)
        return np.where(t > self.end_t, self.end_d + self.end_v * (t - self.end_t), out)

    def velocity(self, t):
        t = np.asarray(t, dtype=np.float64)
        v = np.maximum(self._v(np.clip(t, 0.0, self.end_t)), 0.0)
        return np.where(t > self.end_t, self.end_v, np.where(t <= 0.0, 0.0, v))

    @classmethod
    def from_csv(cls, path) -> "ForwardTrace":
        t, d, kind = read_trace(path)
        try:
            return cls(*_prepared(t, d, kind), source=os.fspath(path))
        except ValueError as e:
            raise ValueError(f"{os.fspath(path)}: {e}") from None


def trace_digest(path) -> str:
    """A file's content hash (the simulation's cache key holds it, not the path)."""
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def read_trace(path):
    """(time, distance or velocity, "distance" | "velocity") of a sprint-trace CSV whose header
    names a ``time`` column and a ``distance`` or ``velocity`` one; a ValueError naming the file
    for anything else."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8-sig") as f:
            header = f.readline().strip().lower().split(",")
            rows = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the sprint trace ({e})") from None
    names = [h.strip() for h in header]
    if "time" not in names or not ({"distance", "velocity"} & set(names)):
        raise ValueError(f"{path}: a sprint trace needs a 'time' column and a 'distance' or 'velocity' one "
                         f"(the header names {', '.join(names)})")
    kind = "distance" if "distance" in names else "velocity"
    ti, vi = names.index("time"), names.index(kind)
    rows = [r for r in rows if r.strip()]
    if not 20 <= len(rows) <= MAX_ROWS:
        raise ValueError(f"{path}: {len(rows)} samples (a trace needs 20 to {MAX_ROWS})")
    try:
        cells = [r.split(",") for r in rows]
        t = np.array([float(c[ti]) for c in cells])
        y = np.array([float(c[vi]) for c in cells])
    except (ValueError, IndexError):
        raise ValueError(f"{path}: a row without a number in the '{names[ti]}' or '{kind}' column") from None
    if not (np.isfinite(t).all() and np.isfinite(y).all()):
        raise ValueError(f"{path}: NaN or inf in the trace")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"{path}: time must increase: row {i + 2} has {t[i + 1]!r} after {t[i]!r}")
    if t[-1] - t[0] > 60.0:
        raise ValueError(f"{path}: the trace lasts {t[-1] - t[0]:.1f} s (a sprint, 60 s at most)")
    if kind == "velocity" and (y.max() > MAX_SPEED or y.min() < -1.0):
        raise ValueError(f"{path}: velocity from {y.min():.2f} to {y.max():.2f} m/s (a sprinter: 0 to {MAX_SPEED:g})")
    if kind == "distance" and np.ptp(y) > MAX_DISTANCE:
        raise ValueError(f"{path}: the trace covers {np.ptp(y):.1f} m (a sprint, {MAX_DISTANCE:g} m at most)")
    return t, y, kind


def _prepared(t, y, kind):
    """(sprint time from the onset, distance from there) of a trace's samples."""
    if kind == "velocity":
        v = np.maximum(y, 0.0)
        d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    else:
        d = y - y[0]
    step = float(np.median(np.diff(t)))
    n = int(round(SMOOTH_S / step))
    if n >= 3:
        k = np.ones(n) / n
        pad = np.r_[np.full(n, d[0]), d, np.full(n, d[-1])]
        d = np.convolve(pad, k, mode="same")[n:-n]
    d = np.maximum.accumulate(d)
    moved = np.flatnonzero(d > d[0] + ONSET_M)
    if moved.size == 0 or d[-1] - d[0] < 2.0:
        raise ValueError(f"the trace covers {d[-1] - d[0]:.2f} m: no sprint in it")
    i = max(int(moved[0]) - 1, 0)
    t0, d0 = t[i], d[i]
    keep = slice(i, None)
    speed = np.diff(d[keep]) / np.diff(t[keep])
    if speed.max() > MAX_SPEED:
        raise ValueError(f"the trace moves at up to {speed.max():.1f} m/s (a sprinter: {MAX_SPEED:g} at most)")
    return t[keep] - t0, d[keep] - d0
