"""The live job's model of the static scene: occupancy over time windows in two grids, voxels in
track axes and cells of the sensor's view, learnt from the first seconds of a stream as its packets
arrive (``OccupancyLearner``) and looked up per frame (``BackgroundModel``).

Cell keys pack three signed cell coordinates into one int64 (21 bits each, offset so that they
are >= 1); a cell outside that range is marked not ``ok`` and never matches.
"""
from __future__ import annotations

import numpy as np

_KEY_BITS = 21
_KEY_OFF = 1 << (_KEY_BITS - 1)


def _cells(points: np.ndarray, size: float):
    """(N, 3) int64 cells (offset by _KEY_OFF, so >= 1) and whether each fits in the key."""
    cells = np.floor(points / size)
    ok = (np.abs(cells) < _KEY_OFF - 1).all(axis=1)
    return np.where(ok[:, None], cells, 0).astype(np.int64) + _KEY_OFF, ok


def _pack(c):
    return (c[:, 0] << (2 * _KEY_BITS)) | (c[:, 1] << _KEY_BITS) | c[:, 2]


def cell_keys(points: np.ndarray, size: float):
    c, ok = _cells(points, size)
    return _pack(c), ok


def _contains(sorted_keys, keys):
    if sorted_keys.size == 0:
        return np.zeros(keys.shape, bool)
    pos = np.clip(np.searchsorted(sorted_keys, keys), 0, sorted_keys.size - 1)
    return sorted_keys[pos] == keys


def _view_cells(p, angle, size):
    """Cells of the sensor's view: ``angle`` (rad) of azimuth and elevation by ``size`` of range."""
    rng = np.linalg.norm(p, axis=1)
    az = np.arctan2(p[:, 1], p[:, 0])
    el = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
    cells = np.stack([np.floor(az / angle), np.floor(el / angle), np.floor(rng / size)], axis=1)
    ok = (np.abs(cells) < _KEY_OFF - 1).all(axis=1)
    return np.where(ok[:, None], cells, 0).astype(np.int64) + _KEY_OFF, ok


def _view_keys(p, angle, size):
    c, ok = _view_cells(p, angle, size)
    return _pack(c), ok


class _CellTable:
    """Membership of cells in a sorted key set: a dense table over the set's bounding box (one
    byte a cell, up to ``max_cells``), else a binary search. ``range_dilate``: a cell also counts
    when its neighbour along the last axis (the range bin) is in the set."""

    def __init__(self, keys, range_dilate=False, max_cells=1 << 26):
        self.keys = np.asarray(keys, np.int64)
        self.dilate = range_dilate
        self.table = None
        if self.keys.size == 0:
            return
        m = (1 << _KEY_BITS) - 1
        c = np.stack([(self.keys >> (2 * _KEY_BITS)) & m, (self.keys >> _KEY_BITS) & m, self.keys & m], axis=1)
        self.lo = c.min(axis=0) - (1 if range_dilate else 0)
        self.dims = c.max(axis=0) + (1 if range_dilate else 0) - self.lo + 1
        if int(np.prod(self.dims)) > max_cells:
            return
        t = np.zeros(tuple(self.dims.tolist()), bool)
        i = c - self.lo
        t[i[:, 0], i[:, 1], i[:, 2]] = True
        if range_dilate:
            d = t.copy()
            d[:, :, 1:] |= t[:, :, :-1]
            d[:, :, :-1] |= t[:, :, 1:]
            t = d
        self.table = t

    def contains(self, cells, ok) -> np.ndarray:
        if self.keys.size == 0:
            return np.zeros(len(cells), bool)
        if self.table is None:
            keys = _pack(cells)
            hit = _contains(self.keys, keys)
            if self.dilate:
                hit |= _contains(self.keys, keys - 1) | _contains(self.keys, keys + 1)
            return ok & hit
        i = cells - self.lo
        inside = ok & ((i >= 0) & (i < self.dims)).all(axis=1)
        out = np.zeros(len(cells), bool)
        j = i[inside]
        out[inside] = self.table[j[:, 0], j[:, 1], j[:, 2]]
        return out


