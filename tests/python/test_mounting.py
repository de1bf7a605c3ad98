"""The mounting transform: the core's one-pass transform of the real returns against numpy."""
import numpy as np
import pytest

from sprintblur import _core
from sprintblur.io.recording import PointRecording
from sprintblur.mounting import Mounting, recording_to_track, rotation_rpy


def _stream(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 20, (n, 3))
    pts[rng.random(n) < 0.25] = 0.0                       # beams without an echo
    pts[rng.random(n) < 0.01, rng.integers(0, 3)] = np.nan
    pts[7] = [0.0, 0.0, 1e-300]                           # tiny but a return
    pts[8] = [-0.0, 0.0, 0.0]                             # minus zero is no return either
    pts[9, 1] = np.inf
    return pts, np.sort(rng.uniform(0, 5, n))


def test_track_returns_equals_numpy_bit_for_bit():
    pts, _ = _stream()
    mount = Mounting(x=-10.0, z=0.8, roll=1.5, pitch=-4.0, yaw=2.5)
    rot = rotation_rpy(mount.roll, mount.pitch, mount.yaw)
    keep = np.isfinite(pts).all(axis=1) & np.any(pts != 0.0, axis=1)
    assert keep[7] and not keep[8] and not keep[9]
    out, rows = _core.track_returns(pts, rot, np.array([mount.x, mount.y, mount.z]))
    np.testing.assert_array_equal(rows, np.flatnonzero(keep))
    # The same sums in the same order as numpy's column arithmetic: equal bits, not close.
    p = pts[keep]
    ref = np.stack([((p[:, 0] * rot[i, 0] + p[:, 1] * rot[i, 1]) + p[:, 2] * rot[i, 2]) + [mount.x, mount.y, mount.z][i]
                    for i in range(3)], axis=1)
    assert np.array_equal(out, ref)
    np.testing.assert_array_equal(mount.to_track(p), out)
    same, rows2 = _core.track_returns(pts)
    assert np.array_equal(same, p) and np.array_equal(rows2, rows)


def test_recording_to_track_drops_no_returns_and_keeps_times():
    pts, t = _stream(seed=1)
    rec = PointRecording(points=pts, times=t)
    out, times, mount = recording_to_track(rec, Mounting(yaw=3.0))
    keep = rec.valid()
    np.testing.assert_array_equal(times, t[keep])
    np.testing.assert_array_equal(out, Mounting(yaw=3.0).to_track(pts[keep]))
    flat, times2, none = recording_to_track(rec, sensor_axes=False)
    assert none is None and np.array_equal(flat, pts[keep]) and np.array_equal(times2, t[keep])


@pytest.mark.parametrize("bad, match", [
    (dict(points=np.zeros((3, 2))), r"shape \(N, 3\)"),
    (dict(points=np.zeros((3, 3)), rotation=np.eye(2), shift=np.zeros(3)), r"rotation must have shape"),
    (dict(points=np.zeros((3, 3)), rotation=np.eye(3), shift=np.zeros(2)), r"shift must have shape"),
    (dict(points=np.zeros((3, 3)), rotation=np.full((3, 3), np.nan), shift=np.zeros(3)), "rotation must be finite"),
    (dict(points=np.array(["a", "b", "c"])), "array of real numbers"),
])
def test_track_returns_refuses_bad_arguments(bad, match):
    with pytest.raises(ValueError, match=match):
        _core.track_returns(**bad)
