"""`classify`: one public call for both recognition instruments.

- "lidar40": PointNet++ SSG on all forty ModelNet40 classes, trained on LiDAR-like single views
  (`pointnet2_ssg_lidar40.pt`, 256 points per cloud). The instrument the project judges
  corrections with: "person" competes with lamp, plant, door, curtain, wardrobe and the rest.
- "paper5": the paper's five-class model (`pointnet2_ssg_5class.pt`, 1,024 points), for the
  faithful reproduction of Tables I-III.

Frames are in track axes (x running direction, y left, z up), metres, any number of points:
each is sampled without replacement (or padded with random repeats) to the instrument's input
size, centred and scaled into the unit sphere, `repeats` times with seeds (seed, repeat); the
class probabilities are averaged over the repeats.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from .evaluate import WEIGHTS, WEIGHTS_LIDAR40, load_model, prepare_frame

INSTRUMENTS = {"lidar40": WEIGHTS_LIDAR40, "paper5": WEIGHTS}
MIN_POINTS = 8
_CACHE: dict = {}


@dataclass
class Classification:
    names: list            # (N,) class name of the highest mean probability per frame
    probs: np.ndarray      # (N, C) float64, mean class probabilities over the repeats
    p_person: np.ndarray   # (N,) float64, the mean probability of "person"
    classes: tuple         # the C class names, in the order of probs' columns

    def __iter__(self):    # names, probs, p_person = classify(...)
        return iter((self.names, self.probs, self.p_person))


def load_instrument(instrument: str = "lidar40", weights: str | Path | None = None):
    """(model in eval mode, class names, points per cloud) of an instrument; loaded once."""
    if instrument not in INSTRUMENTS:
        raise ValueError(f"instrument must be one of {tuple(INSTRUMENTS)}, got {instrument!r}")
    path = Path(weights) if weights is not None else INSTRUMENTS[instrument]
    key = (instrument, str(path.resolve()), path.stat().st_mtime_ns if path.is_file() else None)
    if key not in _CACHE:
        model, classes = load_model(path)
        if "person" not in classes:
            raise ValueError(f"{path}: the weights have no 'person' class ({', '.join(classes)})")
        _CACHE.clear()
        _CACHE[key] = (model, classes, int(model.input_points))
    return _CACHE[key]


def _frames_list(frames) -> list:
    if isinstance(frames, np.ndarray):
        if frames.ndim == 2:
            return [frames]
        if frames.ndim == 3:
            return list(frames)
        raise ValueError(f"frames must be one (N, 3) array, a (F, N, 3) array or a list of (N_i, 3) arrays, "
                         f"got an array of shape {frames.shape}")
    if not isinstance(frames, Sequence) or isinstance(frames, (str, bytes)):
        raise ValueError(f"frames must be an (N, 3) array or a sequence of them, got {type(frames).__name__}")
    return list(frames)


def _check_frame(i: int, f) -> np.ndarray:
    a = np.asarray(getattr(f, "points", f))
    if a.dtype == object or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"frame {i}: points must be numbers, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"frame {i}: expected shape (N, 3), got {a.shape}")
    if len(a) == 0:
        raise ValueError(f"frame {i} has no points")
    if len(a) < MIN_POINTS:
        raise ValueError(f"frame {i} has {len(a)} points; classification needs at least {MIN_POINTS}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError(f"frame {i} contains NaN or inf")
    if float(np.ptp(a, axis=0).max()) <= 0:
        raise ValueError(f"frame {i}: all points coincide; there is no shape to classify")
    return a


@torch.no_grad()
def classify(frames, instrument: str = "lidar40", repeats: int = 5, seed: int = 0,
             weights: str | Path | None = None, batch_size: int = 64) -> Classification:
    """Classify LiDAR frames (track axes, z up): class names, mean probabilities (N, C) over the
    repeats and p(person) per frame. `frames`: one (N, 3) array or a sequence of them (or of
    `Frame` objects). A frame with fewer than 8 points, NaN/inf or no extent is refused
    (ValueError), as is an empty list of frames."""
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    arrays = [_check_frame(i, f) for i, f in enumerate(_frames_list(frames))]
    if not arrays:
        raise ValueError("no frames to classify")
    model, classes, num_points = load_instrument(instrument, weights)
    probs = np.zeros((len(arrays), len(classes)), np.float64)
    for r in range(int(repeats)):
        rng = np.random.default_rng([int(seed), r, 0xC1A])
        batch = np.stack([prepare_frame(a, num_points, rng) for a in arrays])
        for j in range(0, len(batch), batch_size):
            logits = model(torch.from_numpy(batch[j:j + batch_size]))
            probs[j:j + batch_size] += torch.softmax(logits.double(), 1).numpy()
    probs /= repeats
    names = [classes[i] for i in probs.argmax(1)]
    return Classification(names, probs, probs[:, classes.index("person")].copy(), tuple(classes))
