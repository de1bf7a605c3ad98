"""The static scene, one model for both feeders: how many time windows each cell is occupied in
(the C++ core's ``VoxelOccupancy``). A cell seen in at least ``static_fraction`` of the windows
holding points is background (track, fences, stands); a runner passes through a cell within a
window or two.

* The file path (``background_mask``, ``occupancy``) counts voxels in track axes, the stream
  added in order, whole or in pieces.
* The live job (``OccupancyLearner`` -> ``BackgroundModel``) learns from the first seconds of a
  stream as its packets arrive, reordered within the lateness: each window's points are kept
  until the window is past, then counted in at once, so a window counts once whatever the
  order of its packets. It adds a second grid, cells of the sensor's view (azimuth and
  elevation by ``angle_deg``, range by the voxel size), for the far scene where the scan is
  sparse per voxel; there a range bin either side counts too (a surface on a bin boundary).
"""
from __future__ import annotations

import numpy as np

from . import _core
from ._validation import as_points, as_times

# Cell coordinates the core takes (its coordinate limit): a point beyond, in either grid, is
# never background and never counted (no sensor sees 1,000 km).
_LIMIT = 1e7


def occupancy(voxel_size: float, window: float, t0: float):
    """An empty voxel occupancy (track axes): points are added to it in stream order, whole or in
    pieces, then ``static_mask(points, static_fraction)`` tells the background apart. Windows
    start at ``t0``."""
    return _core.VoxelOccupancy(voxel_size, window, t0)


def background_mask(points, times, voxel_size=0.15, window=0.5, static_fraction=0.5) -> np.ndarray:
    """True for points in voxels occupied during at least ``static_fraction`` of the windows.

    Only windows that hold points count, so a gap in the recording (the sensor paused) neither
    allocates anything nor makes the static scene look transient. Too few windows and a passing
    runner would fill a large share of them: the window shrinks to a sixth of a short stream.
    """
    data, _ = as_points(points)
    t = as_times(times, data.shape[0])
    if data.shape[0] == 0:
        return np.zeros(0, bool)
    model = occupancy(voxel_size, shrunk_window(window, float(t[-1] - t[0])), float(t[0]))
    model.add(data, t)
    return model.static_mask(data, static_fraction)


def shrunk_window(window: float, span: float) -> float:
    """The occupancy window of a stream lasting ``span`` s: at most a sixth of it."""
    return min(window, span / 6.0) if span > 0 else window


def _view_coordinates(sensor, angle, size):
    """Points in cells of the sensor's view, as coordinates whose floor is the cell."""
    rng = np.linalg.norm(sensor, axis=1)
    az = np.arctan2(sensor[:, 1], sensor[:, 0])
    el = np.arctan2(sensor[:, 2], np.hypot(sensor[:, 0], sensor[:, 1]))
    return np.stack([az / angle, el / angle, rng / size], axis=1)


def _inside(a):
    return (np.abs(a) < _LIMIT).all(axis=1)


class GroundPlane:
    """The background before the scene is learnt: the ground, points below ``clearance`` (track
    axes, whose z = 0 is the ground the mounting puts the sensor above). A runner in the blocks
    hardly moves, so the occupancy of the first windows cannot tell it from the scene; the ground
    can be told apart from the first packet, and in the lane it is what the learnt model removes
    around the runner."""

    def __init__(self, clearance: float):
        self.clearance = float(clearance)

    def mask(self, points_track, points_sensor) -> np.ndarray:
        return np.asarray(points_track, np.float64)[:, 2] < self.clearance


class BackgroundModel:
    """The static scene a stream's first seconds showed (``OccupancyLearner.model``); ``mask``
    says which points of a frame are background, in either grid."""

    def __init__(self, voxels, views, voxel_size, angle_deg, static_fraction):
        self.voxel_size, self.angle, self.static_fraction = voxel_size, np.radians(angle_deg), static_fraction
        self.voxels, self.views = voxels, views

    @property
    def windows(self) -> int:
        return int(self.voxels.windows)

    @classmethod
    def learn(cls, points_track, points_sensor, times, voxel_size, window, static_fraction,
              angle_deg: float = 0.25) -> "BackgroundModel":
        """From all the points at once (windows of ``window`` s from t = 0)."""
        learner = OccupancyLearner(voxel_size, window, static_fraction, angle_deg)
        learner.add(points_track, points_sensor, times)
        return learner.model()

    def mask(self, points_track, points_sensor) -> np.ndarray:
        track = np.asarray(points_track, np.float64)
        ok = _inside(track)
        out = np.zeros(len(track), bool)
        out[ok] = self.voxels.static_mask(track[ok], self.static_fraction)
        rest = np.flatnonzero(ok & ~out)             # the view grid only for what the voxels left
        if rest.size:
            view = _view_coordinates(np.asarray(points_sensor, np.float64)[rest], self.angle, self.voxel_size)
            seen = _inside(view)
            out[rest[seen]] = self.views.static_mask(view[seen], self.static_fraction, neighbour_axis=2)
        return out


class OccupancyLearner:
    """The live job's background model counted as the points arrive: the points of each window
    (``window`` s from t = 0) are kept until ``reduce_before`` says the window is past, then
    counted into both grids at once."""

    def __init__(self, voxel_size, window, static_fraction, angle_deg: float = 0.25):
        self.voxel_size, self.window, self.static_fraction = voxel_size, window, static_fraction
        self.angle_deg, self.angle = angle_deg, np.radians(angle_deg)
        self._voxels = _core.VoxelOccupancy(voxel_size, window, 0.0)
        self._views = _core.VoxelOccupancy(1.0, window, 0.0)    # view coordinates are in cells
        self._raw: dict = {}             # window -> [(track, sensor)] not yet counted
        self._counted = False

    @property
    def empty(self) -> bool:
        return not self._raw and not self._counted

    def add(self, points_track, points_sensor, t) -> None:
        if len(t) == 0:
            return
        win = np.floor(np.asarray(t) / self.window).astype(np.int64)
        if win[0] == win[-1] and (win == win[0]).all():
            self._raw.setdefault(int(win[0]), []).append((points_track, points_sensor))
            return
        for w in np.unique(win).tolist():
            sel = win == w
            self._raw.setdefault(w, []).append((points_track[sel], points_sensor[sel]))

    def reduce_before(self, t_done: float) -> None:
        """Count the windows that end by ``t_done`` (later points for one are counted in it, as
        long as no later window was counted meanwhile)."""
        for w in sorted(w for w in self._raw if (w + 1) * self.window <= t_done):
            self._count(w)

    def _count(self, w):
        parts = self._raw.pop(w)
        track = np.concatenate([a for a, _ in parts])
        view = _view_coordinates(np.concatenate([b for _, b in parts]), self.angle, self.voxel_size)
        # Every point of the window stamped with the window's middle: one window in the core.
        stamp = (w + 0.5) * self.window
        track, view = track[_inside(track)], view[_inside(view)]
        self._voxels.add(track, np.full(len(track), stamp))
        self._views.add(view, np.full(len(view), stamp))
        self._counted = True

    def model(self) -> BackgroundModel:
        for w in sorted(self._raw):
            self._count(w)
        return BackgroundModel(self._voxels, self._views, self.voxel_size, self.angle_deg, self.static_fraction)
