"""Per-point-time motion compensation of the runner ("deskew").

Every return carries the time it was measured at; the blur of a frame is the runner's motion
between those times and the frame's reference time. Each point is moved to the reference time
in two steps:

1. *Whole body*: a smooth 3-D track C(t) of the body centroid, with acceleration, is fitted to
   the per-frame centroids stamped at the mean time of their points. Along x it is the sprint
   model x0 + v_max (t' - tau (1 - exp(-t'/tau))) plus a local polynomial of what the model
   leaves (a curve, a drift); y and z are local polynomials. Frame k's track is the polynomial
   fitted over frames k - W .. k + W, so a point at time t_i moves by C_k(t_ref) - C_k(t_i).
2. *Limbs*: what still moves relative to the body (legs, arms) is matched in the neighbouring
   compensated frames by a local mean-shift in the C++ core (``_core.residual_velocities``),
   and each point moves by u_i (t_ref - t_i) with its residual velocity u_i. The match is
   time-aware (a neighbourhood's mean stands at the mean time of its points) and made once per
   cell of ``flow_cell`` metres, each point taking the count-weighted velocity of the 3 x 3 x 3
   cells around its own (``flow_cell=0``: one match per point, no pooling).

Only step 1 runs with ``limbs=False``. Both steps are exact for a rigid body on a sprint-model
track, and for any track that a degree-``degree`` polynomial follows within the window.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from . import _core
from ._validation import TIME_LIMIT
from .sprint_model import distance as sprint_distance, fit_bounded

TRACK_FORMS = ("sprint", "local")
MIN_SPRINT_SPEED = 0.5   # m/s: a slower mean advance along x is not fitted with the sprint model


@dataclass(frozen=True)
class BodyTrack:
    """The whole body's track: C_k(t) = sprint(t) e_x + sum_d coef[k, d] ((t - stamp[k]) / scale[k])^d."""

    stamp: np.ndarray           # (F,) mean time of each frame's points (of the nearest non-empty frame)
    scale: np.ndarray           # (F,) time scale of each local fit (its window's half-width)
    coef: np.ndarray            # (F, degree + 1, 3) local polynomial per frame
    sprint: Optional[dict]      # x0, v_max, tau, t_start of the sprint model along x, or None

    def _sprint_x(self, t):
        if self.sprint is None:
            return np.zeros_like(t)
        p = self.sprint
        return p["x0"] + sprint_distance(t, p["v_max"], p["tau"], p["t_start"])

    def position(self, k: int, times) -> np.ndarray:
        """(n, 3) body position at ``times`` by frame k's local track."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        dt = (t - self.stamp[k]) / self.scale[k]
        powers = dt[:, None] ** np.arange(self.coef.shape[1])[None, :]
        out = powers @ self.coef[k]
        out[:, 0] += self._sprint_x(t)
        return out


class _Times:
    """The frames' point times concatenated once, for per-frame means of a function of time."""

    def __init__(self, times):
        self.all = np.concatenate([np.asarray(t, dtype=np.float64) for t in times]) if len(times) else np.zeros(0)
        self.count = np.array([len(t) for t in times])
        self.start = np.concatenate([[0], np.cumsum(self.count)[:-1]]).astype(np.int64)

    def mean_of(self, values):
        return np.add.reduceat(values, self.start) / self.count


def _frame_mean(fn, times):
    """Per frame, the mean of fn over that frame's point times: what its centroid follows."""
    tt = times if isinstance(times, _Times) else _Times(times)
    return tt.mean_of(fn(tt.all))


