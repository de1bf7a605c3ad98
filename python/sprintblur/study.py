"""The study, written once: a recording -> the runner's points (a named selection) -> the chain
with every method (framing, SOR and the estimate once) -> geometry against the truth ->
recognition. ``sprintblur demo``, ``correct``, ``report``, ``evaluate`` and ``simulate
--evaluate`` all go through ``run_study``; they only parse, call and print.

Selections (what the chain is given; every table caption names it):

* ``"labels"``: the simulator's runner labels, a perfect extraction without stray returns;
* ``"region"``: an ideal extraction, the runner plus the stray and mixed returns within
  ``margin`` of it (simulator labels; what outlier removal is for);
* ``"extraction"``: the runner found in the full scene by ``sprintblur.extraction``, what a
  user gets from a file;
* ``"given"``: every point given, the input holding only the runner (``--no-extract``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from .config import ChainConfig
from .frames import Frame
from .methods import METHODS, method as method_entry

SELECTIONS = {
    "labels": "the simulator's runner labels",
    "region": "the runner and the stray returns within {margin:g} m of it (simulator labels)",
    "extraction": "the runner found in the full scene",
    "given": "every point given (the input holds only the runner)",
}
SIMULATOR_SELECTIONS = ("labels", "region")
# The geometric metrics handed to the recognition tables beside each method's accuracy.
TABLE_METRICS = ("mean_error", "p95_error", "chamfer_visible", "depth_error")


@dataclass
class Selection:
    """The runner's points a study gives the chain."""

    name: str
    frames: list                        # Frame objects: track axes, per-point times
    points: np.ndarray                  # every selected point (stream order), track axes
    times: np.ndarray
    mask: Optional[np.ndarray] = None   # over the recording's points (None for "given" and pieces)
    extraction: object = None           # ExtractionResult for "extraction"
    scores: Optional[tuple] = None      # (precision, recall) of an extraction against labels
    margin: float = 0.3
    t_ref: Optional[np.ndarray] = None  # frame reference times, if not the frames' middles

    def reference_times(self) -> np.ndarray:
        return self.t_ref if self.t_ref is not None else np.array([f.t_ref for f in self.frames])

    @property
    def caption(self) -> str:
        return "input: " + SELECTIONS[self.name].format(margin=self.margin)


@dataclass
class Study:
    selection: Selection
    results: dict                        # method -> SequenceResult
    geometry: Optional[dict] = None      # method -> {"per_frame", "summary"} against the truth
    recognition: object = None           # RecognitionResult
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)   # implausible figures let through on request
    mounting: object = None

    # The runner's points the chain was given (track axes) and their times.
    @property
    def points(self) -> np.ndarray:
        return self.selection.points

    @property
    def times(self) -> np.ndarray:
        return self.selection.times

    @property
    def extraction(self):
        return self.selection.extraction

    def metrics(self, keys: Sequence[str] = TABLE_METRICS) -> dict:
        """method -> the run's means of ``keys`` (those the metrics hold)."""
        if not self.geometry:
            return {}
        return {m: {k: g["summary"]["all"][k] for k in keys if k in g["summary"]["all"]}
                for m, g in self.geometry.items()}


def _is_simulated(recording) -> bool:
    return recording is not None and hasattr(recording, "frame_truth") and hasattr(recording, "labels")


