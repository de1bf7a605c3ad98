"""Recognition evaluation of processed recordings (the paper's section IV-B).

For every frame of every method: rotate into the ModelNet axes (z up), sample (or pad) to
1,024 points, centre and scale into the unit sphere, classify; a method's accuracy is the
share of frames classified "person". This is repeated with different sampling seeds (five
by default) and reported as mean and standard deviation, for all frames (Table I) and for
the first and second half of the run (Tables II and III, with the mean number of points).

`evaluate_methods` takes plain frames, so it works on any source: a mapping
method name -> list of (N_i, 3) arrays, with optional seconds per frame and extra metric
columns per method (``sprintblur.study`` runs a recording through the chain first).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch

from .checkpoint import classes_of, load_into, safe_load, state_dict_of
from .data import normalize_unit_sphere
from .model import CLASSES, PointNet2SSG, network_of

WEIGHTS = Path(__file__).parent / "weights" / "pointnet2_ssg_5class.pt"
WEIGHTS_LIDAR40 = Path(__file__).parent / "weights" / "pointnet2_ssg_lidar40.pt"
_UP = {"x": (0, 1), "-x": (0, -1), "y": (1, 1), "-y": (1, -1), "z": (2, 1), "-z": (2, -1)}


def load_model(path: str | Path | None = None) -> tuple[PointNet2SSG, tuple]:
    """(model in eval mode, class names) from a weights file (default: the shipped weights).

    The file is read with ``torch.load(weights_only=True)``: one that holds anything but tensors
    and plain data, is not a torch file, or whose weights do not fit the model is refused with a
    ValueError, and nothing in it is run."""
    path = Path(path) if path is not None else WEIGHTS
    ck = safe_load(path, "weights")
    state = state_dict_of(ck, path, "weights file")
    classes = classes_of(ck, path, CLASSES)
    model = network_of(ck, path, len(classes))
    load_into(model, state, path)
    model.eval()
    model.input_points = input_points_of(ck, path)
    return model, classes


def input_points_of(ck: dict, path) -> int:
    """Points per cloud the weights were trained on (1,024 where the file does not say)."""
    n = ck.get("num_points", 1024)
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"{path}: 'num_points' must be a positive count, got {n!r}"[:300])
    return n


def up_rotation(up: str = "z") -> np.ndarray:
    """Proper rotation taking the named axis of the input ('x', '-y', ...) to +z."""
    mats = {"z": np.eye(3),
            "x": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),   # cyclic: (y, z, x)
            "y": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])}   # cyclic: (z, x, y)
    if up not in _UP:
        raise ValueError(f"up must be one of {sorted(_UP)}, got {up!r}")
    r = mats[up.lstrip("-")]
    # A half turn about the new x flips the vertical for '-x', '-y', '-z'.
    return np.diag([1.0, -1.0, -1.0]) @ r if up.startswith("-") else r


def prepare_frame(points, num_points: int = 1024, rng: np.random.Generator | None = None,
                  rotation: np.ndarray | None = None) -> np.ndarray:
    """(num_points, 3) float32: rotated, randomly sampled without replacement (or padded with
    random repeats when the frame is smaller), centred and scaled into the unit sphere."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"a frame must have shape (N, 3), got {pts.shape}")
    if len(pts) == 0:
        raise ValueError("a frame has no points")
    if not np.isfinite(pts).all():
        raise ValueError("a frame contains NaN or inf")
    rng = rng if rng is not None else np.random.default_rng(0)
    if rotation is not None:
        pts = pts @ np.asarray(rotation, dtype=np.float64).T
    n = len(pts)
    if n >= num_points:
        idx = rng.choice(n, num_points, replace=False)
    else:
        idx = np.concatenate([np.arange(n), rng.integers(0, n, num_points - n)])
    return normalize_unit_sphere(pts[idx].astype(np.float32))


@dataclass
class MethodResult:
    name: str
    n_points: np.ndarray            # (F,) points per frame
    predictions: np.ndarray         # (repeats, F) class index, -1 for an empty frame
    person_prob: np.ndarray         # (repeats, F) softmax probability of "person"
    seconds_per_frame: float | None = None
    metrics: dict = field(default_factory=dict)
    person_index: int = CLASSES.index("person")

    def accuracy(self, part: str = "all") -> np.ndarray:
        """Per-repeat share (%) of frames classified person, over 'all', 'first' or 'second' half."""
        sl = _part(len(self.n_points), part)
        return 100.0 * (self.predictions[:, sl] == self.person_index).mean(axis=1)

    def mean_points(self, part: str = "all") -> float:
        return float(self.n_points[_part(len(self.n_points), part)].mean())