class BackgroundModel:
    """Static scene from occupancy over time windows, learnt once from the first seconds.

    Two grids, a point being background when it falls in a static cell of either: voxels in track
    axes (``voxel_size``: the ground and everything near) and, for the far scene where the scan is
    sparse per voxel, cells of the sensor's view (``angle_deg`` of azimuth and elevation, by
    ``voxel_size`` of range; a range bin either side counts too, for surfaces on a bin boundary).
    ``static`` / ``static_view``: the sorted keys of the static cells (``OccupancyLearner``).
    """

    def __init__(self, static, static_view, voxel_size, angle_deg: float = 0.25):
        self.voxel_size, self.angle = voxel_size, np.radians(angle_deg)
        self.static = np.asarray(static, np.int64)
        self.static_view = np.asarray(static_view, np.int64)
        self._voxels = _CellTable(self.static)
        self._views = _CellTable(self.static_view, range_dilate=True)

    @classmethod
    def learn(cls, points_track, points_sensor, times, voxel_size, window, static_fraction,
              angle_deg: float = 0.25) -> "BackgroundModel":
        """From all the points at once (windows of ``window`` s from t = 0)."""
        learner = OccupancyLearner(voxel_size, window, static_fraction, angle_deg)
        learner.add(points_track, points_sensor, times)
        return learner.model()

    def mask(self, points_track, points_sensor) -> np.ndarray:
        cells, ok = _cells(points_track, self.voxel_size)
        out = self._voxels.contains(cells, ok)
        rest = np.flatnonzero(~out)                 # the view grid only for what the voxels left
        if rest.size and self.static_view.size:
            # A range bin either side counts too (surfaces on a bin boundary).
            cells, ok = _view_cells(points_sensor[rest], self.angle, self.voxel_size)
            out[rest[self._views.contains(cells, ok)]] = True
        return out


class OccupancyLearner:
    """The background model's occupancy counted as the points arrive: the points of each time
    window (``window`` s from t = 0) are reduced to the keys of the cells they occupy once the
    window is past (``reduce_before``), so making the model at the end only merges key sets.
    A cell is static when occupied in at least ``static_fraction`` of the windows holding points."""

    def __init__(self, voxel_size, window, static_fraction, angle_deg: float = 0.25):
        self.voxel_size, self.window, self.static_fraction = voxel_size, window, static_fraction
        self.angle_deg, self.angle = angle_deg, np.radians(angle_deg)
        self._raw: dict = {}             # window -> [(track, sensor)] not yet reduced
        self._keys: dict = {}            # window -> [(track keys, view keys)], each unique

    @property
    def empty(self) -> bool:
        return not self._raw and not self._keys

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
        """Reduce the windows that end by ``t_done`` (later points for them are still taken)."""
        for w in [w for w in self._raw if (w + 1) * self.window <= t_done]:
            self._reduce(w)

    def _reduce(self, w):
        parts = self._raw.pop(w)
        track = np.concatenate([a for a, _ in parts])
        sensor = np.concatenate([b for _, b in parts])
        k, ok = cell_keys(track, self.voxel_size)
        v, vok = _view_keys(sensor, self.angle, self.voxel_size)
        self._keys.setdefault(w, []).append((np.unique(k[ok]), np.unique(v[vok])))

    def model(self) -> BackgroundModel:
        for w in list(self._raw):
            self._reduce(w)
        n_win = len(self._keys)

        def static(i):
            if n_win == 0:
                return np.zeros(0, np.int64)
            per = [np.unique(np.concatenate([p[i] for p in parts])) if len(parts) > 1 else parts[0][i]
                   for parts in self._keys.values()]
            keys, counts = np.unique(np.concatenate(per), return_counts=True)
            return keys[counts >= self.static_fraction * n_win]

        return BackgroundModel(static(0), static(1), self.voxel_size, self.angle_deg)
