"""The paper's chain on a whole sequence (Fig. 4): frames -> SOR -> motion parameters -> correction.

``method`` picks what is applied to each frame:

* ``"none"``: the original frames;
* ``"sor"``: statistical outlier removal only;
* ``"previous"``: SOR, then the centroid inside the sphere of radius r_t (reference [12]);
* ``"proposed"``: SOR, then the centroid inside the sphere limited by |dy| <= y_t, |dz| <= z_t;
* ``"deskew"``: SOR, then every point moved to its frame's reference time by its own timestamp
  (whole-body track, then the limbs; see ``sprintblur.deskew``). Needs per-point time: Frame
  objects (``sprintblur.frames.Frame``) or ``process_sequence``;
* ``"deskew+proposed"``: "deskew", then the proposed correction with r_t, y_t, z_t estimated
  from the compensated frames (r_t: the limbs' residual motion per frame, floored at
  ``deskew_r_floor``; y_t, z_t: the head track of the compensated frames).

The parameters r_t, y_t, z_t are estimated from the SOR-cleaned frames for every method, so
they can be compared whatever was applied; for "deskew+proposed" the result's parameters are
the ones it applied (from the compensated frames).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from . import filters, methods
from ._validation import as_points
from .config import ChainConfig
from .frames import split_frames
from .methods import METHODS, REGISTRY, method as method_entry
from .head import head_track, lateral_vertical_thresholds
from .motion import (Displacement, DisplacementCurve, centroid_track, fit_displacement_curve, fit_sprint_curve,
                     frame_displacement, radius_per_frame)


# The stages each method depends on (from the registry, for callers that read them here).
METHOD_STAGES = {m.name: m.stages for m in REGISTRY.values()}


@dataclass(frozen=True)
class FrameParameters:
    """Per-frame values of a processed sequence (one entry per frame)."""

    frame_index: np.ndarray
    t_ref: np.ndarray
    r_t: np.ndarray
    y_t: np.ndarray
    z_t: np.ndarray
    n_raw: np.ndarray
    n_sor: np.ndarray
    n_out: np.ndarray
    centroid: np.ndarray   # (F, 3), after SOR
    head: np.ndarray       # (F, 3) head vertex, NaN where none was found

    def as_table(self) -> dict:
        """Columns of plain 1-D arrays, ready for CSV."""
        cols = {k: getattr(self, k) for k in ("frame_index", "t_ref", "r_t", "y_t", "z_t",
                                               "n_raw", "n_sor", "n_out")}
        for a, name in enumerate("xyz"):
            cols[f"centroid_{name}"] = self.centroid[:, a]
            cols[f"head_{name}"] = self.head[:, a]
        return cols


@dataclass
class SequenceResult:
    method: str
    config: ChainConfig
    frames: list               # corrected (N_i, 3) arrays, input dtype
    kept: list                 # per frame: indices into that input frame of the points kept by SOR
    input_frames: list         # the frames as given (Frame objects or arrays)
    params: FrameParameters
    curve: DisplacementCurve
    displacement: Displacement
    timings: dict = field(default_factory=dict)  # stage -> seconds for the whole sequence
    estimate: object = None    # the MotionEstimate of every frame (the frames out may be fewer)

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def seconds_per_frame(self) -> dict:
        n = max(self.n_frames, 1)
        return {k: v / n for k, v in self.timings.items()}

    def method_seconds_per_frame(self) -> float:
        """What the method itself costs a frame: the stages it needs (the chain estimates the
        parameters for every method, so that they can be compared, but "none" uses none)."""
        n = max(self.n_frames, 1)
        return sum(self.timings.get(stage, 0.0) for stage in METHOD_STAGES[self.method]) / n


def process_sequence(points, times, method: str = "proposed", config: Optional[ChainConfig] = None,
                     t0: Optional[float] = None, n_frames: Optional[int] = None,
                     methods: Optional[Sequence[str]] = None):
    """Run the chain on a stream of the runner's points with per-point times (seconds).

    With ``methods`` (a sequence of names) the result is a dict name -> SequenceResult: the
    framing, SOR and the parameter estimate run once and each method applies its correction
    to the same frames (``method`` is then ignored).
    """
    config = config or ChainConfig()
    names = _method_names(method, methods)
    t_start = time.perf_counter()
    # Frames too sparse for SOR are dropped anyway when drop_sparse_frames is set: then empty ones
    # are never made, and a pause in the stream costs nothing (frame indices keep their place).
    frames = split_frames(points, times, config.frame_duration, t0=t0, n_frames=n_frames,
                          keep_empty=not config.drop_sparse_frames)
    split_s = time.perf_counter() - t_start
    results = process_methods(frames, [f.t_ref for f in frames], names, config)
    for r in results.values():
        r.timings = {"split": split_s, **r.timings}
    return results if methods is not None else results[names[0]]


def process_frames(frames: Sequence, t_ref, method: str = "proposed",
                   config: Optional[ChainConfig] = None) -> SequenceResult:
    """Run the chain on frames already cut (Frame objects or (N, 3) arrays) with their times."""
    return process_methods(frames, t_ref, _method_names(method, None), config)[method]


def process_methods(frames: Sequence, t_ref, methods: Sequence[str], config: Optional[ChainConfig] = None,
                    check=None, *, masks: Optional[Sequence] = None, positions=None, moving_window: bool = False,
                    start=None) -> dict:
    """The chain's step over frames already cut, what both feeders call: the file study over the
    whole recording, the live job (``sprintblur.frame_step``) over its last frames. SOR and the
    estimate of r_t, y_t, z_t once, then one correction a method. Returns name -> SequenceResult,
    in the order given.

    ``check``: called with the estimate's ``FrameParameters`` before any method runs (a refusal
    there costs no method's work). ``masks``: each frame's SOR mask, where already computed.
    ``positions``: the frames wanted out (default: all; the estimate still uses every frame).
    ``moving_window``, ``start``: the estimate of a moving window (``estimate_motion``)."""
    config = config or ChainConfig()
    names = _method_names(None, methods)
    prepared = _prepare(frames, t_ref, config, any(method_entry(m).needs_times for m in names), names)
    shared = _shared_stages(prepared, config, masks, moving_window, start)
    if check is not None:
        est, n_sor = shared.estimate, np.array([c.shape[0] for c in shared.cleaned])
        check(FrameParameters(frame_index=prepared.frame_ids, t_ref=prepared.t_ref, r_t=est.r_t, y_t=est.y_t,
                              z_t=est.z_t, n_raw=np.array([d.shape[0] for d, _ in prepared.checked]), n_sor=n_sor,
                              n_out=n_sor, centroid=est.centroids, head=est.head))
    idx = np.arange(len(prepared.checked))
    if positions is not None:
        where = {int(p): i for i, p in enumerate(prepared.positions)}
        idx = np.array([where[int(p)] for p in positions if int(p) in where], dtype=np.int64)
    return {m: _apply(m, prepared, shared, config, idx) for m in names}


def _method_names(method, methods) -> tuple:
    names = (method,) if methods is None else tuple(methods)
    if not names:
        raise ValueError("no method given")
    for m in names:
        if m not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {m!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"a method is named twice in {list(names)}")
    return names


@dataclass
class _Prepared:
    """The frames checked and the sparse ones dropped: what every method starts from."""

    checked: list        # (float64 points, input dtype) per frame
    frames: list         # the frames as given
    times: list          # per-point times per frame (None where a frame has none)
    t_ref: np.ndarray
    frame_ids: np.ndarray
    positions: list      # where each frame kept stands among those given


def _prepare(frames, t_ref, config: ChainConfig, need_times: bool, names) -> _Prepared:
    arrays = [np.asarray(getattr(f, "points", f)) for f in frames]
    t_ref = np.asarray(t_ref, dtype=np.float64)
    if t_ref.shape != (len(arrays),):
        raise ValueError(f"need one reference time per frame ({len(arrays)}), got shape {t_ref.shape}")
    if not np.isfinite(t_ref).all():
        raise ValueError("frame reference times contain NaN or inf")
    if np.any(np.diff(t_ref) <= 0):
        raise ValueError("frame reference times must be strictly increasing")
    checked = [as_points(a, f"frame {i}") for i, a in enumerate(arrays)]
    frame_ids = np.asarray([getattr(f, "index", i) for i, f in enumerate(frames)])
    times = [getattr(f, "times", None) for f in frames]
    if need_times:
        timed = next(m for m in names if method_entry(m).needs_times)
        missing = [i for i, t in enumerate(times) if t is None]
        if missing:
            raise ValueError(f"method {timed!r} needs per-point time: frame {missing[0]} has none (pass "
                             "sprintblur.frames.Frame objects with times, or use process_sequence with a "
                             "format that records per-point time)")
        times = [np.asarray(t) for t in times]
        for i, (t, (d, _)) in enumerate(zip(times, checked)):
            if t.shape != (d.shape[0],):
                raise ValueError(f"frame {i}: {d.shape[0]} points but times of shape {t.shape}")

    need = sor_min_points(config)
    sparse = [i for i, (d, _) in enumerate(checked) if d.shape[0] < need]
    frames = list(frames)
    keep_frames = list(range(len(checked)))
    if sparse:
        if not config.drop_sparse_frames:
            shown = ", ".join(str(int(frame_ids[i])) for i in sparse[:10])
            more = "" if len(sparse) <= 10 else f" and {len(sparse) - 10} more"
            raise ValueError(f"{len(sparse)} frame(s) have fewer than {need} points, too few for SOR with "
                             f"k = {config.sor_k} (frames {shown}{more}); set drop_sparse_frames=True to skip them")
        dropped = set(sparse)
        keep_frames = [i for i in range(len(checked)) if i not in dropped]
        checked = [checked[i] for i in keep_frames]
        frames = [frames[i] for i in keep_frames]
        times = [times[i] for i in keep_frames]
        t_ref = t_ref[keep_frames]
        frame_ids = frame_ids[keep_frames]
    if len(checked) < 2:
        raise ValueError(f"the chain needs at least two frames with points, got {len(checked)}")
    return _Prepared(checked, frames, times, t_ref, frame_ids, keep_frames)


def sor_min_points(config: ChainConfig) -> int:
    """The fewest points a frame needs for SOR with the configuration's k (PCL's definition counts
    the point itself among its k + 1 nearest)."""
    return config.sor_k + 1 if config.sor_definition == "pcl" else max(config.sor_k, 2)


@dataclass
class MotionEstimate:
    """r_t, y_t, z_t of a run of SOR-cleaned frames and what they come from."""

    centroids: np.ndarray
    displacement: Displacement
    curve: Optional[DisplacementCurve]     # None where the curve could not be fitted (fallback)
    r_t: np.ndarray
    head: np.ndarray
    y_t: np.ndarray
    z_t: np.ndarray


def estimate_motion(cleaned, t_ref, config: ChainConfig, *, moving_window: bool = False,
                    start=None) -> MotionEstimate:
    """The motion parameters of SOR-cleaned frames (paper, III-A): r_t from the curve fitted to the
    centroid's displacement per frame, y_t and z_t from the smoothed head track. The file path fits
    over the whole recording from a cold start. The live job (``moving_window``) fits over its last
    frames, the sprint curve from ``start`` (the last window's parameters); where no curve fits, r_t
    is the median displacement instead (``curve`` None), as a stream cannot stop for one window."""
    centroids = centroid_track(cleaned)
    displacement = frame_displacement(centroids, t_ref)
    comp = displacement.component(config.displacement_component)
    if not moving_window:
        curve = fit_displacement_curve(displacement.t, comp, config.curve, config.frame_duration, config.poly_degree)
        r_t = radius_per_frame(curve, t_ref, config.r_scale, config.r_min)
    else:
        try:
            if config.curve == "sprint":
                curve = fit_sprint_curve(displacement.t, comp, config.frame_duration, start)
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    curve = fit_displacement_curve(displacement.t, comp, config.curve, config.frame_duration,
                                                   config.poly_degree)
            r_t = radius_per_frame(curve, t_ref, config.r_scale, config.r_min)
        except ValueError:
            curve = None
            r_t = np.full(len(cleaned), max(config.r_scale * float(np.median(comp)), config.r_min))
    head = head_track(cleaned, centroids, config.head_min_height, config.head_radius)
    y_t, z_t = lateral_vertical_thresholds(head, config.smoothing_window, config.threshold_floor)
    return MotionEstimate(centroids, displacement, curve, r_t, head, y_t, z_t)


@dataclass
class _Shared:
    """SOR and the motion estimate, computed once for every method of a sequence."""

    masks: list
    cleaned: list
    estimate: MotionEstimate
    timings: dict


def _shared_stages(prep: _Prepared, config: ChainConfig, masks=None, moving_window=False, start=None) -> _Shared:
    timings = {}
    t0 = time.perf_counter()
    if masks is None:
        masks = filters.statistical_outlier_masks([d for d, _ in prep.checked], config.sor_k, config.sor_std_ratio,
                                                  config.sor_definition, threads=config.threads)
    else:
        masks = [np.asarray(masks[i], dtype=bool) for i in prep.positions]
        for i, (m, (d, _)) in enumerate(zip(masks, prep.checked)):
            if m.shape != (d.shape[0],):
                raise ValueError(f"frame {i}: {d.shape[0]} points but an SOR mask of shape {m.shape}")
    timings["sor"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    cleaned = [d[m] for (d, _), m in zip(prep.checked, masks)]
    estimate = estimate_motion(cleaned, prep.t_ref, config, moving_window=moving_window, start=start)
    timings["estimate"] = time.perf_counter() - t0
    return _Shared(masks, cleaned, estimate, timings)


def _apply(method: str, prep: _Prepared, sh: _Shared, config: ChainConfig, idx: np.ndarray) -> SequenceResult:
    """One method's output frames (those at ``idx``) from the shared stages, by its registry entry."""
    est = sh.estimate
    w = methods.MethodInput([d for d, _ in prep.checked], sh.masks, sh.cleaned, prep.times, prep.t_ref, est, config)
    t0 = time.perf_counter()
    res = method_entry(method).apply(w, idx)
    timings = dict(sh.timings)
    timings.update(res.timings or {"correct": time.perf_counter() - t0})
    out = [o.astype(prep.checked[i][1], copy=False) for o, i in zip(res.frames, idx)]
    params = FrameParameters(
        frame_index=prep.frame_ids[idx], t_ref=prep.t_ref[idx], r_t=res.r_t, y_t=res.y_t, z_t=res.z_t,
        n_raw=np.array([prep.checked[i][0].shape[0] for i in idx], dtype=np.int64),
        n_sor=np.array([sh.cleaned[i].shape[0] for i in idx], dtype=np.int64),
        n_out=np.array([o.shape[0] for o in out], dtype=np.int64), centroid=est.centroids[idx], head=est.head[idx])
    return SequenceResult(method, config, out, res.kept, [prep.frames[i] for i in idx], params, est.curve,
                          est.displacement, timings, est)
