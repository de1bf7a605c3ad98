"""One frame at a time, for a feeder that gets the scene frame by frame (the live job): the
runner found in the frame (the background model of ``sprintblur.background``, the clusters and
``extraction.RunnerFollower``, the file path's), SOR as the frame comes, then the chain's step
``pipeline.process_methods`` over the last ``window_frames`` runner frames for the frames not
yet out.

The estimate over the window is that of a moving window (``pipeline.estimate_motion``): the
sprint curve fitted from the last window's parameters, the median displacement where it cannot be
fitted. The deskew methods estimate over the window as the file path does over its frames. The
first ``min_frames`` runner frames wait until the window can be fitted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import extraction, filters
from .frames import Frame
from .methods import method as method_entry
from .pipeline import FrameParameters, process_methods, sor_min_points

SPRINT_MIN_FRAMES = 4      # 3 displacements: a shorter window is no failed fit, only too short for one


@dataclass
class CorrectedFrame:
    """One corrected frame as it leaves the chain."""

    index: int
    t_ref: float
    points: np.ndarray           # corrected, track axes
    r_t: float
    y_t: float
    z_t: float
    n_raw: int
    n_sor: int
    centroid: np.ndarray
    head: np.ndarray
    speed: float                 # m/s from the last two centroids (NaN for the first)
    latency_s: float = float("nan")
    held: bool = False           # waited for the background model or the first window
    at_end: bool = False         # closed when the stream ended (no later packet showed it complete)
    n_out: int = -1              # corrected points (from ``points``; kept when they are let go)

    def __post_init__(self):
        if self.n_out < 0:
            self.n_out = int(self.points.shape[0])

    def release_points(self) -> None:
        """Let the points go (written elsewhere), the per-frame figures kept."""
        self.points = np.empty((0, 3), self.points.dtype)    # not a view: that would keep them

    def __array__(self, dtype=None, copy=None):
        """The corrected points (so ``io.writers.write_frames`` takes it as a frame)."""
        return np.asarray(self.points, dtype=dtype)


def frame_table(frames) -> dict:
    """Per-frame columns of corrected frames (``FrameParameters.as_table``, and the speed)."""
    f = list(frames)
    ints = {k: np.array([getattr(x, k) for x in f], np.int64) for k in ("n_raw", "n_sor", "n_out")}
    params = FrameParameters(frame_index=np.array([x.index for x in f], np.int64),
                             t_ref=np.array([x.t_ref for x in f]), r_t=np.array([x.r_t for x in f]),
                             y_t=np.array([x.y_t for x in f]), z_t=np.array([x.z_t for x in f]), **ints,
                             centroid=np.array([x.centroid for x in f]).reshape(-1, 3),
                             head=np.array([x.head for x in f]).reshape(-1, 3))
    return {**params.as_table(), "speed": np.array([x.speed for x in f])}


class FrameStep:
    """``add`` a frame of the scene (track axes), get back the frames the chain lets out.

    ``background``: a ``background.BackgroundModel`` (set before the first frame, where
    ``extract``); ``reset()`` starts the runner's track again (a sensor restart). Counts:
    ``without_runner`` (frames where none was found), ``fallbacks`` (windows of at least
    ``SPRINT_MIN_FRAMES`` the curve could not be fitted to)."""

    def __init__(self, method, chain, extraction_config, *, extract=True, window_frames=10, min_frames=4):
        self.entry = method_entry(method)
        self.chain, self.extraction, self.extract = chain, extraction_config, extract
        self.window_frames, self.min_frames = window_frames, min_frames
        self.background = None
        self.without_runner = 0
        self.fallbacks = 0
        self.reset()
        if chain.curve == "sprint" or self.entry.needs_times:
            import scipy.optimize  # noqa: F401  (about 1 s: paid here, not at the first runner frame)

    def reset(self):
        self._follower = extraction.RunnerFollower(self.extraction, clusters=extraction.cell_clusters)
        self._window: list = []          # (Frame of the runner, its SOR mask)
        self._pending: list = []         # (Frame, mask, tag) of runner frames not yet out
        self._curve_start = None         # the last window's sprint-curve parameters

    def _runner(self, pts, sensor, t_ref):
        if not self.extract:
            return np.arange(len(pts))
        e = self.extraction
        idx = np.flatnonzero(~self.background.mask(pts, sensor) & e.in_lane(pts))
        chosen, _ = self._follower.frame(pts[idx], t_ref)
        return np.sort(idx[chosen])

    def add(self, index, t_start, points, times, sensor, tag=None, held=False, at_end=False) -> list:
        """One frame (its index, start time, points in track axes, their times and sensor-axes
        points; ``held``: it waited, ``at_end``: it closed as the stream ended). Returns
        [(CorrectedFrame, tag)] of the frames now out, oldest first."""
        cfg = self.chain
        t_ref = t_start + 0.5 * cfg.frame_duration
        chosen = self._runner(points, sensor, t_ref)
        if chosen.size < max(sor_min_points(cfg), 1):
            self.without_runner += 1
            return []
        fr = Frame(index, t_start, t_start + cfg.frame_duration, points[chosen], times[chosen], chosen)
        keep = filters.statistical_outlier_mask(fr.points, cfg.sor_k, cfg.sor_std_ratio, cfg.sor_definition)
        self._window = (self._window + [(fr, keep)])[-self.window_frames:]
        self._pending.append((fr, keep, tag, held))
        return self._flush(force=False, at_end=at_end)

    def finish(self) -> list:
        """The frames still waiting, with what window there is (SOR only is not a result: a single
        runner frame at the end is left out)."""
        return self._flush(force=True, at_end=True)

    def _flush(self, force, at_end):
        n = len(self._window)
        if not self._pending or n < self.min_frames and not (force and n >= 2):
            if force:
                self._pending = []
            return []
        frames = [f for f, _ in self._window]
        t_ref = np.array([f.t_ref for f in frames])
        pos = {f.index: i for i, f in enumerate(frames)}
        idx = np.array([pos[fr.index] for fr, *_ in self._pending])
        name = self.entry.name
        res = process_methods(frames, t_ref, [name], self.chain, masks=[m for _, m in self._window], positions=idx,
                              moving_window=not self.entry.needs_times, start=self._curve_start)[name]
        est = res.estimate
        if est.curve is None or est.curve.form == "sprint":     # the next window starts from these
            self._curve_start = est.curve and [est.curve.params[k] for k in ("v_max", "tau", "t_start")]
        self.fallbacks += est.curve is None and n >= SPRINT_MIN_FRAMES
        cen, p = est.centroids, res.params
        out = []
        for j, ((fr, keep, tag, held), i) in enumerate(zip(self._pending, idx)):
            speed = float("nan")
            if i > 0 and np.isfinite(cen[i - 1]).all():
                speed = float(abs(cen[i, 0] - cen[i - 1, 0]) / (t_ref[i] - t_ref[i - 1]))
            cf = CorrectedFrame(int(fr.index), float(fr.t_ref), np.asarray(res.frames[j], dtype=np.float64),
                                float(p.r_t[j]), float(p.y_t[j]), float(p.z_t[j]), len(fr.points), int(keep.sum()),
                                cen[i], est.head[i], speed, held=held or len(self._pending) > 1, at_end=at_end)
            out.append((cf, tag))
        self._pending = []
        return out
