"""The registry of what the chain can apply to a frame: one entry a method, read by the
pipeline, the live job, the CLI, the tables and the report (a new method plugs in here).

An entry's ``apply(w, idx)`` takes a ``MethodInput`` (frames, SOR masks, cleaned points,
times, the motion estimate, the configuration) and the positions of the frames wanted, and returns
a ``MethodOutput``: the file path asks for every frame, the live job for those of its
window not yet emitted.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import filters
from .deskew import deskew_frames
from .head import head_track, lateral_vertical_thresholds
from .motion import centroid_track


@dataclass
class MethodInput:
    """What a method's ``apply`` (``methods.Method``) works on: the frames as given (float64), their
    SOR masks and cleaned points, per-point times (None where absent), reference times, the
    motion estimate and the chain's configuration."""

    frames: list
    masks: list
    cleaned: list
    times: list
    t_ref: np.ndarray
    estimate: object             # a pipeline.MotionEstimate
    config: object               # the ChainConfig


@dataclass
class MethodOutput:
    frames: list                 # the output points of the frames asked for
    kept: list                   # indices into each input frame
    r_t: np.ndarray              # the parameters the method applied, for the frames asked for
    y_t: np.ndarray
    z_t: np.ndarray
    timings: dict = field(default_factory=dict)


def deskew_window(w: MethodInput):
    """Deskew (``sprintblur.deskew``) of every frame of ``w``, SOR-cleaned, by its points' times."""
    c = w.config
    return deskew_frames(w.cleaned, [t[m] for t, m in zip(w.times, w.masks)], w.t_ref, form=c.deskew_track,
                         window=c.deskew_window, degree=c.deskew_degree, limbs=c.deskew_limbs,
                         flow_radius=c.deskew_flow_radius, flow_iterations=c.deskew_flow_iterations,
                         flow_cell=c.deskew_flow_cell, threads=c.threads)


def deskewed_parameters(desk, config):
    """r_t, y_t, z_t of the proposed correction applied after compensation: r_t is what the
    limbs still move in one frame (median residual speed times the frame's duration), never
    below ``deskew_r_floor``; y_t, z_t come from the head track of the compensated frames."""
    speed = np.array([float(np.median(np.linalg.norm(u, axis=1))) if len(u) else 0.0 for u in desk.residual])
    r_t = np.maximum(config.r_scale * speed * config.frame_duration, config.deskew_r_floor)
    return (r_t, *compensated_thresholds(desk.frames, config))


def compensated_thresholds(frames, config):
    """y_t, z_t of the proposed correction from the head track of frames already compensated."""
    cen = centroid_track(frames)
    head = head_track(frames, cen, config.head_min_height, config.head_radius)
    return lateral_vertical_thresholds(head, config.smoothing_window, config.threshold_floor)


def _output(frames, kept, w, idx, r_t=None, y_t=None, z_t=None, timings=None):
    e = w.estimate
    return MethodOutput(frames, kept, (e.r_t if r_t is None else r_t)[idx], (e.y_t if y_t is None else y_t)[idx],
                        (e.z_t if z_t is None else z_t)[idx], timings or {})


def _original(w, idx):
    return _output([w.frames[i] for i in idx], [np.arange(w.frames[i].shape[0]) for i in idx], w, idx)


def _sor_only(w, idx):
    return _output([w.cleaned[i] for i in idx], [np.flatnonzero(w.masks[i]) for i in idx], w, idx)


def _corrected(w, idx, limited: bool):
    """The centroid inside the sphere r_t (the previous method), limited by y_t, z_t (proposed)."""
    e = w.estimate
    inf = np.full(len(idx), np.inf)
    y_t, z_t = (e.y_t[idx], e.z_t[idx]) if limited else (inf, inf)
    out = filters.correct_frames([w.cleaned[i] for i in idx], e.r_t[idx], y_t, z_t, threads=w.config.threads)
    return _output(out, [np.flatnonzero(w.masks[i]) for i in idx], w, idx)


