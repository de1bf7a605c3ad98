"""All parameters of a simulated recording in one value (hashable into a cache key)."""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields, replace

from .kinematics import SprintParams
from .scan_pattern import SCAN_MODELS, ScanPattern, Tele15Pattern
from .scene import SceneParams
from .sensor import SensorParams

# Bump when the simulation's output for the same parameters changes.
SIM_VERSION = 1
# A file-driven run's truth (sim.mocap); 2: toe-off where the posed foot leaves the track.
MOTION_TRUTH_VERSION = 2
FRAME_DURATION_S = 0.05

# ---- Which models the simulator uses -----------------------------------------------------
# The default: the models calibrated to the paper's real sensor, "tele15" (scan density),
# "skinned" (body) and "extraction" (the returns a real runner extraction takes in). The
# original models, "rosette", "rigid" and "basic", stay reachable by these fields and
# reproduce their earlier recordings bit for bit (their keys leave the fields out).
DEFAULT_SCAN_MODEL = "tele15"
DEFAULT_BODY_MODEL = "skinned"
DEFAULT_RETURNS_MODEL = "extraction"

# The original models: a configuration that uses them leaves the model fields out of its
# dictionary (and cache key), so its key is the one it has always had.
LEGACY_MODELS = {"scan_model": "rosette", "body_model": "rigid", "returns_model": "basic"}
BODY_MODELS = ("rigid", "skinned")
RETURNS_MODELS = ("basic", "extraction")


@dataclass(frozen=True)
class ReturnsParams:
    """Returns besides the body's own (``returns_model="extraction"``), per beam.

    multipath: a beam that hits the track can come back by way of the runner (track ->
    body -> track -> sensor); the point then lies along the beam at the length of that
    path, i.e. at the runner's mirror image below the track. Chance per ground beam whose
    mirrored path meets the body, scaled by the track's reflectivity relative to 0.12.
    blooming: a beam that passes within ``bloom_deg`` of the silhouette (stray light of the
    body's echo in the receiver) reported at the body's range; chance per beam whose halo
    ray (a random offset within ``bloom_deg``) meets the body well in front of what the
    beam itself sees.
    foot_ground: ground returns within this distance of the runner's foot points count as
    part of what an extraction takes in (``Recording.runner_region_mask``).
    """

    p_multipath: float = 0.02
    p_blooming: float = 0.05
    bloom_deg: float = 0.2
    foot_ground: float = 0.25

    def __post_init__(self):
        for name in ("p_multipath", "p_blooming"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"ReturnsParams.{name} must be a probability in [0, 1], got {v}")
        if not (0.0 <= self.bloom_deg <= 2.0):
            raise ValueError("ReturnsParams.bloom_deg must be within 0..2 deg")
        if not (0.0 <= self.foot_ground <= 2.0):
            raise ValueError("ReturnsParams.foot_ground must be within 0..2 m")

    def to_dict(self):
        return asdict(self)


