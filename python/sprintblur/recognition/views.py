"""Single views of ModelNet shapes, as a LiDAR sees them.

A LiDAR sees one side of a body, sparsely. `hidden_point_removal` keeps the points of a surface
sample that are visible from a viewpoint (Katz, Tal and Basri, "Direct visibility of point sets",
SIGGRAPH 2007: spherical flip about the viewpoint, then the convex hull of the flipped points and
the viewpoint; its vertices are the visible points). `single_view` draws a whole LiDAR-like view:
a random viewpoint around the shape and a little above it, hidden points removed, a random
density of 32-2,048 points (at most what is visible), range noise along the rays, a random yaw
about z, and the result centred and scaled into the unit sphere.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .data import normalize_unit_sphere


def hidden_point_removal(points: np.ndarray, viewpoint, radius_exponent: float = 2.0) -> np.ndarray:
    """Indices (sorted, int64) of the points visible from `viewpoint` (Katz et al. HPR).

    radius_exponent: the flip sphere's radius is 10**radius_exponent times the largest distance
    from the viewpoint; larger keeps more points. Points at the viewpoint itself are refused.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if len(pts) < 4:
        raise ValueError(f"hidden-point removal needs at least 4 points, got {len(pts)}")
    c = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.isfinite(c).all() or not np.isfinite(pts).all():
        raise ValueError("points and viewpoint must be finite; viewpoint must have 3 coordinates")
    q = pts - c
    norm = np.linalg.norm(q, axis=1)
    if not (norm > 0).all():
        raise ValueError("the viewpoint coincides with a point")
    r = norm.max() * 10.0 ** radius_exponent
    flipped = q + 2.0 * (r - norm)[:, None] * q / norm[:, None]
    hull_in = np.vstack([flipped, np.zeros((1, 3))])
    try:
        hull = ConvexHull(hull_in)
    except QhullError:   # all points and the viewpoint coplanar (a plane seen edge-on): joggle
        hull = ConvexHull(hull_in, qhull_options="QJ")
    idx = hull.vertices
    return np.sort(idx[idx < len(pts)]).astype(np.int64)


@dataclass(frozen=True)
class ViewConfig:
    distance: tuple = (2.0, 8.0)          # viewpoint distance from the centre, in shape radii
    elevation_deg: tuple = (-5.0, 30.0)   # around the shape and a little above it
    density: tuple = (32, 2048)           # points kept, log-uniform, at most what is visible
    range_noise: tuple = (0.0, 0.02)      # sigma along the ray, in shape radii (uniform per view)
    scale: tuple = (0.85, 1.15)           # per-axis scale after the view
    yaw: bool = True                      # random yaw about z


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def single_view(points: np.ndarray, rng: np.random.Generator, config: ViewConfig = ViewConfig(),
                return_index: bool = False):
    """One LiDAR-like partial view of a (N, 3) surface sample (z up): (M, 3) float32 in the unit
    sphere with 1 <= M <= N; with return_index also the indices of the source points kept."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 4:
        raise ValueError(f"points must have shape (N, 3) with N >= 4, got {pts.shape}")
    centre = pts.mean(axis=0)
    radius = float(np.linalg.norm(pts - centre, axis=1).max()) or 1.0
    az = rng.uniform(0.0, 2.0 * np.pi)
    el = np.deg2rad(rng.uniform(*config.elevation_deg))
    d = rng.uniform(*config.distance) * radius
    view = centre + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    idx = hidden_point_removal(pts, view)
    lo, hi = config.density
    n = int(round(np.exp(rng.uniform(np.log(lo), np.log(hi)))))
    if n < len(idx):
        idx = np.sort(rng.choice(idx, n, replace=False))
    seen = pts[idx]
    ray = seen - view
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    sigma = rng.uniform(*config.range_noise) * radius
    seen = seen + ray * rng.normal(0.0, 1.0, (len(seen), 1)) * sigma
    seen = seen * rng.uniform(config.scale[0], config.scale[1], 3)
    if config.yaw:
        seen = seen @ rotation_z(rng.uniform(0.0, 2.0 * np.pi)).T
    out = normalize_unit_sphere(seen.astype(np.float32))
    return (out, idx) if return_index else out


def sample_to(points: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """(num_points, 3) float32 in the unit sphere: drawn without replacement, or all points
    plus random repeats when fewer (the same preparation as a LiDAR frame at inference)."""
    pts = np.asarray(points, dtype=np.float32)
    n = len(pts)
    if n == 0:
        raise ValueError("a cloud has no points")
    if n >= num_points:
        idx = rng.choice(n, num_points, replace=False)
    else:
        idx = np.concatenate([np.arange(n), rng.integers(0, n, num_points - n)])
    return normalize_unit_sphere(pts[idx])


def view_batch(shapes: np.ndarray, rng: np.random.Generator, num_points: int,
               config: ViewConfig = ViewConfig()) -> np.ndarray:
    """(B, num_points, 3) float32: one single view of each of the (B, N, 3) shapes."""
    return np.stack([sample_to(single_view(s, rng, config), num_points, rng) for s in shapes])


def full_batch(shapes: np.ndarray, rng: np.random.Generator, num_points: int) -> np.ndarray:
    """(B, num_points, 3) float32: each full surface sample drawn down to num_points."""
    return np.stack([sample_to(s, num_points, rng) for s in shapes])