def _deskewed(w, idx, then_proposed: bool):
    t0 = time.perf_counter()
    desk = deskew_window(w)
    timings = {"deskew": time.perf_counter() - t0}
    out, params = desk.frames, (None, None, None)
    if then_proposed:
        t0 = time.perf_counter()
        params = deskewed_parameters(desk, w.config)
        timings["estimate_deskewed"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = filters.correct_frames(out, *params, threads=w.config.threads)
        timings["correct"] = time.perf_counter() - t0
    return _output([out[i] for i in idx], [np.flatnonzero(w.masks[i]) for i in idx], w, idx, *params, timings)


def _skeletal(w, idx, then_proposed: bool):
    """Every point carried to its frame's reference time by its segment of the skeleton fitted
    to the window's points at their own times (``sprintblur.skeleton``); then, for
    "skeleton+proposed", the proposed correction with r_t at ``deskew_r_floor`` (what is left
    moving is the sensor's noise and the model's misfit, not a frame's motion)."""
    from .skeleton.carry import carry
    from .skeleton.tracker import fit_skeleton

    t0 = time.perf_counter()
    pts = list(w.cleaned)
    tim = [t[m] for t, m in zip(w.times, w.masks)]
    count = np.array([len(p) for p in pts])
    frame = np.repeat(np.arange(len(pts)), count)
    allp, allt = np.concatenate(pts), np.concatenate(tim)
    fitted = fit_skeleton(allp, allt, frame=frame, t_ref=w.t_ref)[0]
    moved = carry(fitted, allp, allt, w.t_ref[frame])
    start = np.concatenate([[0], np.cumsum(count)])
    out = [moved[start[i]:start[i + 1]] for i in range(len(pts))]
    timings = {"skeleton": time.perf_counter() - t0}
    params = (None, None, None)
    if then_proposed:
        c = w.config
        t0 = time.perf_counter()
        params = (np.full(len(out), c.deskew_r_floor), *compensated_thresholds(out, c))
        timings["estimate_deskewed"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = filters.correct_frames(out, *params, threads=c.threads)
        timings["correct"] = time.perf_counter() - t0
    return _output([out[i] for i in idx], [np.flatnonzero(w.masks[i]) for i in idx], w, idx, *params, timings)


@dataclass(frozen=True)
class Method:
    name: str            # what the API and the CLI take
    label: str           # short, for table rows
    title: str           # longer, for figure rows and the report
    stages: tuple        # the chain's stages it uses (its own cost is theirs)
    needs_times: bool    # needs per-point time (Frame objects with times)
    from_paper: bool     # one of the paper's three columns (original, previous, proposed) or its SOR
    apply: Callable      # (MethodInput, positions) -> MethodOutput
    in_figures: bool = False  # a row of the report's side/rear/front views (Figs. 7-9 and beyond)


_ALL = (
    Method("none", "Original", "Original data", ("split",), False, True, _original, in_figures=True),
    Method("sor", "SOR only", "SOR only", ("split", "sor"), False, True, _sor_only),
    Method("previous", "Previous [12]", "Previous method [12]", ("split", "sor", "estimate", "correct"), False, True,
           lambda w, idx: _corrected(w, idx, limited=False), in_figures=True),
    Method("proposed", "Proposed", "Proposed correction", ("split", "sor", "estimate", "correct"), False, True,
           lambda w, idx: _corrected(w, idx, limited=True), in_figures=True),
    Method("deskew", "Deskew", "Deskew (per-point time)", ("split", "sor", "deskew"), True, False,
           lambda w, idx: _deskewed(w, idx, then_proposed=False), in_figures=True),
    Method("skeleton", "Skeleton", "Skeleton deskew (per-point time, per segment)", ("split", "sor", "skeleton"), True,
           False, lambda w, idx: _skeletal(w, idx, then_proposed=False), in_figures=True),
    Method("deskew+proposed", "Deskew + proposed", "Deskew + proposed",
           ("split", "sor", "deskew", "estimate_deskewed", "correct"), True, False,
           lambda w, idx: _deskewed(w, idx, then_proposed=True)),
    Method("skeleton+proposed", "Skeleton + proposed", "Skeleton + proposed",
           ("split", "sor", "skeleton", "estimate_deskewed", "correct"), True, False,
           lambda w, idx: _skeletal(w, idx, then_proposed=True)),
)

REGISTRY = {m.name: m for m in _ALL}
METHODS = tuple(REGISTRY)                       # every method, in table order
PAPER_METHODS = tuple(m.name for m in _ALL if m.from_paper)
DESKEW_METHODS = tuple(m.name for m in _ALL if m.needs_times)
# The rows of the report's views figure: the paper's three (Figs. 7-9) and the methods since
# (a new method joins with in_figures=True).
FIGURE_METHODS = tuple(m.name for m in _ALL if m.in_figures)


def method(name: str) -> Method:
    """The registry entry of ``name``, or a ValueError listing the methods."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"method must be one of {METHODS}, got {name!r}") from None


def parse_methods(text_or_list) -> tuple:
    """'none,proposed' or a sequence -> a checked tuple of method names, in the order given."""
    items = [s.strip() for s in text_or_list.split(",")] if isinstance(text_or_list, str) else list(text_or_list)
    items = [s for s in items if s]
    if not items:
        raise ValueError("no method given")
    for name in items:
        method(name)
    if len(set(items)) != len(items):
        raise ValueError(f"a method is named twice in {items}")
    return tuple(items)
