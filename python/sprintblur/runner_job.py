"""The job behind ``sprintblur correct`` and ``sprintblur report``: a file (or the built-in
recording) -> track axes -> the runner's points -> the chain with one or more methods."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .config import ChainConfig
from .extraction import ExtractionConfig, ExtractionResult, extract_runner
from .mounting import Mounting
from .pipeline import SequenceResult, process_sequence
from .plausibility import PlausibilityLimits, check_track
from .progress import Progress


@dataclass
class JobResult:
    points: np.ndarray                 # runner's points used, track axes
    times: np.ndarray
    results: dict                      # method -> SequenceResult
    extraction: Optional[ExtractionResult] = None
    mounting: Optional[Mounting] = None
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)   # implausible figures let through on request


def run_chain(points_track, times, methods: Sequence[str], config: Optional[ChainConfig] = None,
              extract: bool = True, extraction: Optional[ExtractionConfig] = None,
              t0: Optional[float] = None, n_frames: Optional[int] = None, check_plausible: bool = True,
              limits: Optional[PlausibilityLimits] = None) -> JobResult:
    """Find the runner (unless ``extract`` is False) and run the chain with every method.

    The runner track is checked against what a sprinter can do (``plausibility.check_track``):
    an impossible one is refused with its likely cause, or, with ``check_plausible=False``,
    kept and listed in ``warnings``.
    """
    config = config or ChainConfig()
    pts = np.asarray(points_track, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    _check_times(t, config.frame_duration)
    notes = _gap_notes(t)
    found = None
    with Progress("chain", len(methods) + (1 if extract else 0)) as bar:
        if extract:
            found = extract_runner(pts, t, extraction, config.frame_duration)
            seen = int(np.isfinite(found.centroids[:, 0]).sum())
            notes.append(f"runner found in {seen} of {len(found.frames)} frames, "
                         f"{int(found.mask.sum())} of {len(pts)} points")
            pts, t = pts[found.mask], t[found.mask]
            bar.step("runner extraction")
        if len(pts) == 0:
            raise ValueError("no runner points found: check the mounting pose and the lane box")
        results = {}
        for m in methods:
            results[m] = process_sequence(pts, t, method=m, config=config, t0=t0, n_frames=n_frames)
            bar.step(m)
    first = results[methods[0]] if methods else None
    warnings = check_track(first.params, config.frame_duration, config.r_scale, limits) if first else []
    if warnings and check_plausible:
        raise ValueError("implausible runner track: " + "; ".join(warnings) +
                         " (check_plausible=False / --allow-implausible to go on anyway)")
    return JobResult(pts, t, results, found, notes=notes + [f"warning: {w}" for w in warnings], warnings=warnings)


def _gap_notes(t: np.ndarray, long_gap: float = 1.0) -> list:
    """A note for a pause in the stream: frames are cut around it, but the user should know."""
    if t.size < 2:
        return []
    gaps = np.diff(np.sort(t) if np.any(np.diff(t) < 0) else t)
    i = int(np.argmax(gaps))
    if gaps[i] <= long_gap:
        return []
    return [f"warning: the times jump by {gaps[i]:.6g} s after {float(t[i] - t.min()):.3f} s into the recording "
            f"({int(np.count_nonzero(gaps > long_gap))} gap(s) over {long_gap:g} s): a stray timestamp or a pause "
            f"of the sensor; frames are cut around it"]


def _check_times(t: np.ndarray, frame_duration: float) -> None:
    """Refuse streams whose times cannot be cut into frames, naming the cause."""
    if t.size < 2 or not np.isfinite(t).all():
        return  # the chain's own checks say what is wrong
    span = float(t.max() - t.min())
    if span == 0:
        raise ValueError(f"every point has the same time ({float(t[0]):g} s): the file carries no per-point "
                         f"time, so it cannot be cut into {frame_duration * 1e3:g} ms frames (name the time "
                         f"column with --time-column, or use a recording with per-point times)")
    if span < 2 * frame_duration:
        raise ValueError(f"the recording lasts {span:.4g} s, less than two {frame_duration * 1e3:g} ms frames")


def recording_to_track(recording, mounting: Optional[Mounting] = None, sensor_axes: bool = True):
    """(points in track axes, times, the mounting used) of a PointRecording; the records of beams
    without an echo (Livox writes them as (0, 0, 0), a quarter of a Tele-15 file) are dropped."""
    keep = recording.valid()
    if not keep.all():
        recording = recording.subset(keep)
    if not sensor_axes:
        return recording.points, recording.times, None
    mount = mounting or Mounting.from_device(recording.device) or Mounting()
    return mount.to_track(recording.points), recording.times, mount