def _fit_sprint_x(stamp, x, times):
    """x0 + sprint_distance fitted to the frames' centroids x; None when it does not fit."""
    span = float(stamp.max() - stamp.min())
    if stamp.size < 5 or span <= 0:
        return None
    times = _Times(times)
    # A body that does not run (standing, frozen, or pacing on the spot) has no sprint to fit:
    # the model degenerates (v_max -> 0, any start time) and the fit would wander for thousands
    # of evaluations before being rejected; the local fits follow such a track exactly.
    if abs(float(np.polyfit(stamp, x, 1)[0])) < MIN_SPRINT_SPEED:
        return None
    tail = max(3, stamp.size // 4)
    slope = np.polyfit(stamp[-tail:], x[-tail:], 1)[0]
    top = max(abs(slope), 0.1)
    lower = [-np.inf, 0.0, 0.05, float(stamp.min()) - max(span, 1.0)]
    upper = [np.inf, 4.0 * top + 1.0, 20.0, float(stamp.max())]
    p0 = np.clip([float(x[0]), top, 1.2, float(stamp.min()) - 0.05], np.add(lower, 1e-9), np.subtract(upper, 1e-9))
    try:
        # First on the frames' mean times (cheap), then on the exact frame means of the model.
        p = fit_bounded(lambda p: p[0] + sprint_distance(stamp, *p[1:]) - x, p0, lower, upper, max_nfev=20000).x
        p = fit_bounded(lambda p: p[0] + _frame_mean(lambda t: sprint_distance(t, *p[1:]), times) - x,
                        np.clip(p, np.add(lower, 1e-12), np.subtract(upper, 1e-12)), lower, upper, max_nfev=2000,
                        tol=1e-14).x
    except ValueError:
        return None
    # tau at its lower bound: no acceleration to speak of, and a local fit follows that exactly.
    if not np.all(np.isfinite(p)) or p[1] <= 0 or p[2] <= lower[2] * (1 + 1e-6):
        return None
    return {"x0": float(p[0]), "v_max": float(p[1]), "tau": float(p[2]), "t_start": float(p[3])}


def fit_body_track(centroids, times, form: str = "sprint", window: int = 3, degree: int = 2) -> BodyTrack:
    """The whole body's track from per-frame centroids (F, 3) and each frame's point times.

    A frame's centroid is the mean of the body's positions at its points' times, so the fits
    compare it with the mean of the model over those times (the time moments of the frame),
    not with the model at the mean time: exact under acceleration too."""
    c = np.asarray(centroids, dtype=np.float64)
    times = [np.asarray(t, dtype=np.float64) for t in times]
    if c.ndim != 2 or c.shape[1] != 3 or len(times) != c.shape[0]:
        raise ValueError(f"need (F, 3) centroids and F arrays of times, got {c.shape} and {len(times)}")
    if form not in TRACK_FORMS:
        raise ValueError(f"track form must be one of {TRACK_FORMS}, got {form!r}")
    ok = np.isfinite(c).all(axis=1) & np.array([t.size > 0 for t in times], dtype=bool)
    if ok.sum() < 2:
        raise ValueError("the body track needs at least two frames with points")
    s = np.array([t.mean() if t.size else np.nan for t in times])
    good = np.flatnonzero(ok)
    sprint = _fit_sprint_x(s[good], c[good, 0], [times[j] for j in good]) if form == "sprint" else None
    resid = c.copy()
    if sprint is not None:
        p = sprint
        resid[good, 0] -= p["x0"] + _frame_mean(lambda t: sprint_distance(t, p["v_max"], p["tau"], p["t_start"]),
                                                [times[j] for j in good])
    f = c.shape[0]
    coef = np.zeros((f, degree + 1, 3))
    stamp = s.copy()
    scale = np.ones(f)
    for k in range(f):
        # The nearest frames with points: W on each side where the run allows, more at its ends.
        centre = k if ok[k] else good[np.argmin(np.abs(good - k))]
        pos = int(np.searchsorted(good, centre))
        lo, hi = pos - window, pos + window + 1
        if lo < 0:
            lo, hi = 0, min(good.size, hi - lo)
        if hi > good.size:
            lo, hi = max(0, lo - (hi - good.size)), good.size
        idx = good[lo:hi]
        stamp[k] = s[centre]
        d = min(degree, idx.size - 1)
        # Times scaled to about +-1 keep the least-squares system well conditioned.
        scale[k] = max(float(np.abs(s[idx] - stamp[k]).max()), 1e-9)
        a = np.array([np.mean(((times[j] - stamp[k]) / scale[k])[:, None] ** np.arange(d + 1), axis=0) for j in idx])
        sol, *_ = np.linalg.lstsq(a, resid[idx], rcond=None)
        coef[k, : d + 1] = sol
    return BodyTrack(stamp, scale, coef, sprint)


def _check_times(times, n: int, name: str) -> np.ndarray:
    t = np.asarray(times)
    if t.dtype == bool or not (np.issubdtype(t.dtype, np.floating) or np.issubdtype(t.dtype, np.integer)):
        raise ValueError(f"{name} must be numeric seconds, got dtype {t.dtype}")
    t = t.astype(np.float64).reshape(-1) if t.ndim == 1 else t
    if t.ndim != 1 or t.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n},) to match the points, got {np.shape(times)}")
    if t.size and not (np.isfinite(t).all() and np.abs(t).max() <= TIME_LIMIT):
        raise ValueError(f"{name} contains NaN, inf or values beyond +-{TIME_LIMIT:g} s")
    return t


