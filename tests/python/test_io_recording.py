"""PointRecording: checks, subsets, time order, frames, field mapping."""
import numpy as np
import pytest

from sprintblur.io.recording import PointRecording, recording_from_fields


def test_shapes_are_checked():
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        PointRecording(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match=r"times must have shape \(3,\)"):
        PointRecording(np.zeros((3, 3)), np.zeros(4))
    with pytest.raises(ValueError, match=r"tag must have shape \(3,\)"):
        PointRecording(np.zeros((3, 3)), np.zeros(3), tag=np.zeros(2))
    r = PointRecording(np.zeros((3, 3), np.float32), [0, 1, 2], reflectivity=[1, 2, 3])
    assert r.points.dtype == np.float64 and r.reflectivity.dtype == np.uint8


def test_frames_sort_interleaved_devices_and_valid():
    t = np.array([0.00, 0.06, 0.01, 0.07, 0.02])       # two devices' packages interleaved
    pts = np.arange(15, dtype=float).reshape(5, 3)
    pts[1] = 0.0
    r = PointRecording(pts, t, line=[0, 1, 2, 3, 4])
    frames = r.frames(0.05)
    assert [len(f) for f in frames] == [3, 2]
    assert frames[1].points.tolist() == [[0, 0, 0], [9, 10, 11]]
    s = r.sorted_by_time()
    assert s.line.tolist() == [0, 2, 4, 1, 3]
    assert r.valid().tolist() == [True, False, True, True, True]
    assert r.subset(r.valid()).line.tolist() == [0, 2, 3, 4]
    assert r.duration == pytest.approx(0.07)


def test_field_mapping():
    f = {"X": np.array([1.0, 2.0]), "Y": np.zeros(2), "Z": np.zeros(2), "intensity": np.array([0.25, 0.5]),
         "ring": np.array([3, 4], np.uint16), "t": np.array([5, 7], np.uint32), "frame": np.array([0, 1])}
    r = recording_from_fields(f, source="mem", fmt="test")
    assert r.points[:, 0].tolist() == [1, 2] and r.line.tolist() == [3, 4]
    assert r.time_ns.tolist() == [5, 7] and r.times.tolist() == [0, 2e-9]
    assert r.metadata["fields"]["intensity"].tolist() == [0.25, 0.5]    # not a byte: kept whole
    assert r.metadata["frame"].tolist() == [0, 1]
    with pytest.raises(ValueError, match="no z field"):
        recording_from_fields({"x": [1], "y": [1]}, source="mem", fmt="test")
    with pytest.raises(ValueError, match="NaN"):
        recording_from_fields({"x": [1.0], "y": [1.0], "z": [1.0], "time": [np.nan]}, source="mem", fmt="test")