@dataclass(frozen=True)
class Source:
    """What a study reads: the stream as pieces of ``(points, times)`` (track axes, seconds, in
    stream order; ``pieces()`` gives a fresh iterator each call), and the simulator's recording
    where the run is simulated (``truth``: its labels and true body surface). A whole array is one
    piece; a file read chunk by chunk is many, and memory then stays bounded."""

    pieces: Callable
    truth: object = None

    @classmethod
    def of(cls, recording=None, *, points=None, times=None, pieces=None) -> "Source":
        """A Source from a simulated recording, points and times, or a pieces callable (one of them)."""
        if sum(x is not None for x in (recording, points, pieces)) != 1:
            raise ValueError("give one of: a recording, points and times, or pieces (not several, not none)")
        if isinstance(recording, Source):
            return recording
        if pieces is not None:
            return cls(pieces)
        if recording is not None:
            if not _is_simulated(recording):
                raise ValueError(f"run_study takes a Source or a simulated recording, not a {type(recording).__name__}")
            pts, t = recording.points_track(), recording.times
            return cls(lambda: iter([(pts, t)]), recording)
        if times is None:
            raise ValueError("points need their times (seconds, one a point)")
        return cls(lambda: iter([(points, times)]))

    def whole(self) -> tuple:
        """Every point and time, concatenated (float64)."""
        parts = [(np.asarray(p, dtype=np.float64), np.asarray(t, dtype=np.float64)) for p, t in self.pieces()]
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return np.zeros((0, 3)), np.zeros(0)
        return np.concatenate([p for p, _ in parts]), np.concatenate([t for _, t in parts])


def select(source, selection: str = "extraction", *, config: Optional[ChainConfig] = None, extraction=None,
           margin: float = 0.3, t0: Optional[float] = None, n_frames: Optional[int] = None) -> Selection:
    """The runner's points of ``source`` (a ``Source``, or a simulated recording) as frames, by
    ``selection``."""
    from .extraction import extract_runner_pieces, precision_recall

    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {tuple(SELECTIONS)}, got {selection!r}")
    config = config or ChainConfig()
    source = Source.of(source)
    rec = source.truth
    if selection in SIMULATOR_SELECTIONS:
        if rec is None:
            raise ValueError(f"selection {selection!r} needs a simulated recording (its labels)")
        return _simulator_selection(rec, selection, margin)
    if selection == "given":
        from .frames import split_frames

        pts, t = source.whole()
        frames = split_frames(pts, t, config.frame_duration, t0=t0, n_frames=n_frames,
                              keep_empty=not config.drop_sparse_frames)
        return Selection("given", frames, pts, t)
    found = extract_runner_pieces(source.pieces, extraction, config.frame_duration, t0=t0, n_frames=n_frames)
    frames = list(found.frames)
    if not config.drop_sparse_frames:
        frames = _up_to_last_sighting(frames)
    held = [f for f in found.frames if len(f.points)]
    pts = np.concatenate([f.points for f in held]) if held else np.zeros((0, 3))
    t = np.concatenate([f.times for f in held]) if held else np.zeros(0)
    mask, scores = None, None
    if rec is not None:
        mask = np.zeros(found.n_points, bool)
        mask[np.concatenate([f.source_indices for f in held]).astype(np.int64) if held else []] = True
        scores = precision_recall(mask, rec.label_mask("runner"))
    return Selection("extraction", frames, pts, t, mask, found, scores)


def _up_to_last_sighting(frames: list) -> list:
    """The frames up to the last one holding runner points: a strict chain then refuses a
    frame without the runner by its number, but not the scene after the runner left."""
    held = [i for i, f in enumerate(frames) if len(f.points)]
    return frames[: held[-1] + 1] if held else []


def _simulator_selection(rec, selection: str, margin: float) -> Selection:
    from .sim.config import FRAME_DURATION_S

    mask = rec.labels == 0 if selection == "labels" else rec.runner_region_mask(margin)
    half = 0.5 * FRAME_DURATION_S
    frames = []
    for k in range(rec.n_frames):
        p, t = rec.frame_points(k, mask=mask)
        t_ref = float(rec.t_ref[k])
        frames.append(Frame(k, t_ref - half, t_ref + half, p, np.asarray(t, dtype=np.float64),
                            np.flatnonzero(rec.frame_mask(k) & mask)))
    # The simulator's own frame times (a frame's middle recomputed from its edges may differ by an ulp).
    return Selection(selection, frames, rec.points_track()[mask], rec.times[mask], mask, margin=margin,
                     t_ref=np.asarray(rec.t_ref, dtype=np.float64))