def _part(n: int, part: str) -> slice:
    # The first half is frames [0, n // 2), the second [n // 2, n).
    if part == "all":
        return slice(0, n)
    if part == "first":
        return slice(0, n // 2)
    if part == "second":
        return slice(n // 2, n)
    raise ValueError(f"part must be 'all', 'first' or 'second', got {part!r}")


@dataclass
class RecognitionResult:
    methods: dict                   # name -> MethodResult, in the given order
    seeds: list
    num_points: int
    classes: tuple
    seconds_classify_per_frame: float
    caption: str = ""               # what the frames are (the study's input selection)

    def summary(self) -> list[dict]:
        rows = []
        for name, r in self.methods.items():
            row = {"method": name, "frames": int(len(r.n_points))}
            for part in ("all", "first", "second"):
                acc = r.accuracy(part)
                row[f"acc_{part}_mean"] = float(acc.mean())
                row[f"acc_{part}_std"] = float(acc.std(ddof=1)) if len(acc) > 1 else 0.0
                row[f"points_{part}_mean"] = r.mean_points(part)
            row["seconds_per_frame"] = r.seconds_per_frame
            row.update(r.metrics)
            rows.append(row)
        return rows


def evaluate_methods(frames_by_method: Mapping[str, Sequence], model: PointNet2SSG | None = None,
                     classes: Sequence[str] | None = None, repeats: int = 5, seed: int = 0,
                     num_points: int | None = None, up: str = "z", rotation: np.ndarray | None = None,
                     seconds_per_frame: Mapping[str, float] | None = None,
                     metrics: Mapping[str, Mapping[str, float]] | None = None,
                     target: str = "person", batch_size: int = 32) -> RecognitionResult:
    """Classify every frame of every method `repeats` times (sampling seeds seed, seed+1, ...).

    frames_by_method: name -> list of (N_i, 3) frames; all methods need the same number of
    frames (the halves are compared frame for frame). `up` names the input's vertical axis
    (or give a 3x3 `rotation` into z-up axes). Frames with no points count as not recognised.
    The summary gives per method the mean and sample standard deviation (n - 1) over repeats.
    """
    if not frames_by_method:
        raise ValueError("frames_by_method is empty")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if model is None:
        model, classes = load_model()
    if num_points is None:
        num_points = int(getattr(model, "input_points", 1024))
    classes = tuple(classes if classes is not None else CLASSES)
    if target not in classes:
        raise ValueError(f"target class {target!r} is not one of {classes}")
    person = classes.index(target)
    rot = np.asarray(rotation, dtype=np.float64) if rotation is not None else up_rotation(up)
    if rot.shape != (3, 3):
        raise ValueError(f"rotation must be 3x3, got {rot.shape}")
    counts = {name: len(frames) for name, frames in frames_by_method.items()}
    if len(set(counts.values())) != 1:
        raise ValueError(f"every method needs the same number of frames, got {counts}")
    if next(iter(counts.values())) == 0:
        raise ValueError("the methods have no frames")
    for extra, label in ((seconds_per_frame, "seconds_per_frame"), (metrics, "metrics")):
        unknown = set(extra or {}) - set(frames_by_method)
        if unknown:
            raise ValueError(f"{label} names methods without frames: {sorted(unknown)}")
    model.eval()
    from .inference import inference_copy

    infer = inference_copy(model)
    seeds = [seed + r for r in range(repeats)]
    # Sample every frame of every repeat first (one generator per method and repeat, drawn in
    # the same order as one batch per repeat would), then classify them all together.
    layout, prepared = {}, []
    for name, frames in frames_by_method.items():
        arrays = [np.asarray(f, dtype=np.float64).reshape(-1, 3) if np.asarray(f).size == 0 else np.asarray(f)
                  for f in frames]
        for i, a in enumerate(arrays):
            if a.ndim != 2 or a.shape[1] != 3:
                raise ValueError(f"method {name!r}, frame {i}: expected shape (N, 3), got {a.shape}")
        n_pts = np.array([len(a) for a in arrays], dtype=np.int64)
        nonempty = np.flatnonzero(n_pts > 0)
        layout[name] = (n_pts, nonempty, len(prepared))
        for s in seeds:
            rng = np.random.default_rng([s, 0x5B1])
            prepared += [prepare_frame(arrays[i], num_points, rng, rot) for i in nonempty]
    n_classified = len(prepared)
    t0 = time.perf_counter()
    if n_classified:
        batch = np.stack(prepared)
        logits = torch.cat([infer(torch.from_numpy(batch[j:j + batch_size]))
                            for j in range(0, n_classified, batch_size)])
        pred_all = logits.argmax(1).numpy()
        prob_all = torch.softmax(logits, 1)[:, person].numpy()
    t_classify = time.perf_counter() - t0
    out = {}
    for name, (n_pts, nonempty, start) in layout.items():
        preds = np.full((repeats, len(n_pts)), -1, dtype=np.int64)
        probs = np.zeros((repeats, len(n_pts)), dtype=np.float64)
        if len(nonempty):
            sl = slice(start, start + repeats * len(nonempty))
            preds[:, nonempty] = pred_all[sl].reshape(repeats, len(nonempty))
            probs[:, nonempty] = prob_all[sl].reshape(repeats, len(nonempty))
        out[name] = MethodResult(name, n_pts, preds, probs,
                                 None if seconds_per_frame is None else seconds_per_frame.get(name),
                                 dict((metrics or {}).get(name, {})), person)
    return RecognitionResult(out, seeds, num_points, classes, t_classify / max(n_classified, 1))


def evaluate_modelnet(model=None, classes=None, data=None, split: str = "test") -> dict:
    """Accuracy of a model on a ModelNet split: overall, class mean and per class."""
    from .data import load_split
    from .train import evaluate_shapes

    from .train import fixed_full

    if model is None:
        model, classes = load_model()
    shapes = load_split(data, split, tuple(classes if classes is not None else CLASSES))
    # Full surfaces drawn down (fixed seed) to the points the weights were trained on.
    return evaluate_shapes(model, fixed_full(shapes, int(getattr(model, "input_points", 1024))))
