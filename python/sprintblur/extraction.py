"""Finding the runner in a full scene (paper III-B: "extracting the target sprinter from the
surrounding environment").

1. A static background model: the scene is cut into time windows and voxelised; a voxel
   occupied in at least ``static_fraction`` of the windows is background (track, fences,
   stands). A runner passes through a voxel within a window or two.
2. An optional lane box crops what is left.
3. Each frame's foreground is split into Euclidean clusters (the C++ core's kd-tree).
4. The runner is followed from frame to frame: the clusters near the position predicted
   from its last two sightings (constant velocity) make up the runner; when it is lost, the
   largest person-sized group of clusters starts the track again.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _core
from ._validation import as_points, as_times
from .background import occupancy, shrunk_window
from .frames import Frame, TimeSummary, frame_numbers


@dataclass(frozen=True)
class ExtractionConfig:
    voxel_size: float = 0.15         # m, background voxels
    window: float = 0.5              # s, occupancy windows of the background model
    static_fraction: float = 0.5     # occupied in at least this share of windows -> background
    lane_box: Optional[tuple] = None  # ((x0, x1), (y0, y1), (z0, z1)) kept, track axes
    cluster_tolerance: float = 0.25  # m, points closer than this join one cluster
    min_cluster_points: int = 3
    gate: float = 1.0                # m, horizontal reach of the runner around its centroid
    min_height: float = 0.5          # m, vertical extent a person-sized group must have
    max_width: float = 1.6           # m, lateral extent a person-sized group may have
    min_points: int = 20             # fewer points in a frame: the runner is not seen there
    start_lane_half_width: float = 0.61   # m: a track (re)starts on the person in the sensor's lane

    def __post_init__(self):
        for name in ("voxel_size", "window", "cluster_tolerance", "gate", "min_height", "max_width",
                     "start_lane_half_width"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not 0 < self.static_fraction <= 1:
            raise ValueError(f"static_fraction must be in (0, 1], got {self.static_fraction!r}")
        if self.lane_box is not None:
            box = np.asarray(self.lane_box, dtype=float)
            if box.shape != (3, 2) or not (box[:, 0] < box[:, 1]).all():
                raise ValueError("lane_box must be ((x0, x1), (y0, y1), (z0, z1)) with x0 < x1 etc.")

    def in_lane(self, points) -> np.ndarray:
        """(N,) True for the points inside the lane box (every point where there is none)."""
        if self.lane_box is None:
            return np.ones(len(points), bool)
        box = np.asarray(self.lane_box, dtype=float)
        return ((points >= box[:, 0]) & (points <= box[:, 1])).all(axis=1)


@dataclass
class ExtractionResult:
    frame_indices: list               # per frame: the runner's indices into the input stream
    centroids: np.ndarray             # (F, 3), NaN where the runner was not seen
    # The frames holding points (their .index says where they lie), with the runner's points
    # only, in stream order.
    frames: list
    n_points: int                     # points in the stream
    times: TimeSummary                # what the stream's times say
    mask: Optional[np.ndarray] = None  # (N,) the runner's points, where the stream was one array

    @property
    def points_seen(self) -> int:
        return int(self.n_points)

    @property
    def runner_count(self) -> int:
        return int(sum(len(i) for i in self.frame_indices))

    def runner_points(self, points):
        return [np.asarray(points)[idx] for idx in self.frame_indices]


def extract_runner(points, times, config: Optional[ExtractionConfig] = None,
                   frame_duration: float = 0.05, t0: Optional[float] = None,
                   n_frames: Optional[int] = None) -> ExtractionResult:
    """The runner's points in every frame of a full-scene stream (track axes, seconds); frames
    start at ``t0`` (default: the first time) as ``frames.split_frames`` cuts them. The stream
    is one piece of ``extract_runner_pieces``; ``mask`` marks the runner's points in it."""
    data, _ = as_points(points)
    t = as_times(times, data.shape[0])
    found = extract_runner_pieces(lambda: iter([(data, t)]), config, frame_duration, t0, n_frames)
    found.mask = np.zeros(data.shape[0], bool)
    for idx in found.frame_indices:
        found.mask[idx] = True
    return found


