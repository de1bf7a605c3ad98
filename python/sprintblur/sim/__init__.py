"""Sprint LiDAR simulator: a Livox Tele-15 behind a sprinter, with ground truth.

``simulate(...)`` returns a ``Recording`` (points in the sensor frame, per-point time,
labels, per-point and per-frame ground truth, metadata); ``default_recording()`` is the
built-in default run (106 frames, 5.3 s from the start, seed 0), cached on disk.
"""
from .config import SIM_VERSION, SimConfig
from .kinematics import SprintParams
from .metrics import FrameTruth, chamfer, depth_along_x, frame_metrics, summarize
from .recording import Recording, default_recording, simulate
from .scan_pattern import ScanPattern
from .scene import SceneParams
from .sensor import SensorParams
from .simulator import LABELS

__all__ = ["simulate", "Recording", "default_recording", "SimConfig", "SprintParams", "SensorParams",
           "ScanPattern", "SceneParams", "FrameTruth", "frame_metrics", "chamfer", "depth_along_x",
           "summarize", "LABELS", "SIM_VERSION"]