@dataclass(frozen=True)
class SimConfig:
    n_frames: int = 106               # 50 ms frames (106 frames = 5.3 s)
    t_start: float = 0.0              # sprint time of the recording's first point (s)
    seed: int = 0
    height: float = 1.75              # runner's stature (m)
    body_mass: float = 75.0           # runner's mass (kg): not simulated, what a coach would tell the analysis
    surface_samples: int = 4000       # dense true-surface points per frame
    sprint: SprintParams = field(default_factory=SprintParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    scan: ScanPattern = field(default_factory=ScanPattern)
    scene: SceneParams = field(default_factory=SceneParams)
    # None: the runner sprints. A sprint time (s): the runner stands frozen in that instant's
    # pose and place for the whole recording, so what the methods leave is the sensor's noise.
    pose_time: float | None = None
    # Models (see DEFAULT_*_MODEL above) and the parameters only the calibrated ones use.
    scan_model: str = DEFAULT_SCAN_MODEL
    body_model: str = DEFAULT_BODY_MODEL
    returns_model: str = DEFAULT_RETURNS_MODEL
    build: float = 1.0                # skinned body: girth relative to an average build
    clothing: bool = True             # skinned body: singlet, shorts and their folds
    tele15: Tele15Pattern = field(default_factory=Tele15Pattern)
    returns: ReturnsParams = field(default_factory=ReturnsParams)
    # A measured sprint (CSV of time and distance, or time and velocity) for the forward motion
    # instead of the sprint model (``trace.ForwardTrace``); None: the sprint model.
    trace: str | None = None
    # Motion capture (a BVH file) for the segments' rotations instead of the sprint gait
    # (``mocap.MocapKinematics``), its stride played at the sprint's step frequency ("sprint")
    # or at its own ("file"); None: the sprint gait.
    motion: str | None = None
    motion_cadence: str = "sprint"

    def __post_init__(self):
        if isinstance(self.scene, str):      # "crowded", or people joined by "+"
            object.__setattr__(self, "scene", SceneParams(people=self.scene))
        for name, allowed in (("scan_model", SCAN_MODELS), ("body_model", BODY_MODELS),
                              ("returns_model", RETURNS_MODELS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not (isinstance(self.build, (int, float)) and 0.7 <= self.build <= 1.4):
            raise ValueError(f"build must be within 0.7..1.4, got {self.build!r}")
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
        if not (isinstance(self.body_mass, (int, float)) and 30.0 <= self.body_mass <= 200.0):
            raise ValueError(f"body_mass must be within 30..200 kg, got {self.body_mass!r}")
        if self.trace is not None and not isinstance(self.trace, str):
            raise ValueError(f"trace must be the path of a sprint-trace CSV, got {self.trace!r}")
        if self.motion is not None and not isinstance(self.motion, str):
            raise ValueError(f"motion must be the path of a BVH file, got {self.motion!r}")
        if self.motion_cadence not in ("sprint", "file"):
            raise ValueError(f"motion_cadence must be 'sprint' or 'file', got {self.motion_cadence!r}")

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
        if self.body_mass == 75.0:
            del d["body_mass"]  # likewise
        from .trace import trace_digest

        for name in ("trace", "motion"):  # likewise; a file's key holds its content, not only its path
            if d[name] is None:
                del d[name]
            else:
                d[f"{name}_digest"] = trace_digest(d[name])
        if self.motion is None:
            del d["motion_cadence"]
        d["tele15"] = {k: v for k, v in self.tele15.to_dict().items() if k != "rosette"}   # that is ``scan``
        # The original models' configurations keep the dictionary (and key) they always had.
        for name, legacy in LEGACY_MODELS.items():
            if d[name] == legacy:
                del d[name]
        if self.scan_model == "rosette":
            del d["tele15"]
        if self.body_model == "rigid":
            del d["build"], d["clothing"]
        if self.returns_model == "basic":
            del d["returns"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SimConfig":
        d = dict(d)
        d.pop("trace_digest", None)
        d.pop("motion_digest", None)
        scene = dict(d.pop("scene", {}))
        if "objects" in scene:
            scene["objects"] = tuple(tuple(o) for o in scene["objects"])
        if "poles" in scene:
            scene["poles"] = tuple(tuple(p) for p in scene["poles"])
        if "people" in scene:
            scene["people"] = tuple(scene["people"])
        for name, legacy in LEGACY_MODELS.items():
            d.setdefault(name, legacy)   # written before the model fields existed
        extra = {}
        if "tele15" in d:
            t = dict(d.pop("tele15"))
            t.pop("rosette", None)
            extra["tele15"] = Tele15Pattern(**t)
        if "returns" in d:
            extra["returns"] = ReturnsParams(**d.pop("returns"))
        return cls(sprint=SprintParams(**d.pop("sprint", {})), sensor=SensorParams(**d.pop("sensor", {})),
                   scan=ScanPattern(**d.pop("scan", {})), scene=SceneParams(**scene), **extra, **d)

    @property
    def scan_pattern(self):
        """The scan pattern the simulation fires: the rosette, or the Tele-15 density model."""
        if self.scan_model == "tele15":
            return replace(self.tele15, rosette=self.scan)
        return self.scan

    def key(self) -> str:
        what = {"version": SIM_VERSION, "config": self.to_dict()}
        if self.motion is not None:     # a file-driven run's key follows how its truth is made
            what["motion_truth"] = MOTION_TRUTH_VERSION
        blob = json.dumps(what, sort_keys=True)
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