def run_study(source=None, *, points=None, times=None, pieces=None, methods: Optional[Sequence[str]] = None,
              selection: Optional[str] = None, config: Optional[ChainConfig] = None, extraction=None,
              margin: float = 0.3, t0: Optional[float] = None, n_frames: Optional[int] = None,
              geometry: Optional[bool] = None, check_plausible: bool = True, limits=None,
              recognition: bool = False, repeats: int = 5, seed: int = 0, model=None, classes=None,
              num_points: Optional[int] = None) -> Study:
    """Run the study on a ``Source`` (or what ``Source.of`` takes: a simulated recording,
    ``points``/``times`` in track axes and seconds, or ``pieces``).

    ``selection`` defaults to "extraction". ``geometry`` (default: whenever the source is
    simulated) scores every method against the true body surface. The runner track is checked
    against what a sprinter can do (``plausibility.check_track``) before any method runs: an
    impossible one is refused with its likely cause, or, with ``check_plausible=False``, kept and
    listed in ``warnings``. ``recognition`` classifies every method's frames ``repeats`` times
    (Tables I-III).
    """
    from .pipeline import process_methods
    from .plausibility import check_track
    from .progress import Progress

    config = config or ChainConfig()
    names = tuple(METHODS) if methods is None else tuple(methods)
    for m in names:
        method_entry(m)
    selection = selection or "extraction"
    src = Source.of(source, points=points, times=times, pieces=pieces)
    recording = src.truth
    if geometry is None:
        geometry = recording is not None
    if geometry and recording is None:
        raise ValueError("geometry against the truth needs a simulated recording")
    with Progress("study", 2 + bool(recognition)) as bar:
        sel = select(src, selection, config=config, extraction=extraction, margin=margin, t0=t0, n_frames=n_frames)
        notes = []
        if recording is None:
            notes = _time_notes(sel, config.frame_duration)
        if sel.extraction is not None:
            seen = int(np.isfinite(sel.extraction.centroids[:, 0]).sum())
            notes.append(f"runner found in {seen} of {len(sel.extraction.frames)} frames, "
                         f"{sel.extraction.runner_count} of {sel.extraction.points_seen} points")
        bar.step("selection")
        if not any(len(f.points) for f in sel.frames):
            raise ValueError("no runner points found: check the mounting pose and the lane box")
        warnings = []

        def plausible(params):
            # The runner track and its r_t, y_t, z_t, checked before any method runs.
            warnings.extend(check_track(params, config.frame_duration, config.r_scale, limits))
            if warnings and check_plausible:
                raise ValueError("implausible runner track: " + "; ".join(warnings) +
                                 " (check_plausible=False / --allow-implausible to go on anyway)")

        results = process_methods(sel.frames, sel.reference_times(), names, config, check=plausible)
        bar.step("chain")
        study = Study(sel, results, notes=notes + [f"warning: {w}" for w in warnings], warnings=warnings)
        if geometry:
            study.geometry = {m: score_geometry(recording, r, sel.mask) for m, r in results.items()}
        if recognition:
            study.recognition = recognize(study, repeats=repeats, seed=seed, model=model, classes=classes,
                                          num_points=num_points)
            bar.step("recognition")
    return study


def _time_notes(sel: Selection, frame_duration: float) -> list:
    """A recording's times checked (one that cannot be cut into frames is refused) and a note for a
    pause in it, from the whole stream's times or, for an extraction, from what its pieces said."""
    if sel.extraction is None:
        t = sel.times
        check_times(float(t.min()) if t.size else 0.0, float(t.max()) if t.size else 0.0, t.size, frame_duration)
        return gap_notes(t)
    s = sel.extraction.times
    if s.count:
        check_times(s.first, s.last, s.count, frame_duration)
    return _gap_note(s.largest_gap, s.largest_gap_after, s.long_gaps, s.long_gap)


