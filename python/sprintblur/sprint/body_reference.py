"""The body reference: where the runner is, from the points of a stable torso height band.

Per 50 ms frame, the band is 50-65 % of the runner's height in that frame (the 99th
percentile of z): the pelvis and lower trunk, which move with the body and not with the
limbs, whatever the trunk lean. Every point of the band keeps its own time, so the samples
(t_i, x_i) carry no frame blur; the sprint model is fitted to them directly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BAND = (0.50, 0.65)          # fraction of the runner's height in the frame
MIN_BAND_POINTS = 5          # a frame with fewer band points gives no samples
FRAME_S = 0.05


@dataclass
class BodyReference:
    t: np.ndarray            # samples: own time of each band point (s)
    x: np.ndarray            # along the track (m)
    y: np.ndarray            # lateral (m)
    frame_t: np.ndarray      # per frame: middle time, runner height, band median y
    frame_height: np.ndarray
    frame_y: np.ndarray
    frames_used: int
    frames_total: int


def frame_index(times, frame_s: float = FRAME_S):
    t = np.asarray(times, dtype=float)
    t_first = float(t.min())
    return np.floor((t - t_first) / frame_s).astype(np.int64), t_first


def body_reference(points, times, frame_s: float = FRAME_S) -> BodyReference:
    p = np.asarray(points, dtype=float)
    t = np.asarray(times, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) != len(t):
        raise ValueError(f"points must be (N, 3) with one time each, got {p.shape} and {t.shape}")
    if len(p) == 0:
        raise ValueError("no runner points: nothing to analyse")
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        raise ValueError("points and times must be finite")
    k, t_first = frame_index(t, frame_s)
    n_frames = int(k.max()) + 1
    order = np.argsort(k, kind="stable")
    bounds = np.searchsorted(k[order], np.arange(n_frames + 1))
    keep = np.zeros(len(p), bool)
    f_t, f_h, f_y = (np.full(n_frames, np.nan) for _ in range(3))
    for f in range(n_frames):
        idx = order[bounds[f]:bounds[f + 1]]
        if len(idx) < 3 * MIN_BAND_POINTS:
            continue
        top = float(np.percentile(p[idx, 2], 99))
        if top < 0.8:
            continue   # too low for a standing or running person
        z = p[idx, 2]
        band = idx[(z > BAND[0] * top) & (z < BAND[1] * top)]
        if len(band) < MIN_BAND_POINTS:
            continue
        yc = float(np.median(p[band, 1]))
        band = band[np.abs(p[band, 1] - yc) < 0.35]   # the arms' swing stays outside
        if len(band) < MIN_BAND_POINTS:
            continue
        keep[band] = True
        f_t[f] = t_first + (f + 0.5) * frame_s
        f_h[f], f_y[f] = top, yc
    used = np.isfinite(f_t)
    if used.sum() < 3:
        raise ValueError(f"the runner's torso is seen in only {int(used.sum())} of {n_frames} frames: "
                         f"no runner found to analyse")
    return BodyReference(t=t[keep], x=p[keep, 0], y=p[keep, 1], frame_t=f_t[used], frame_height=f_h[used],
                         frame_y=f_y[used], frames_used=int(used.sum()), frames_total=n_frames)


def local_velocity(t, x, at, window: float = 0.3, min_samples: int = 10):
    """Velocity at times ``at`` from straight-line fits of the samples within +-window/2
    (a measurement that does not assume the sprint model); NaN where too few samples."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    order = np.argsort(t)
    t, x = t[order], x[order]
    out = np.full(len(at), np.nan)
    lo = np.searchsorted(t, np.asarray(at) - window / 2)
    hi = np.searchsorted(t, np.asarray(at) + window / 2)
    for i, (a, b) in enumerate(zip(lo, hi)):
        if b - a < min_samples:
            continue
        tt, xx = t[a:b], x[a:b]
        tc = tt - tt.mean()
        den = float(tc @ tc)
        if den <= 0:
            continue
        # Two passes: a line, then the same without the worst 10 % (arm and hand points).
        s = float(tc @ (xx - xx.mean())) / den
        r = np.abs(xx - xx.mean() - s * tc)
        m = r <= np.percentile(r, 90)
        tc2 = tt[m] - tt[m].mean()
        den2 = float(tc2 @ tc2)
        out[i] = float(tc2 @ (xx[m] - xx[m].mean())) / den2 if den2 > 0 else s
    return out