class RunnerFollower:
    """The runner followed from frame to frame: clusters (``clusters``: the core's Euclidean
    clustering, or ``cell_clusters`` where a frame is dense), then ``follow_runner`` with the
    last two sightings. The file path and the live job share it."""

    def __init__(self, cfg: ExtractionConfig, clusters=None):
        self.cfg = cfg
        self.clusters = clusters or _core.euclidean_clusters
        self.history: list = []  # (time, centroid) of the last sightings

    def frame(self, pts: np.ndarray, t_ref: float):
        """(positions into ``pts`` of the runner, its centroid or None) for one frame's candidates."""
        cfg = self.cfg
        chosen = np.zeros(0, np.int64)
        if pts.shape[0] >= cfg.min_points:
            labels = self.clusters(pts, cfg.cluster_tolerance, cfg.min_cluster_points)
            chosen = follow_runner(pts, labels, self.history, t_ref, cfg)
        if chosen.size < cfg.min_points:
            return np.zeros(0, np.int64), None
        centroid = pts[chosen].mean(axis=0)
        self.history = (self.history + [(t_ref, centroid)])[-2:]
        return chosen, centroid


# Pieces kept between the two passes up to this many points (about 400 MB of float64 points and
# times, a minute of a Tele-15): a longer stream is read twice instead, so memory stays bounded.
KEEP_POINTS = 12_000_000


def extract_runner_pieces(pieces, config: Optional[ExtractionConfig] = None, frame_duration: float = 0.05,
                          t0: Optional[float] = None, n_frames: Optional[int] = None,
                          keep_points: int = KEEP_POINTS) -> ExtractionResult:
    """The extraction: the runner in every frame of a stream read piece by piece, with memory that
    does not grow with its length.

    ``pieces``: a callable giving a fresh iterator of ``(points, times)`` pieces of the stream
    (track axes, seconds, in stream order); called twice, once for the background model and once
    for the frames, unless the pieces read so far hold at most ``keep_points`` points (then they
    are kept and the stream is read once). A stream shorter than six background windows is
    counted again with windows of a sixth of its length (a passing runner would otherwise fill a
    large share of them).
    """
    cfg = config or ExtractionConfig()
    summary = TimeSummary()
    model = None
    kept: Optional[list] = []
    for piece in pieces():
        data, t = _checked_piece(piece, summary)
        if t.size == 0:
            continue
        if model is None:
            model = occupancy(cfg.voxel_size, cfg.window, float(t[0]))
        if kept is not None and summary.count <= keep_points:
            # Kept with each point's voxel id: the second pass needs no lookups.
            kept.append((data, t, model.add(data, t, return_ids=True)))
        else:
            kept = None
            model.add(data, t)
    if summary.count == 0:
        return ExtractionResult([], np.zeros((0, 3)), [], 0, summary)
    window = shrunk_window(cfg.window, summary.span)
    if window != cfg.window:
        model = occupancy(cfg.voxel_size, window, summary.first)
        if kept is not None:
            kept = [(d, t, model.add(d, t, return_ids=True)) for d, t, _ in kept]
        else:
            for piece in pieces():
                model.add(*_checked_piece(piece))
    start = summary.first if t0 is None else float(t0)
    if not np.isfinite(start):
        raise ValueError(f"t0 must be finite, got {t0!r}")
    if start > summary.last:
        raise ValueError(f"t0 = {start!r} s is after the last time ({summary.last!r} s): no point falls in a frame")
    limit = int(np.floor((summary.last - start) / frame_duration)) + 1 if n_frames is None else int(n_frames)
    follower = RunnerFollower(cfg)
    frames, frame_indices, centroids = [], [], []

    def close(k, parts):
        pts, ts, idx = (np.concatenate(column) if len(parts) > 1 else column[0] for column in zip(*parts))
        e0, e1 = start + frame_duration * k, start + frame_duration * (k + 1)
        chosen, centroid = follower.frame(pts, 0.5 * (float(e0) + float(e1)))
        in_order = np.sort(chosen)
        frames.append(Frame(int(k), float(e0), float(e1), pts[in_order], ts[in_order], idx[in_order]))
        frame_indices.append(idx[chosen])
        centroids.append(np.full(3, np.nan) if centroid is None else centroid)

    pending = None   # (frame number, candidate parts) of the last frame seen, perhaps not yet whole
    offset = 0
    for piece in (iter(kept) if kept is not None else pieces()):
        if kept is not None:
            data, t, ids = piece
            static = model.static_of_ids(ids, cfg.static_fraction)
        else:
            data, t = _checked_piece(piece)
            static = model.static_mask(data, cfg.static_fraction)
        n = t.size
        if n == 0:
            continue
        candidate = ~static
        if cfg.lane_box is not None:
            candidate &= cfg.in_lane(data)
        k = frame_numbers(t, start, frame_duration)   # as split_checked places them
        inside = np.flatnonzero((t >= start) & (k < limit))
        if inside.size:
            kin = k[inside]
            cuts = np.flatnonzero(kin[1:] != kin[:-1]) + 1
            for a, b in zip(np.r_[0, cuts].tolist(), np.r_[cuts, kin.size].tolist()):
                kk = int(kin[a])
                if pending is not None and pending[0] != kk:
                    close(*pending)
                    pending = None
                lo, hi = int(inside[a]), int(inside[b - 1]) + 1
                sel = lo + np.flatnonzero(candidate[lo:hi])
                if pending is None:
                    pending = (kk, [])
                pending[1].append((data[sel], t[sel], offset + sel))
        offset += n
    if pending is not None:
        close(*pending)
    cents = np.array(centroids).reshape(-1, 3)
    return ExtractionResult(frame_indices, cents, frames, summary.count, summary)


