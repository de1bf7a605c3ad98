"""Livox Tele-15 scan pattern: six lasers through a pair of counter-rotating Risley prisms.

Each prism deflects the beam by a fixed angle in a direction that turns with the prism;
the two deflections add. With equal deflections and opposite rotation the beam traces a
rosette through the centre of the field of view; with rates whose ratio is irrational
the rosette never closes, so the field of view fills up over time (non-repetitive scan).
The six lasers enter the prisms from slightly different directions, which adds a small
fixed offset per laser, and they fire in turn (point i comes from laser i mod 6).

Directions are unit vectors in the sensor frame (x along the optical axis, y left, z up).
The rosette is stretched to the Tele-15's 14.5 deg (horizontal) x 16.2 deg (vertical).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

POINT_PERIOD_NS = 4167           # time between points (ns)
POINTS_PER_PACKAGE = 96          # data type 2 (Cartesian, single return)
PACKAGE_PERIOD_NS = POINT_PERIOD_NS * POINTS_PER_PACKAGE


@dataclass(frozen=True)
class ScanPattern:
    """Geometry and timing of the Tele-15 rosette."""

    fov_h_deg: float = 14.5
    fov_v_deg: float = 16.2
    n_lasers: int = 6
    # Prism rotation rates (Hz) in opposite senses; their ratio (about 1.5958) is not a
    # ratio of small integers, so the rosette does not close. With these rates and laser
    # offsets about 99.8 % of 0.2 deg cells of the field of view are hit within 100 ms.
    prism1_hz: float = 340.447
    prism2_hz: float = -213.341
    laser_offset_deg: float = 0.69   # radius of the per-laser offset circle
    phase1: float = 0.0
    phase2: float = 0.37

    def to_dict(self):
        return asdict(self)

    def angles(self, times_s: np.ndarray, laser: np.ndarray):
        """(horizontal, vertical) angles in degrees for beams fired at ``times_s`` by ``laser``."""
        t = np.asarray(times_s, dtype=float)
        a1 = 2.0 * np.pi * self.prism1_hz * t + self.phase1
        a2 = 2.0 * np.pi * self.prism2_hz * t + self.phase2
        r = 1.0 - self.laser_offset_deg / (0.5 * self.fov_v_deg)  # keep the union inside the FOV
        u = 0.5 * r * (np.cos(a1) + np.cos(a2))
        v = 0.5 * r * (np.sin(a1) + np.sin(a2))
        phi = 2.0 * np.pi * np.asarray(laser) / self.n_lasers
        off = self.laser_offset_deg / (0.5 * self.fov_v_deg)
        u = u + off * np.cos(phi)
        v = v + off * np.sin(phi)
        return u * 0.5 * self.fov_h_deg, v * 0.5 * self.fov_v_deg

    def directions(self, times_s: np.ndarray, laser: np.ndarray) -> np.ndarray:
        """Unit beam directions (N, 3) in the sensor frame."""
        h, v = self.angles(times_s, laser)
        return angles_to_directions(h, v)


def angles_to_directions(h_deg, v_deg):
    """Unit vectors for angles off the optical axis: h toward +y (left), v toward +z (up)."""
    th = np.tan(np.radians(h_deg))
    tv = np.tan(np.radians(v_deg))
    d = np.stack([np.ones_like(th), th, tv], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def coverage(pattern: ScanPattern, duration_s: float = 0.1, cell_deg: float = 0.3, rate_hz: float = 240_000.0):
    """Fraction of the field of view's cells (an ellipse of the FOV) hit within ``duration_s``."""
    n = int(round(duration_s * rate_hz))
    i = np.arange(n)
    h, v = pattern.angles(i * POINT_PERIOD_NS * 1e-9, i % pattern.n_lasers)
    nh = int(np.ceil(pattern.fov_h_deg / cell_deg))
    nv = int(np.ceil(pattern.fov_v_deg / cell_deg))
    ih = np.clip(((h / pattern.fov_h_deg + 0.5) * nh).astype(int), 0, nh - 1)
    iv = np.clip(((v / pattern.fov_v_deg + 0.5) * nv).astype(int), 0, nv - 1)
    hit = np.zeros((nh, nv), dtype=bool)
    hit[ih, iv] = True
    ch = ((np.arange(nh) + 0.5) / nh - 0.5) * 2
    cv = ((np.arange(nv) + 0.5) / nv - 0.5) * 2
    inside = (ch[:, None] ** 2 + cv[None, :] ** 2) <= 0.9 ** 2  # cells well inside the FOV
    return float(hit[inside].mean())
