"""A simulated recording: the points a Tele-15 reports, with their ground truth.

On disk a recording is a real LVX v1.1 file (``recording.lvx``: Tele-15, data type 2,
50 ms frames, package timestamps in ns) and a sidecar (``recording.truth.npz``) holding
the labels, ground truth and metadata. The LVX file alone is what a real sensor would
have written; the sidecar maps its returns (points other than (0, 0, 0)) to the truth.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io.lvx import DeviceInfo, write_lvx
from ..io.atomic import atomic_open
from ..io.read import read
from .body import SEGMENTS
from .cache import recording_dir
from .config import FRAME_DURATION_S, SIM_VERSION, SimConfig
from .joints import JOINT_NAMES, joint_positions
from .metrics import FrameTruth, frame_metrics
from .scan_pattern import POINT_PERIOD_NS, POINTS_PER_PACKAGE
from .simulator import LABELS, RUNNER, simulate_arrays, sprint_truth

LVX_NAME = "recording.lvx"
SIDECAR_NAME = "recording.truth.npz"
# Package timestamps count from the sensor's power-on (timestamp type 0); the recording
# starts a while after it, as a real one would.
TIMESTAMP_BASE_NS = 12_500_000_000
FRAME_NS = int(round(FRAME_DURATION_S * 1e9))
_SPRINT_TRUTH = ("reference_t", "reference_position", "reference_velocity", "contacts", "onset")


@dataclass(repr=False)
class Recording:
    """Returns of a simulated run, in the sensor's frame, with ground truth.

    points (N, 3) sensor frame, metres (millimetre steps, as a Livox reports them);
    times (N,) seconds from the first package; labels (N,) codes into ``LABELS``
    (runner, ground, background, stray; with the extraction returns model also mixed and
    ghost); truth (N, 3) track axes, NaN except for runner
    points: the body-surface point hit, carried to the reference time (middle) of the
    point's frame; frame (N,); per frame: t_ref, surfaces (F, S, 3) true body surface at
    t_ref, surface_visible (F, S), pelvis and head_top positions, runner speed.
    """

    config: SimConfig
    points: np.ndarray
    times: np.ndarray
    reflectivity: np.ndarray
    tag: np.ndarray
    labels: np.ndarray
    truth: np.ndarray
    segment: np.ndarray
    mixed: np.ndarray
    stream_index: np.ndarray
    n_packages: int
    t_ref: np.ndarray
    surfaces: np.ndarray
    surface_visible: np.ndarray
    surface_segment: np.ndarray
    pelvis: np.ndarray
    head_top: np.ndarray
    velocity: np.ndarray
    generation_seconds: float = float("nan")
    lvx_path: str | None = None
    metadata: dict = field(default_factory=dict)   # config, mounting pose, labels, axes, timing
    # Sprint-analysis truth (``simulator.sprint_truth``): the body reference every 10 ms
    # (recording seconds, track axes, speed) and every foot contact, one row each:
    # index, foot (0 left, 1 right), touchdown, toe-off (recording s), contact x, y, z.
    reference_t: np.ndarray | None = None
    reference_position: np.ndarray | None = None
    reference_velocity: np.ndarray | None = None
    contacts: np.ndarray | None = None
    onset: float = 0.0             # recording time of the first movement (s)
    # The 15 joint centres (``joints.JOINT_NAMES``) at each frame's reference time (F, 15, 3).
    joints: np.ndarray | None = None

    LABELS = LABELS
    joint_names = JOINT_NAMES

    def __post_init__(self):
        if self.contacts is None:   # an older sidecar: the truth follows from the configuration
            self._set_sprint_truth(sprint_truth(self.config))
        if self.joints is None:
            self.joints = self.joints_at(self.t_ref)

    def joints_at(self, t) -> np.ndarray:
        """The 15 joint centres (track axes) at recording time ``t`` (s): (15, 3), or (M, 15, 3)
        for M times; a ValueError for a time outside the run."""
        tt = np.asarray(t, dtype=np.float64)
        flat = np.atleast_1d(tt)
        if not np.isfinite(flat).all() or flat.min() < 0.0 or flat.max() > self.config.duration:
            raise ValueError(f"joint times must be within the run, 0 to {self.config.duration:g} s")
        world = getattr(self, "_world", None)
        if world is None:
            from .simulator import World

            world = self._world = World(self.config, scene=False)
        rot, pos = world.kin.pose(world.sprint_time(flat))
        out = joint_positions(world.body, rot, pos)
        return out[0] if tt.ndim == 0 else out

    def _set_sprint_truth(self, truth: dict) -> None:
        self.reference_t = np.asarray(truth["reference_t"], dtype=np.float64)
        self.reference_position = np.asarray(truth["reference_position"], dtype=np.float64)
        self.reference_velocity = np.asarray(truth["reference_velocity"], dtype=np.float64)
        self.contacts = np.asarray(truth["contacts"], dtype=np.float64).reshape(-1, 7)
        self.onset = float(truth["onset"])

    def __repr__(self) -> str:
        c = self.runner_counts()
        h = max(self.n_frames // 2, 1)
        return (f"Recording({self.n_frames} frames, {len(self.points)} returns, runner points per frame "
                f"{c[:h].mean():.0f} / {c[h:].mean() if self.n_frames > 1 else float('nan'):.0f} (first / second half), "
                f"seed {self.config.seed}, key {self.config.key()})")

    # ---- basic views -----------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return len(self.t_ref)

    @property
    def frame(self) -> np.ndarray:
        t_ns = self.stream_index.astype(np.int64) * POINT_PERIOD_NS
        return t_ns // FRAME_NS

    @property
    def mounting(self) -> dict:
        s = self.config.sensor
        return {"x": s.x, "y": s.y, "z": s.z, "roll": s.roll, "pitch": s.pitch, "yaw": s.yaw,
                "convention": "p_track = Rz(yaw) Ry(pitch) Rx(roll) p_sensor + (x, y, z); degrees, metres"}

    def points_track(self) -> np.ndarray:
        """Points in track axes: x running direction, y left, z up, origin at the start line
        on the ground, on the lane centre."""
        return self.config.sensor.to_track(self.points)

    def label_mask(self, name: str) -> np.ndarray:
        if name not in LABELS:
            raise ValueError(f"unknown label {name!r}; labels are {LABELS}")
        return self.labels == LABELS.index(name)

    def frame_mask(self, k: int) -> np.ndarray:
        self._check_frame(k)
        return self.frame == k

    def _check_frame(self, k):
        if not (0 <= int(k) < self.n_frames):
            raise ValueError(f"frame {k} out of range 0..{self.n_frames - 1}")

    def runner_counts(self) -> np.ndarray:
        """Points on the runner per frame."""
        f = self.frame[self.labels == RUNNER]
        return np.bincount(f, minlength=self.n_frames)[: self.n_frames]

    def runner_region_mask(self, margin: float = 0.3) -> np.ndarray:
        """What an ideal extraction of the runner keeps: the runner's points and every other
        non-ground point within ``margin`` of one of them in the same frame (the stray and
        mixed returns around the body that outlier removal is for). With the extraction
        returns model, also the ground returns under the feet: within
        ``config.returns.foot_ground`` of a runner point less than 0.15 m above the track."""
        from scipy.spatial import cKDTree

        if not (margin >= 0):
            raise ValueError("margin must be >= 0")
        p = self.points_track()
        frame = self.frame
        out = self.labels == RUNNER
        runner = out.copy()
        others = np.flatnonzero((self.labels != RUNNER) & (self.labels != LABELS.index("ground")))
        if margin > 0 and len(others):
            fr_o = frame[others]
            for k in np.unique(fr_o):
                run = np.flatnonzero(runner & (frame == k))
                cand = others[fr_o == k]
                if len(run) == 0:
                    continue
                d, _ = cKDTree(p[run]).query(p[cand], distance_upper_bound=margin)
                out[cand[np.isfinite(d)]] = True
        foot = self.config.returns.foot_ground if self.config.returns_model == "extraction" else 0.0
        if foot > 0:
            ground = np.flatnonzero(self.labels == LABELS.index("ground"))
            low = runner & (p[:, 2] < 0.15)
            fr_g = frame[ground]
            for k in np.unique(frame[low]):
                run = np.flatnonzero(low & (frame == k))
                cand = ground[fr_g == k]
                if len(cand) == 0:
                    continue
                d, _ = cKDTree(p[run]).query(p[cand], distance_upper_bound=foot)
                out[cand[np.isfinite(d)]] = True
        return out

    def frame_truth(self, k: int, runner_only: bool = True, mask=None) -> FrameTruth:
        """Ground truth of frame k; its input points are the frame's runner points (in
        stream order) if ``runner_only``, else all of the frame's points; or the frame's
        points selected by ``mask`` (over all points) if given."""
        m = self.frame_mask(k)
        if mask is not None:
            m &= np.asarray(mask, dtype=bool)
        elif runner_only:
            m &= self.labels == RUNNER
        return FrameTruth(index=int(k), t_ref=float(self.t_ref[k]), truth=self.truth[m], label=self.labels[m],
                          surface=self.surfaces[k].astype(np.float64), visible=self.surface_visible[k])

    def frame_points(self, k: int, runner_only: bool = True, track: bool = True, mask=None):
        """(points, times) of frame k, runner points only by default (or those selected by
        ``mask``), in track axes unless ``track`` is False."""
        m = self.frame_mask(k)
        if mask is not None:
            m &= np.asarray(mask, dtype=bool)
        elif runner_only:
            m &= self.labels == RUNNER
        p = self.points[m]
        return (self.config.sensor.to_track(p) if track else p), self.times[m]

    def raw_metrics(self, k: int) -> dict:
        """Metrics of frame k's raw runner points (no correction)."""
        p, _ = self.frame_points(k)
        return frame_metrics(p, self.frame_truth(k))

    # ---- persistence ----------------------------------------------------------------
    def _metadata(self) -> dict:
        md = {
            "format": "sprintblur simulated recording",
            "sim_version": SIM_VERSION,
            "config": self.config.to_dict(),
            "config_key": self.config.key(),
            "labels": list(LABELS),
            "segments": list(SEGMENTS),
            "mounting": self.mounting,
            "frame_duration_s": FRAME_DURATION_S,
            "reference_time": "middle of each 50 ms frame",
            "timestamp_base_ns": TIMESTAMP_BASE_NS,
            "point_period_ns": POINT_PERIOD_NS,
            "points_per_package": POINTS_PER_PACKAGE,
            "n_packages": int(self.n_packages),
            "axes": "sensor frame in the LVX file (x optical axis, y left, z up); truth and surfaces in "
                    "track axes (x running direction, y left, z up, origin at the start line on the ground)",
            "generation_seconds": self.generation_seconds,
            "generation_cpu_seconds": self.metadata.get("generation_cpu_seconds", float("nan")),
        }
        return md

    def save(self, directory, overwrite: bool = False) -> Path:
        """Write ``recording.lvx`` and ``recording.truth.npz`` into ``directory``."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        lvx = d / LVX_NAME
        side = d / SIDECAR_NAME
        for p in (lvx, side):
            if p.exists() and not overwrite:
                raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
        n = self.n_packages * POINTS_PER_PACKAGE
        mm = np.zeros((n, 3), dtype=np.int64)
        refl = np.zeros(n, dtype=np.uint8)
        tag = np.zeros(n, dtype=np.uint8)
        mm[self.stream_index] = np.round(self.points * 1000.0).astype(np.int64)
        refl[self.stream_index] = self.reflectivity
        tag[self.stream_index] = self.tag
        ts = TIMESTAMP_BASE_NS + np.arange(self.n_packages, dtype=np.int64) * POINT_PERIOD_NS * POINTS_PER_PACKAGE
        s = self.config.sensor
        dev = DeviceInfo(lidar_sn="0TFDH5SIM000001", device_type=2, extrinsic_enable=0,
                         roll=s.roll, pitch=s.pitch, yaw=s.yaw, x=s.x, y=s.y, z=s.z)
        write_lvx(lvx, mm, refl, tag, ts, device=dev, frame_duration_ms=50, overwrite=overwrite)
        runner = np.flatnonzero(np.all(np.isfinite(self.truth), axis=1))
        arrays = {
            "stream_index": self.stream_index.astype(np.int64), "labels": self.labels.astype(np.uint8),
            "segment": self.segment.astype(np.int8), "mixed": self.mixed,
            "truth_index": runner.astype(np.int64), "truth": self.truth[runner],
            "t_ref": self.t_ref, "surfaces": self.surfaces.astype(np.float32),
            "surface_visible": self.surface_visible, "surface_segment": self.surface_segment,
            "pelvis": self.pelvis, "head_top": self.head_top, "velocity": self.velocity,
            "reference_t": self.reference_t, "reference_position": self.reference_position,
            "reference_velocity": self.reference_velocity, "contacts": self.contacts,
            "onset": np.float64(self.onset), "joints": self.joints,
            "metadata_json": np.array(json.dumps(self._metadata())),
        }
        with atomic_open(side, "wb", overwrite=overwrite) as f:
            np.savez_compressed(f, **arrays)
        self.lvx_path = str(lvx)
        return d

    @classmethod
    def load(cls, path) -> "Recording":
        """Load from a directory holding both files, or from the LVX file (sidecar beside it)."""
        p = Path(path)
        if p.is_dir():
            lvx, side = p / LVX_NAME, p / SIDECAR_NAME
        else:
            lvx = p
            side = p.with_name(p.name[:-4] + ".truth.npz") if p.name.endswith(".lvx") else p.with_suffix(".truth.npz")
        if not lvx.exists():
            raise ValueError(f"no LVX file at {lvx}")
        if not side.exists():
            raise ValueError(f"no ground-truth sidecar at {side}")
        lf = read(lvx, format="lvx")
        with np.load(side, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        md = json.loads(str(a["metadata_json"]))
        if md.get("sim_version") != SIM_VERSION:
            raise ValueError(f"{side}: simulation version {md.get('sim_version')} (this code reads {SIM_VERSION})")
        cfg = SimConfig.from_dict(md["config"])
        n_pk = int(md["n_packages"])
        if lf.metadata["n_packages"] != n_pk or len(lf.points) != n_pk * POINTS_PER_PACKAGE:
            raise ValueError(f"{lvx}: {lf.metadata['n_packages']} packages, the sidecar expects {n_pk}")
        si = a["stream_index"]
        valid = np.any(lf.points != 0.0, axis=1)
        if valid.sum() != len(si) or not np.all(valid[si]):
            raise ValueError(f"{lvx} and {side} do not match (returns differ)")
        truth = np.full((len(si), 3), np.nan)
        truth[a["truth_index"]] = a["truth"]
        t = (lf.time_ns[si] - lf.metadata["time_origin_ns"]) * 1e-9
        sprint = {k: a[k] for k in _SPRINT_TRUTH if k in a}
        if len(sprint) != len(_SPRINT_TRUTH):
            sprint = sprint_truth(cfg)
        return cls(config=cfg, points=lf.points[si], times=t, reflectivity=lf.reflectivity[si], tag=lf.tag[si],
                   labels=a["labels"], truth=truth, segment=a["segment"], mixed=a["mixed"], stream_index=si,
                   n_packages=n_pk, t_ref=a["t_ref"], surfaces=a["surfaces"], surface_visible=a["surface_visible"],
                   surface_segment=a["surface_segment"], pelvis=a["pelvis"], head_top=a["head_top"],
                   velocity=a["velocity"], generation_seconds=float(md.get("generation_seconds", float("nan"))),
                   lvx_path=str(lvx), metadata=md, reference_t=sprint["reference_t"],
                   reference_position=sprint["reference_position"],
                   reference_velocity=sprint["reference_velocity"], contacts=sprint["contacts"],
                   onset=float(sprint["onset"]), joints=a.get("joints"))


def _from_arrays(cfg: SimConfig, out: dict, seconds: float) -> Recording:
    valid = np.any(out["points_mm"] != 0, axis=1)
    si = np.flatnonzero(valid)
    t = (si * POINT_PERIOD_NS) * 1e-9
    rec = Recording(config=cfg, points=out["points_mm"][si].astype(np.float64) * 1e-3, times=t,
                     reflectivity=out["reflectivity"][si], tag=out["tag"][si], labels=out["label"][si].astype(np.uint8),
                     truth=out["truth"][si], segment=out["segment"][si], mixed=out["mixed"][si], stream_index=si,
                     n_packages=int(out["n_packages"]), t_ref=out["t_ref"], surfaces=out["surfaces"],
                     surface_visible=out["surface_visible"], surface_segment=out["surface_segment"],
                     pelvis=out["pelvis"], head_top=out["head_top"], velocity=out["velocity"],
                     generation_seconds=seconds, reference_t=out["reference_t"],
                     reference_position=out["reference_position"], reference_velocity=out["reference_velocity"],
                     contacts=out["contacts"], onset=float(out["onset"]), joints=out["joints"])
    rec.metadata = rec._metadata()
    return rec


def simulate(config: SimConfig | None = None, *, cache: bool = False, cache_dir=None, **overrides) -> Recording:
    """Simulate a recording of a sprinter seen by a Tele-15.

    ``config`` defaults to ``SimConfig()`` (the paper's setting, 106 frames); keyword
    overrides replace its fields, nested ones with a double underscore, e.g.
    ``simulate(n_frames=10, sprint__v_max=9.0, seed=3)``. With ``cache=True`` the result
    is kept under the cache folder keyed by all parameters and reused.
    """
    cfg = (config if config is not None else SimConfig()).with_overrides(**overrides)
    if cache:
        d = recording_dir(cfg.key(), cache_dir)
        if (d / LVX_NAME).exists() and (d / SIDECAR_NAME).exists():
            try:
                return Recording.load(d)
            except ValueError:
                pass  # a stale or damaged entry: regenerate it below
    t0, c0 = time.perf_counter(), time.process_time()
    out = simulate_arrays(cfg)
    rec = _from_arrays(cfg, out, time.perf_counter() - t0)
    rec.metadata["generation_cpu_seconds"] = time.process_time() - c0
    if cache:
        rec.save(recording_dir(cfg.key(), cache_dir), overwrite=True)
    return rec


def default_recording(cache: bool = True, cache_dir=None) -> Recording:
    """The built-in default recording: 106 frames (5.3 s) from the start, seed 0."""
    return simulate(SimConfig(), cache=cache, cache_dir=cache_dir)