def _checked_piece(piece, summary: Optional[TimeSummary] = None) -> tuple:
    """A piece's points and times, checked; with ``summary``, its times taken in (times going
    back between two pieces are refused as within one)."""
    points, times = piece
    data, _ = as_points(points)
    first = 0 if summary is None else summary.count
    try:
        t = as_times(times, data.shape[0])
    except ValueError as e:
        raise ValueError(f"{e} (in the piece from point {first})" if first else str(e)) from None
    if summary is not None:
        if t.size and summary.last is not None and t[0] < summary.last:
            raise ValueError(f"times must be non-decreasing: times[{first}] = {float(t[0])!r} < "
                             f"times[{first - 1}] = {summary.last!r}")
        summary.add(t)
    return data, t


def _group_stats(points):
    lo, hi = points.min(axis=0), points.max(axis=0)
    return points.mean(axis=0), hi - lo


def follow_runner(pts, labels, history, t_now, cfg) -> np.ndarray:
    """Positions (into pts) of the runner in this frame, or an empty array.

    ``labels``: Euclidean cluster labels of ``pts``; ``history``: up to two (time, centroid)
    sightings, oldest first; ``cfg``: an ExtractionConfig. Batch and streaming extraction share it.
    """
    n_clusters = int(labels.max()) + 1 if labels.size else 0
    if n_clusters == 0:
        return np.zeros(0, np.int64)
    # Members of each cluster (ascending indices) from one stable sort; noise (-1) sorts first.
    order = np.argsort(labels, kind="stable")
    counts = np.bincount(labels[labels >= 0], minlength=n_clusters)
    ends = (labels.size - int(counts.sum())) + np.cumsum(counts)
    starts = ends - counts
    members = [order[a:b] for a, b in zip(starts.tolist(), ends.tolist())]
    cents = np.add.reduceat(pts[order[starts[0]:]], starts - starts[0], axis=0) / counts[:, None]

    def group_near(centre):
        d = np.hypot(cents[:, 0] - centre[0], cents[:, 1] - centre[1])
        return np.flatnonzero(d <= cfg.gate)

    def person_sized(sel):
        _, extent = _group_stats(pts[np.concatenate([members[c] for c in sel])])
        return extent[2] >= cfg.min_height and extent[1] <= cfg.max_width

    if history:
        if len(history) == 2 and history[1][0] > history[0][0]:
            (t0, c0), (t1, c1) = history
            velocity = (c1 - c0) / (t1 - t0)
            predicted = c1 + velocity * (t_now - t1)
        else:
            predicted = history[-1][1]
        sel = group_near(predicted)
        if sel.size:
            # Re-centre on what was found, then take in the limbs around it.
            centre = np.concatenate([pts[members[c]] for c in sel]).mean(axis=0)
            sel = group_near(centre)
            if person_sized(sel):
                return np.concatenate([members[c] for c in sel])
    # (Re)start: the largest cluster that, with its neighbours, is person-sized, in the sensor's
    # lane (its centre line y = 0 in track axes) if one is; another lane's person only if not.
    for in_lane in (True, False):
        for c in range(n_clusters):
            if in_lane and abs(cents[c, 1]) > cfg.start_lane_half_width:
                continue
            sel = group_near(cents[c])
            if person_sized(sel):
                return np.concatenate([members[c] for c in sel])
    return np.zeros(0, np.int64)


