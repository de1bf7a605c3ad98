"""Recognition as in the paper (section IV): PointNet++ SSG on five ModelNet40 classes.

Needs PyTorch (`pip install sprintblur[recognition]`). Names are imported on first use, so
`sprintblur.recognition.data` works without torch.

- `data`: ModelNet loader (.npy / .off / .txt), unit-sphere normalisation, augmentation.
- `model`: `PointNet2SSG`; `grouping`: torch front ends of the C++ FPS and ball query.
- `train`: the paper's training schedule, resumable; `evaluate`: `evaluate_methods`,
  `evaluate_recording`, `load_model`; `tables`: Tables I-III as text, Markdown and CSV.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "PointNet2SSG": "model", "CLASSES": "model",
    "load_split": "data", "load_points": "data", "normalize_unit_sphere": "data",
    "TrainConfig": "train", "train": "train", "evaluate_shapes": "train",
    "load_model": "evaluate", "evaluate_methods": "evaluate", "evaluate_recording": "evaluate",
    "prepare_frame": "evaluate", "WEIGHTS": "evaluate",
    "write_tables": "tables", "to_markdown": "tables",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
