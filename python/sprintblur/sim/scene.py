"""Static surroundings of the run: the track as a ground plane and a little stadium.

Track axes: x running direction, y left, z up, origin on the start line at the lane
centre on the ground. The ground is intersected analytically (an infinite plane) with
lane lines of a higher reflectivity; everything else is a triangle mesh (lane-side objects,
fences, the stand at the far end) cast with Embree.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

LANE_WIDTH = 1.22


@dataclass(frozen=True)
class SceneParams:
    """What stands around the lane. ``objects`` are boxes (cx, cy, cz, sx, sy, sz, refl)
    and ``poles`` vertical cylinders (cx, cy, radius, height, refl), in metres."""

    background: bool = True
    track_reflectivity: float = 0.12
    line_reflectivity: float = 0.60
    grass_reflectivity: float = 0.25
    track_half_width: float = 4.9          # eight lanes around the runner's lane
    objects: tuple = (
        (18.0, 3.4, 0.45, 0.9, 1.2, 0.9, 0.35),     # stacked hurdles beside the track
        (36.0, -3.3, 0.35, 0.8, 0.6, 0.7, 0.30),    # equipment case
        (62.0, 7.2, 0.6, 40.0, 0.05, 1.2, 0.40),    # fence along the left side
        (62.0, -8.0, 1.0, 40.0, 0.05, 2.0, 0.30),   # fence along the infield side
        (122.0, 0.0, 6.0, 16.0, 70.0, 12.0, 0.25),  # stand at the far end
    )
    poles: tuple = (
        (30.0, 1.15, 0.03, 1.15, 0.50),             # timing gate, left
        (30.0, -1.15, 0.03, 1.15, 0.50),            # timing gate, right
        (11.0, -2.3, 0.15, 0.5, 0.55),              # cone
        (48.0, 2.6, 0.05, 2.0, 0.45),               # flag post
    )
    # Other people on the track (``crowd.PEOPLE``: "sprinter", "coach", "walker").
    people: tuple = ()

    def to_dict(self):
        d = asdict(self)
        d["objects"] = [list(o) for o in self.objects]
        d["poles"] = [list(p) for p in self.poles]
        if not self.people:
            del d["people"]      # a scene without them keeps the key it always had
        else:
            d["people"] = list(self.people)
        return d

    def __post_init__(self):
        from .crowd import parse_people

        object.__setattr__(self, "people", parse_people(self.people))
        for name in ("track_reflectivity", "line_reflectivity", "grass_reflectivity"):
            v = getattr(self, name)
            if not (0.0 < v <= 1.0):
                raise ValueError(f"SceneParams.{name} must be in (0, 1], got {v}")
        for o in self.objects:
            if len(o) != 7 or min(o[3:6]) <= 0:
                raise ValueError(f"scene object must be (cx, cy, cz, sx, sy, sz, refl) with sizes > 0, got {o}")
        for p in self.poles:
            if len(p) != 5 or p[2] <= 0 or p[3] <= 0:
                raise ValueError(f"scene pole must be (cx, cy, radius, height, refl) with radius, height > 0, got {p}")


def _box(cx, cy, cz, sx, sy, sz):
    corners = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)])
    v = corners * np.array([sx, sy, sz]) + np.array([cx, cy, cz])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def _cylinder(cx, cy, r, h, n=16):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], 1)
    v = np.vstack([np.column_stack([ring, np.zeros(n)]), np.column_stack([ring, np.full(n, h)]),
                   [[cx, cy, 0.0], [cx, cy, h]]])
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return v, np.array(f)


@dataclass
class StaticScene:
    """Background triangles (for Embree) with a reflectivity per triangle."""

    params: SceneParams = field(default_factory=SceneParams)
    triangles: np.ndarray = None     # (T, 3, 3)
    reflectivity: np.ndarray = None  # (T,)

    @classmethod
    def build(cls, params: SceneParams | None = None) -> "StaticScene":
        params = params if params is not None else SceneParams()
        tris, refl = [], []
        if params.background:
            for (cx, cy, cz, sx, sy, sz, r) in params.objects:
                v, f = _box(cx, cy, cz, sx, sy, sz)
                tris.append(v[f])
                refl.append(np.full(len(f), r))
            for (cx, cy, rad, h, r) in params.poles:
                v, f = _cylinder(cx, cy, rad, h)
                tris.append(v[f])
                refl.append(np.full(len(f), r))
        if tris:
            return cls(params, np.concatenate(tris), np.concatenate(refl))
        return cls(params, np.zeros((0, 3, 3)), np.zeros(0))

    def ground_reflectivity(self, x, y):
        p = self.params
        on_track = np.abs(y) <= p.track_half_width
        # Lane lines (5 cm wide) at the lane boundaries; the start line at x = 0.
        d = np.abs(np.mod(y - 0.5 * LANE_WIDTH, LANE_WIDTH) - 0.5 * LANE_WIDTH)
        line = (np.abs(d - 0.5 * LANE_WIDTH) < 0.025) | (np.abs(x) < 0.025)
        r = np.where(on_track, p.track_reflectivity, p.grass_reflectivity)
        return np.where(on_track & line, p.line_reflectivity, r)
