"""The sensor's mounting pose: from the sensor's own axes to track axes.

A Livox reports x forward along its optical axis, y left, z up. Mounted behind the start line
and looking down the lane, its axes are the track's (x running direction, y lateral, z up)
up to the tripod's rotation and position:

    p_track = Rz(yaw) Ry(pitch) Rx(roll) p_sensor + (x, y, z)      (degrees, metres)

The default is the paper's set-up: 10 m behind the start line, 0.8 m above the track.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


def _affine(p: np.ndarray, rot: np.ndarray, shift) -> np.ndarray:
    """rot @ p_i + shift for every row, a column at a time: numpy's matmul on (N, 3) x (3, 3)
    takes a slow generic loop, this is five times faster with the same sums in the same order."""
    if p.ndim != 2 or p.shape[1] != 3:
        return p @ rot.T + np.asarray(shift, dtype=np.float64)
    out = np.empty_like(p)
    for i in range(3):
        col = out[:, i]
        np.multiply(p[:, 0], rot[i, 0], out=col)
        col += p[:, 1] * rot[i, 1]
        col += p[:, 2] * rot[i, 2]
        col += shift[i]
    return out


def rotation_rpy(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in degrees."""
    r, p, y = np.radians([roll_deg, pitch_deg, yaw_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Mounting:
    x: float = -10.0
    y: float = 0.0
    z: float = 0.8
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self):
        for name, v in asdict(self).items():
            if not np.isfinite(v):
                raise ValueError(f"mounting {name} must be finite, got {v!r}")

    @classmethod
    def parse(cls, text: str) -> "Mounting":
        """From 'x,y,z[,roll,pitch,yaw]' (metres, degrees)."""
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(f"mounting must be 'x,y,z[,roll,pitch,yaw]', got {text!r}") from None
        if len(values) not in (3, 6):
            raise ValueError(f"mounting must have 3 or 6 numbers (x,y,z[,roll,pitch,yaw]), got {len(values)}")
        return cls(*values)

    @classmethod
    def from_device(cls, device: dict) -> "Mounting | None":
        """The extrinsics a Livox file stores, when they are enabled."""
        ext = (device or {}).get("extrinsics") or {}
        if not ext.get("enabled"):
            return None
        return cls(ext["x"], ext["y"], ext["z"], ext["roll"], ext["pitch"], ext["yaw"])

    @property
    def rotation(self) -> np.ndarray:
        return rotation_rpy(self.roll, self.pitch, self.yaw)

    def to_track(self, points_sensor) -> np.ndarray:
        return _affine(np.asarray(points_sensor, dtype=np.float64), self.rotation, (self.x, self.y, self.z))

    def to_sensor(self, points_track) -> np.ndarray:
        return (np.asarray(points_track, dtype=np.float64) - np.array([self.x, self.y, self.z])) @ self.rotation


def recording_to_track(recording, mounting: "Mounting | None" = None, sensor_axes: bool = True):
    """(points in track axes, times, the mounting used) of a PointRecording; the records of beams
    without an echo (Livox writes them as (0, 0, 0), a quarter of a Tele-15 file) and non-finite
    ones are dropped, in the same pass as the transform."""
    from . import _core

    if not sensor_axes:
        pts, rows = _core.track_returns(recording.points)
        mount = None
    else:
        mount = mounting or Mounting.from_device(recording.device) or Mounting()
        pts, rows = _core.track_returns(recording.points, mount.rotation, np.array([mount.x, mount.y, mount.z]))
    times = recording.times if rows.size == len(recording) else recording.times[rows]
    return pts, times, mount
