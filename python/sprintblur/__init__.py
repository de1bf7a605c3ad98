"""sprintblur: removes sprint-induced motion blur from LiDAR point clouds of a runner."""
from ._core import NeighborIndex
from .filters import (correct_frame, correct_frame_previous, correct_frames, remove_statistical_outliers,
                      statistical_outlier_mask, statistical_outlier_masks)

__version__ = "0.1.0"

__all__ = [
    "NeighborIndex", "correct_frame", "correct_frame_previous", "correct_frames",
    "remove_statistical_outliers", "statistical_outlier_mask", "statistical_outlier_masks",
]
