"""The runner's skeleton: a continuous-time articulated body fitted to every runner point at
the point's own time (``track_skeleton``), its joints and joint angles through the run, and
the deskew by its segments (the ``skeleton`` method of the registry)."""
from .joints import ANGLE_NAMES, JOINT_NAMES, Skeleton
from .tracker import track_skeleton

__all__ = ["ANGLE_NAMES", "JOINT_NAMES", "Skeleton", "track_skeleton"]
