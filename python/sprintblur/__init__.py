"""sprintblur: removes sprint-induced motion blur from LiDAR point clouds of a runner.

    import sprintblur
    fixed = sprintblur.correct_frame(points, r_t=0.45, y_t=0.05, z_t=0.03)
    result = sprintblur.process_sequence(points, times, method="proposed")
    study = sprintblur.run_study(sprintblur.default_recording())   # every method, geometry
    rec = sprintblur.read("sprint.lvx")            # any supported recording format
    sim = sprintblur.simulate(n_frames=20)         # the Tele-15 sprint simulator
"""
from ._core import NeighborIndex
from .config import ChainConfig
from .filters import (correct_frame, correct_frame_previous, correct_frames, remove_statistical_outliers,
                      statistical_outlier_mask, statistical_outlier_masks)
from .frames import Frame, split_frames
from .methods import METHODS
from .pipeline import process_frames, process_methods, process_sequence

__version__ = "0.1.0"

# Heavier parts load on first use, so `import sprintblur` stays light.
_LAZY = {
    "read": ("sprintblur.io.read", "read"),
    "simulate": ("sprintblur.sim", "simulate"),
    "default_recording": ("sprintblur.sim", "default_recording"),
    "extract_runner": ("sprintblur.extraction", "extract_runner"),
    "write_report": ("sprintblur.report", "write_report"),
    "analyze_sprint": ("sprintblur.sprint", "analyze_sprint"),
    "run_study": ("sprintblur.study", "run_study"),
    "Source": ("sprintblur.study", "Source"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sprintblur' has no attribute {name!r}")


__all__ = [
    "NeighborIndex", "ChainConfig", "Frame", "correct_frame", "correct_frame_previous", "correct_frames",
    "remove_statistical_outliers", "statistical_outlier_mask", "statistical_outlier_masks", "split_frames",
    "process_frames", "process_methods", "process_sequence", "METHODS", *_LAZY,
]