def score_geometry(rec, result, mask) -> dict:
    """Per-frame metrics of one method's output frames against the simulator's truth, and their
    means over the run and its halves."""
    from .sim.metrics import frame_metrics, summarize

    rows = []
    for i, (pts, kept) in enumerate(zip(result.frames, result.kept)):
        k = int(result.params.frame_index[i])
        truth = rec.frame_truth(k, mask=mask)
        row = frame_metrics(np.asarray(pts, np.float64), truth, index=np.asarray(kept))
        row["frame"] = k
        row["n_non_runner"] = int(np.sum(~np.all(np.isfinite(truth.truth[np.asarray(kept)]), axis=1)))
        rows.append(row)
    return {"per_frame": rows, "summary": summarize(rows)}


def recognize(study: Study, repeats: int = 5, seed: int = 0, model=None, classes=None,
              num_points: Optional[int] = None):
    """Tables I-III of a study: every method's frames classified ``repeats`` times, with the
    method's time per frame and geometric metrics beside its accuracy."""
    from .recognition.evaluate import evaluate_methods

    frames = {m: [np.asarray(f, dtype=np.float64) for f in r.frames] for m, r in study.results.items()}
    seconds = {m: r.method_seconds_per_frame() for m, r in study.results.items()}
    metrics = study.metrics() or None
    result = evaluate_methods(frames, model=model, classes=classes, repeats=repeats, seed=seed, up="z",
                              seconds_per_frame=seconds, metrics=metrics, num_points=num_points)
    result.caption = study.selection.caption
    return result


def gap_notes(t: np.ndarray, long_gap: float = 1.0) -> list:
    """A note for a pause in the stream: frames are cut around it, but the user should know."""
    if t.size < 2:
        return []
    t = np.sort(t) if np.any(np.diff(t) < 0) else t
    gaps = np.diff(t)
    i = int(np.argmax(gaps))
    return _gap_note(float(gaps[i]), float(t[i] - t[0]), int(np.count_nonzero(gaps > long_gap)), long_gap)


def _gap_note(largest: float, after: float, n_long: int, long_gap: float) -> list:
    if largest <= long_gap:
        return []
    return [f"warning: the times jump by {largest:.6g} s after {after:.3f} s into the recording "
            f"({n_long} gap(s) over {long_gap:g} s): a stray timestamp or a pause "
            f"of the sensor; frames are cut around it"]


def check_times(first: float, last: float, count: int, frame_duration: float) -> None:
    """Refuse streams whose times cannot be cut into frames, naming the cause."""
    if count < 2 or not (np.isfinite(first) and np.isfinite(last)):
        return  # the chain's own checks say what is wrong
    span = last - first
    if span == 0:
        raise ValueError(f"every point has the same time ({first:g} s): the file carries no per-point "
                         f"time, so it cannot be cut into {frame_duration * 1e3:g} ms frames (name the time "
                         f"column with --time-column, or use a recording with per-point times)")
    if span < 2 * frame_duration:
        raise ValueError(f"the recording lasts {span:.4g} s, less than two {frame_duration * 1e3:g} ms frames")


def evaluate_recording(recording=None, methods: Sequence[str] | None = None,
                       model=None, classes=None, repeats: int = 5, seed: int = 0, config=None,
                       with_metrics: bool = True, num_points: int | None = None,
                       selection: str = "labels") -> "RecognitionResult":
    """Tables I-III on a simulated recording (default: the built-in default recording), through
    ``sprintblur.study.run_study`` with the given input ``selection`` (default: the runner's
    labels) and every method of the registry unless ``methods`` names some."""
    from . import sim

    rec = recording if recording is not None else sim.default_recording()
    study = run_study(rec, methods=methods, selection=selection, config=config, geometry=with_metrics,
                      check_plausible=False, recognition=True, repeats=repeats, seed=seed, model=model,
                      classes=classes, num_points=num_points)
    if study.results and next(iter(study.results.values())).n_frames != rec.n_frames:
        raise ValueError(f"the chain dropped {rec.n_frames - next(iter(study.results.values())).n_frames} "
                         "sparse frames; the halves would no longer line up")
    return study.recognition