def precision_recall(predicted_mask, true_mask) -> tuple[float, float]:
    """Runner-point precision and recall of an extraction against ground-truth labels."""
    p = np.asarray(predicted_mask, bool)
    g = np.asarray(true_mask, bool)
    tp = float(np.count_nonzero(p & g))
    precision = tp / max(np.count_nonzero(p), 1)
    recall = tp / max(np.count_nonzero(g), 1)
    return precision, recall


CELL_FRACTION = 5       # cells of the foreground for clustering: the tolerance / 5
_KEY_BITS = 21          # a cell packed in one int64: 21 bits an axis, offset to be >= 0


def _cell_keys(points, size):
    """One int64 a point for its cell of side ``size`` (cells beyond 2^20 of the origin share one key)."""
    off = 1 << (_KEY_BITS - 1)
    cells = np.floor(points / size)
    ok = (np.abs(cells) < off - 1).all(axis=1)
    c = np.where(ok[:, None], cells, 0).astype(np.int64) + off
    return (c[:, 0] << (2 * _KEY_BITS)) | (c[:, 1] << _KEY_BITS) | c[:, 2]


def cell_clusters(points, tolerance, min_size):
    """Euclidean cluster labels as ``_core.euclidean_clusters`` gives them (0 = most points, ties by
    the first point; -1 below ``min_size`` points), the clustering run over the occupied cells of
    side ``tolerance / CELL_FRACTION``, one point of each standing for it: a runner close to the
    sensor puts thousands of points a frame in a few hundred cells. Points of one cell lie within
    0.35 tolerance of each other and two cells join only through two real points within the
    tolerance, so no cluster is merged that the points would keep apart; two cells whose points
    come within the tolerance only away from their standing points stay apart (a thin bridge)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.zeros(0, np.int32)
    keys = _cell_keys(pts, tolerance / CELL_FRACTION)
    _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    rep = _core.euclidean_clusters(pts[first], tolerance, 1)[inv.reshape(-1)]
    n = int(rep.max()) + 1
    counts = np.bincount(rep, minlength=n)
    first_pt = np.full(n, len(pts))
    np.minimum.at(first_pt, rep, np.arange(len(pts)))
    order = np.lexsort((first_pt, -counts))            # most points first, then the first point
    label = np.full(n, -1, np.int32)
    kept = order[counts[order] >= max(int(min_size), 1)]
    label[kept] = np.arange(kept.size, dtype=np.int32)
    return label[rep]
