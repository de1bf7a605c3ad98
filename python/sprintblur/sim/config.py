"""All parameters of a simulated recording in one value (hashable into a cache key)."""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields, replace

from .kinematics import SprintParams
from .scan_pattern import ScanPattern
from .scene import SceneParams
from .sensor import SensorParams

# Bump when the simulation's output for the same parameters changes.
SIM_VERSION = 1
FRAME_DURATION_S = 0.05


@dataclass(frozen=True)
class SimConfig:
    n_frames: int = 106               # 50 ms frames (106 frames = 5.3 s)
    t_start: float = 0.0              # sprint time of the recording's first point (s)
    seed: int = 0
    height: float = 1.75              # runner's stature (m)
    surface_samples: int = 4000       # dense true-surface points per frame
    sprint: SprintParams = field(default_factory=SprintParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    scan: ScanPattern = field(default_factory=ScanPattern)
    scene: SceneParams = field(default_factory=SceneParams)
    # None: the runner sprints. A sprint time (s): the runner stands frozen in that instant's
    # pose and place for the whole recording, so what the methods leave is the sensor's noise.
    pose_time: float | None = None

    def __post_init__(self):
        if self.pose_time is not None and (isinstance(self.pose_time, bool)
                                           or not isinstance(self.pose_time, (int, float))
                                           or not (0.0 <= self.pose_time <= 60.0)):
            raise ValueError(f"pose_time must be None or a sprint time within 0..60 s, got {self.pose_time!r}")
        if not isinstance(self.n_frames, int) or not (1 <= self.n_frames <= 2400):
            raise ValueError(f"n_frames must be an integer in 1..2400, got {self.n_frames!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not (self.t_start >= 0.0) or self.t_start > 60:
            raise ValueError(f"t_start must be within 0..60 s, got {self.t_start}")
        if not isinstance(self.surface_samples, int) or not (100 <= self.surface_samples <= 200_000):
            raise ValueError("surface_samples must be an integer in 100..200000")
        if not (1.0 <= self.height <= 2.3):
            raise ValueError(f"height must be within 1.0..2.3 m, got {self.height}")

    @property
    def duration(self) -> float:
        return self.n_frames * FRAME_DURATION_S

    @property
    def frozen(self) -> bool:
        return self.pose_time is not None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["scene"] = self.scene.to_dict()
        if self.pose_time is None:
            del d["pose_time"]  # so a moving runner's key (and cache) is what it always was
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SimConfig":
        d = dict(d)
        scene = dict(d.pop("scene", {}))
        if "objects" in scene:
            scene["objects"] = tuple(tuple(o) for o in scene["objects"])
        if "poles" in scene:
            scene["poles"] = tuple(tuple(p) for p in scene["poles"])
        return cls(sprint=SprintParams(**d.pop("sprint", {})), sensor=SensorParams(**d.pop("sensor", {})),
                   scan=ScanPattern(**d.pop("scan", {})), scene=SceneParams(**scene), **d)

    def key(self) -> str:
        blob = json.dumps({"version": SIM_VERSION, "config": self.to_dict()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]

    def with_overrides(self, **kw) -> "SimConfig":
        """A copy with top-level fields or nested ones (``sprint__v_max=9``) replaced."""
        top, nested = {}, {}
        for k, v in kw.items():
            if "__" in k:
                grp, name = k.split("__", 1)
                nested.setdefault(grp, {})[name] = v
            else:
                top[k] = v
        names = {f.name for f in fields(self)}
        for k in list(top) + list(nested):
            if k not in names:
                raise ValueError(f"unknown simulation parameter {k!r}")
        cfg = replace(self, **top)
        for grp, vals in nested.items():
            sub = getattr(cfg, grp)
            known = {f.name for f in fields(sub)}
            bad = set(vals) - known
            if bad:
                raise ValueError(f"unknown {grp} parameter(s): {sorted(bad)}")
            cfg = replace(cfg, **{grp: replace(sub, **vals)})
        return cfg
