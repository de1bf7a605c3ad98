"""Parameters of the processing chain, with the paper's values as defaults."""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Optional
from pathlib import Path

from .extraction import ExtractionConfig
from .io.lvx import DeviceInfo
from .livox_sdk.protocol import BROADCAST_PORT, SENSOR_COMMAND_PORT
from .methods import METHODS  # noqa: F401  (re-exported; the registry in methods.py holds them)
from .mounting import Mounting

CURVE_FORMS = ("sprint", "polynomial")
DISPLACEMENT_COMPONENTS = ("x", "3d")
DESKEW_TRACKS = ("sprint", "local")


@dataclass(frozen=True)
class ChainConfig:
    """Everything the chain frames -> SOR -> correction needs; metres and seconds."""

    frame_duration: float = 0.05          # paper, III-B: 50 ms frames
    sor_k: int = 10                       # paper, III-B: k = 10
    sor_std_ratio: float = 2.0            # paper, III-B: l = 2.0
    sor_definition: str = "pcl"           # see statistical_outlier_mask
    curve: str = "sprint"                 # form of the displacement curve (Fig. 2)
    poly_degree: int = 3                  # for curve="polynomial"
    displacement_component: str = "x"     # what r_t follows: |dx| (paper) or the 3-D step
    r_scale: float = 1.0                  # r_t = r_scale * curve(t)
    r_min: float = 0.01                   # floor of r_t: below it the correction is a no-op
    head_min_height: float = 0.2          # head region starts this far above the centroid
    head_radius: float = 0.6              # and lies within this horizontal distance of it
    smoothing_window: int = 5             # moving average over the head's |dy|, |dz| (frames)
    threshold_floor: float = 0.02         # y_t, z_t never below the sensor's 2 cm precision
    drop_sparse_frames: bool = False      # drop frames too small for SOR instead of failing
    threads: int = 0                      # 0 = all cores
    # "deskew": every point moved to its frame's reference time by its own timestamp.
    deskew_track: str = "sprint"          # whole body along x: sprint model + local fit, or local fits only
    deskew_window: int = 3                # local track over frames k - W .. k + W
    deskew_degree: int = 2                # of the local track (2: with acceleration)
    deskew_limbs: bool = True             # then the limbs' residual motion from the neighbouring frames
    deskew_flow_radius: float = 0.15      # neighbourhood matched in the neighbouring frames (m)
    deskew_flow_iterations: int = 1       # mean-shift steps of that match (more did not help)
    deskew_flow_cell: float = 0.075       # match once per cell of this edge (m), pooled over 3x3x3; 0: per point
    deskew_r_floor: float = 0.08          # "deskew+proposed": r_t floor, 4 x the sensor's 2 cm range precision
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        def positive(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

        def nonnegative(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")

        for name in ("frame_duration", "sor_std_ratio", "r_scale", "head_radius", "deskew_flow_radius"):
            positive(name)
        for name in ("r_min", "threshold_floor", "head_min_height", "deskew_r_floor"):
            nonnegative(name)
        for name in ("sor_k", "poly_degree", "smoothing_window", "deskew_window", "deskew_degree",
                     "deskew_flow_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.sor_definition not in ("pcl", "open3d"):
            raise ValueError(f"sor_definition must be 'pcl' or 'open3d', got {self.sor_definition!r}")
        if self.curve not in CURVE_FORMS:
            raise ValueError(f"curve must be one of {CURVE_FORMS}, got {self.curve!r}")
        if self.displacement_component not in DISPLACEMENT_COMPONENTS:
            raise ValueError(f"displacement_component must be one of {DISPLACEMENT_COMPONENTS}, "
                             f"got {self.displacement_component!r}")
        if self.deskew_track not in DESKEW_TRACKS:
            raise ValueError(f"deskew_track must be one of {DESKEW_TRACKS}, got {self.deskew_track!r}")
        if not isinstance(self.deskew_limbs, bool):
            raise ValueError(f"deskew_limbs must be true or false, got {self.deskew_limbs!r}")
        if self.deskew_degree > 4 or self.deskew_flow_iterations > 100:
            raise ValueError("deskew_degree must be 1..4 and deskew_flow_iterations 1..100")
        if not (isinstance(self.deskew_flow_cell, (int, float)) and not isinstance(self.deskew_flow_cell, bool)
                and (self.deskew_flow_cell == 0 or 1e-6 <= self.deskew_flow_cell <= 1e7)):
            raise ValueError(f"deskew_flow_cell must be 0 (per point) or 1e-6..1e7 m, got {self.deskew_flow_cell!r}")
        if self.deskew_flow_radius > 1e7:
            raise ValueError(f"deskew_flow_radius must be <= 1e7 m, got {self.deskew_flow_radius!r}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 0:
            raise ValueError(f"threads must be an integer >= 0, got {self.threads!r}")

    def replace(self, **changes) -> "ChainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("extra")
        return d

    @classmethod
    def from_dict(cls, values: dict) -> "ChainConfig":
        known = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown chain parameter(s): {', '.join(unknown)}")
        return cls(**values)

    @classmethod
    def from_file(cls, path) -> "ChainConfig":
        """Read a JSON file of parameter names and values."""
        path = Path(path)
        try:
            values = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from None
        if not isinstance(values, dict):
            raise ValueError(f"{path}: expected a JSON object of parameters")
        return cls.from_dict(values)


@dataclass(frozen=True)
class StreamConfig:
    """The streaming job's settings (``sprintblur.live``): the chain, the runner's extraction, the
    mounting, the background period and windows, lateness, and the moving window of the chain.

    Until the background is learnt (``background_s``) the ground plane stands for it
    (``ground_clearance``), so frames go out from the first one; ``None`` holds them until the
    model exists. The first frames of a track go out once ``min_frames`` are in: windows shorter
    than the sprint curve needs (4 frames, 3 displacements) take the median displacement."""

    method: str = "proposed"
    chain: ChainConfig = field(default_factory=lambda: ChainConfig(drop_sparse_frames=True))
    extraction: ExtractionConfig = field(default_factory=ExtractionConfig)
    mount: Mounting = field(default_factory=Mounting)
    extract: bool = True
    background_s: float = 1.0
    background_window: float = 0.2
    background_angle_deg: float = 0.25
    lateness_s: float = 0.01
    window_frames: int = 10
    min_frames: int = 2                   # a window this long lets its frames out (under 4: median displacement)
    ground_clearance: Optional[float] = 0.05   # until the scene is learnt, below this is background (None: wait)

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("background_s", "background_window"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.lateness_s) and 0 <= self.lateness_s <= 1):
            raise ValueError(f"lateness_s must be in [0, 1] s, got {self.lateness_s!r}")
        if not (2 <= self.min_frames <= self.window_frames):
            raise ValueError("need 2 <= min_frames <= window_frames")
        if self.ground_clearance is not None and not (
                isinstance(self.ground_clearance, (int, float)) and math.isfinite(self.ground_clearance)
                and abs(self.ground_clearance) <= 10):
            raise ValueError(f"ground_clearance must be None or a height within 10 m, got {self.ground_clearance!r}")


@dataclass
class LiveOptions:
    """The live session's settings (``live.receiver.LiveSession``): where packets arrive and from
    whom, the sensor's handshake, how long, what is written."""

    out_dir: str
    listen: tuple = ("127.0.0.1", 56001)          # where the data packets arrive
    sensor: Optional[str] = None                  # handshake with this sensor (else take what comes)
    sensor_port: int = SENSOR_COMMAND_PORT
    discovery_port: int = BROADCAST_PORT
    discovery_timeout: float = 3.0
    duration: float = 10.0
    idle_stop: Optional[float] = None             # stop this long after the last packet
    frame_format: str = "pcd"
    interval_ns: Optional[int] = None
    device: DeviceInfo = field(default_factory=DeviceInfo)
    status: object = None                         # a stream for the status line (None: stderr)
    status_every: float = 1.0
    drain_every: float = 0.01                     # hand packets to the job at most this often (s)
    allow: tuple = ()                             # hosts whose packets are taken (the sensor's implied)
    max_queue: int = 200_000                      # packets waiting for the job (about 25 s of a Tele-15)