@dataclass
class DeskewResult:
    frames: list                # compensated (N_i, 3) float64 arrays
    track: BodyTrack
    body: np.ndarray            # (F, 3) body position at each frame's reference time
    residual: list              # per frame (N_i, 3) residual (limb) velocity, m/s (zeros without limbs)


def deskew_frames(frames: Sequence, times: Sequence, t_ref, *, form: str = "sprint", window: int = 3,
                  degree: int = 2, limbs: bool = True, flow_radius: float = 0.15, flow_iterations: int = 1,
                  flow_neighbours: int = 1, flow_cell: float = 0.075, threads: int = 0) -> DeskewResult:
    """Move every point of every frame to its frame's reference time (see the module's doc).

    frames: (N_i, 3) arrays; times: (N_i,) per-point seconds, any order; t_ref: (F,) strictly
    increasing reference times.
    """
    pts = [np.ascontiguousarray(p, dtype=np.float64) for p in frames]
    if len(times) != len(pts):
        raise ValueError(f"need per-point times for every frame ({len(pts)}), got {len(times)}")
    tim = [_check_times(t, p.shape[0], f"times of frame {k}") for k, (p, t) in enumerate(zip(pts, times))]
    t_ref = np.asarray(t_ref, dtype=np.float64)
    if t_ref.shape != (len(pts),) or not np.isfinite(t_ref).all() or np.any(np.diff(t_ref) <= 0):
        raise ValueError("t_ref must hold one finite, strictly increasing reference time per frame")
    if not isinstance(window, int) or isinstance(window, bool) or window < 1:
        raise ValueError(f"window must be an integer >= 1, got {window!r}")
    if not isinstance(degree, int) or isinstance(degree, bool) or not 1 <= degree <= 4:
        raise ValueError(f"degree must be an integer 1..4, got {degree!r}")
    centroids = np.full((len(pts), 3), np.nan)
    for k, p in enumerate(pts):
        if p.shape[0]:
            centroids[k] = p.mean(axis=0)
    track = fit_body_track(centroids, tim, form, window, degree)
    body = np.array([track.position(k, [t_ref[k]])[0] for k in range(len(pts))])
    out = [p + (body[k] - track.position(k, t)) if p.shape[0] else p.copy()
           for k, (p, t) in enumerate(zip(pts, tim))]
    if limbs:
        residual = _core.residual_velocities(out, t_ref, body, flow_radius, flow_iterations, flow_neighbours,
                                             threads, times=tim, cell=flow_cell)
        out = [q + u * (t_ref[k] - t)[:, None] for k, (q, u, t) in enumerate(zip(out, residual, tim))]
    else:
        residual = [np.zeros_like(q) for q in out]
    return DeskewResult(out, track, body, residual)
