"""From the runner's points and their times to the skeleton over the whole recording."""
from __future__ import annotations

import numpy as np

from ..deskew import fit_body_track
from .fit import FitSettings, fit
from .heading import heading_of
from .initial import estimate_stature, initial_values
from .._validation import TIME_LIMIT
from ..runner_points import runner_points
from .joints import JOINT_NAMES, Skeleton, angles_of, confidence_of, joints_of
from .model import FUNCTIONS, SIZE_NAMES, Shape
from .splines import Knots

FRAME_S = 0.05
MIN_POINTS = 200


def frame_split(times, frame_s: float = FRAME_S):
    """(frame index of each point, reference times (F,)): frames of frame_s from the first point."""
    t = np.asarray(times, dtype=np.float64)
    k = np.floor((t - t.min()) / frame_s).astype(np.int64)
    n = int(k.max()) + 1
    return k, t.min() + frame_s * (np.arange(n) + 0.5)


def body_track(points, times, frame, t_ref):
    """The whole body's track (deskew's) from the frames' centroids and point times."""
    idx = [np.flatnonzero(frame == k) for k in range(len(t_ref))]
    cen = np.array([points[i].mean(axis=0) if len(i) else np.full(3, np.nan) for i in idx])
    return fit_body_track(cen, [times[i] for i in idx], "sprint", 3, 2), idx


def compensated_frames(points, times, frame, t_ref):
    """Each frame's points with the whole body's motion taken out (all at the frame's time), and
    the body track."""
    track, idx = body_track(points, times, frame, t_ref)
    out = []
    for k, i in enumerate(idx):
        if len(i):
            out.append(points[i] + track.position(k, [t_ref[k]])[0] - track.position(k, times[i]))
        else:
            out.append(np.zeros((0, 3)))
    return out, track


def initial_coefficients(knots: Knots, vals, t_ref, track, frames):
    """Spline coefficients from the frames' coarse poses: the angles smoothed through the frames,
    the pelvis following the body track (sampled finely: it moves 0.5 m a frame) plus the
    frames' offsets from it."""
    coef = np.zeros((knots.count, len(FUNCTIONS)))
    coef[:, 3:] = knots.fit(t_ref, vals[:, 3:], smooth=1e-2)
    body = np.array([track.position(k, [t_ref[k]])[0] for k in range(len(t_ref))])
    offset = vals[:, :3] - body
    ts = np.arange(knots.start, knots.end + 1e-9, 0.005)
    k_of = np.clip(np.searchsorted(t_ref, ts) - 1, 0, len(t_ref) - 1)
    dense = np.array([track.position(k, [s])[0] for k, s in zip(k_of, ts)])
    dense += np.stack([np.interp(ts, t_ref, offset[:, j]) for j in range(3)], axis=1)
    coef[:, :3] = knots.fit(ts, dense, smooth=1e-4)
    return coef


def thinned(frame, n_frames: int, per_frame: int) -> np.ndarray:
    """Indices of at most ``per_frame`` points of each frame, spread evenly over the frame's
    points (a near frame holds thousands; a few hundred pin its pose as well)."""
    order = np.argsort(frame, kind="stable")
    count = np.bincount(frame, minlength=n_frames)
    start = np.concatenate([[0], np.cumsum(count)])
    keep = []
    for k in range(n_frames):
        c = count[k]
        take = np.arange(c) if c <= per_frame else np.linspace(0, c - 1, per_frame).astype(np.int64)
        keep.append(order[start[k] + take])
    return np.sort(np.concatenate(keep)) if keep else np.zeros(0, np.int64)


def fit_skeleton(points, times, stature=None, settings: FitSettings = FitSettings(), frame=None, t_ref=None):
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if frame is None:
        frame, t_ref = frame_split(t)
    heading = heading_of(body_track(p, t, frame, t_ref)[0], t_ref, float(t.min()), float(t.max()))
    p = heading.straighten(p, t)
    frames, track = compensated_frames(p, t, frame, t_ref)
    h = float(stature) if stature is not None else estimate_stature(frames)
    shape = Shape.from_stature(h)
    vals = initial_values(frames, shape)
    knots = Knots.covering(float(t.min()), float(t.max()), settings.knot_spacing)
    coef = initial_coefficients(knots, vals, t_ref, track, frames)
    use = thinned(frame, len(t_ref), settings.points_per_frame)
    result = fit(p[use], t[use], knots, coef, shape, settings)
    result.heading = heading
    return result, t_ref, vals, coef, frame[use]


def _check(points, times):
    p = np.asarray(points)
    t = np.asarray(times)
    if p.ndim != 2 or p.shape[1:] != (3,):
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if t.shape != (p.shape[0],):
        raise ValueError(f"need one time per point: {p.shape[0]} points, times of shape {t.shape}")
    for name, a in (("points", p), ("times", t)):
        if a.dtype == bool or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"{name} must be numeric, got dtype {a.dtype}")
    p, t = p.astype(np.float64), t.astype(np.float64)
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        raise ValueError("points and times must be finite (NaN or inf found)")
    if np.abs(p).max(initial=0.0) > 1e5 or np.abs(t).max(initial=0.0) > TIME_LIMIT:
        raise ValueError("points beyond 100 km or times beyond the time limit: not a recording of a run")
    if len(p) < MIN_POINTS:
        raise ValueError(f"the skeleton needs at least {MIN_POINTS} runner points, got {len(p)}")
    span = float(t.max() - t.min())
    if span < 3 * FRAME_S:
        raise ValueError(f"the runner's points span {span:.3f} s; the skeleton needs at least {3 * FRAME_S:g} s")
    return p, t


def track_skeleton(source, times=None, *, stature=None, settings: FitSettings | None = None, mounting=None,
                   track_axes: bool = False, extract=None, lane_box=None) -> Skeleton:
    """The runner's skeleton over the recording, each point compared with the body posed at the
    point's own time.

    ``source`` is what ``analyze_sprint`` takes: a recording path, a ``PointRecording``, a
    simulated ``Recording``, or the runner's points (N, 3, track axes) with ``times`` (s).
    ``stature`` (m) fixes the sizes' scale; without it the stature is estimated from the
    points (and refined, with the segment lengths, by the fit).
    """
    if stature is not None and not (isinstance(stature, (int, float)) and not isinstance(stature, bool)
                                    and 1.0 <= float(stature) <= 2.3):
        raise ValueError(f"stature must be a number of metres within 1.0..2.3, got {stature!r}")
    if extract is None:
        extract = times is None
    if times is not None:
        source, times = _check(source, times)
    p, t, _ = runner_points(source, times, mounting, track_axes, extract, lane_box)
    p, t = _check(p, t)
    fitted, t_ref, _, _, sample_frame = fit_skeleton(p, t, stature, settings or FitSettings())
    positions = joints_of(fitted, t_ref)
    return Skeleton(JOINT_NAMES, t_ref, positions, confidence_of(fitted, sample_frame, len(t_ref)),
                    angles_of(fitted, t_ref), fitted.shape.stature, stature is not None,
                    {n: float(getattr(fitted.shape, n)) for n in SIZE_NAMES}, fitted)
