import numpy as np
import pytest

from sprintblur.frames import split_frames


def test_boundaries_and_empty_frames():
    t = np.array([0.0, 0.01, 0.049999, 0.05, 0.12, 0.2])
    pts = np.arange(18, dtype=float).reshape(6, 3)
    frames = split_frames(pts, t, 0.05)
    assert [len(f) for f in frames] == [3, 1, 1, 0, 1]  # 0.05 starts frame 1; frame 3 is empty
    assert frames[1].t_start == pytest.approx(0.05) and frames[1].t_ref == pytest.approx(0.075)
    np.testing.assert_array_equal(frames[4].source_indices, [5])
    np.testing.assert_array_equal(frames[0].points, pts[:3])
    assert sum(len(f) for f in frames) == len(t)


def test_t0_and_n_frames():
    t = np.arange(101) * 0.01 + 0.005  # off the frame boundaries
    frames = split_frames(np.zeros((101, 3)), t, 0.1, t0=-0.05, n_frames=3)
    assert len(frames) == 3
    assert [len(f) for f in frames] == [5, 10, 10]
    assert split_frames(np.zeros((0, 3)), np.zeros(0)) == []


@pytest.mark.parametrize("times,match", [
    (np.array([0.0, 0.02, 0.01]), "non-decreasing"),
    (np.array([0.0, np.nan, 0.1]), "NaN or inf"),
    (np.array([0.0, 0.1]), "shape"),
    (np.array(["a", "b", "c"]), "numeric"),
])
def test_bad_times(times, match):
    with pytest.raises(ValueError, match=match):
        split_frames(np.zeros((3, 3)), times)


def test_bad_duration():
    with pytest.raises(ValueError, match="frame_duration"):
        split_frames(np.zeros((3, 3)), np.zeros(3), 0.0)
