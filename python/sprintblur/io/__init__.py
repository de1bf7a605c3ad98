"""Reading and writing recordings.

``read(path)`` opens any supported format (LVX v1.1/v0, LVX2, Livox CSV, text, LAS/LAZ, PCD,
PLY, ROS 1/2 bags, NPY/NPZ) as a ``PointRecording``; ``write_frames`` and ``write_recording``
write results. ``Limits`` is the reading budget (``limits``). ``lvx`` holds the LVX v1.1 writer and the strict file-level reader.
"""
from .limits import Limits
from .lvx import DeviceInfo, LvxFile, read_lvx, write_lvx
from .read import detect_format, iter_chunks, read
from .recording import PointRecording
from .writers import write_frames, write_recording, write_table

__all__ = ["Limits", "DeviceInfo", "LvxFile", "read_lvx", "write_lvx", "read", "iter_chunks", "detect_format",
           "PointRecording", "write_frames", "write_recording", "write_table"]
