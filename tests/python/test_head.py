import numpy as np
import pytest

from sprintblur.head import head_track, head_vertex, lateral_vertical_thresholds, moving_average


def test_head_vertex_is_the_highest_point_of_the_region():
    pts = np.array([[0, 0, 1.0], [0.1, 0, 1.7], [0.05, 0.02, 1.75], [1.5, 0, 1.9], [0, 0, 0.1]])
    centroid = pts[[0, 1, 2, 4]].mean(axis=0)
    # The point at x = 1.5 is higher but outside the region's 0.6 m radius.
    np.testing.assert_array_equal(head_vertex(pts, centroid), pts[2])
    assert np.isnan(head_vertex(pts, centroid, min_height=5.0)).all()
    assert np.isnan(head_vertex(np.zeros((0, 3)), centroid)).all()


def test_moving_average_against_convolution():
    v = np.random.default_rng(0).random(30)
    got = moving_average(v, 5)
    np.testing.assert_allclose(got[2:-2], np.convolve(v, np.ones(5) / 5, mode="valid"))
    assert got[0] == pytest.approx(v[:3].mean()) and got[-1] == pytest.approx(v[-3:].mean())
    np.testing.assert_allclose(moving_average(v, 1), v, rtol=1e-12)


def test_thresholds_on_a_known_head_track():
    k = np.arange(40)
    head = np.stack([k * 0.4, 0.03 * (-1.0) ** k, 1.6 + 0.001 * k], axis=1)  # |dy| = 0.06, |dz| = 0.001
    y_t, z_t = lateral_vertical_thresholds(head, window=5, floor=0.0)
    np.testing.assert_allclose(y_t, 0.06)
    np.testing.assert_allclose(z_t, 0.001)
    y_f, z_f = lateral_vertical_thresholds(head, window=5, floor=0.02)
    np.testing.assert_allclose(y_f, 0.06)
    np.testing.assert_allclose(z_f, 0.02)


def test_thresholds_fill_missing_heads():
    head = np.array([[0, 0.0, 1.6], [0, np.nan, np.nan], [0, 0.1, 1.8], [0, 0.1, 1.8]])
    y_t, z_t = lateral_vertical_thresholds(head, window=1)
    np.testing.assert_allclose(y_t, [0.05, 0.05, 0.0, 0.0])
    np.testing.assert_allclose(z_t, [0.1, 0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="head vertex"):
        lateral_vertical_thresholds(np.full((4, 3), np.nan))


def test_head_track_shape():
    frames = [np.array([[0, 0, 1.0], [0, 0, 1.8]]), np.zeros((0, 3))]
    h = head_track(frames, [[0, 0, 1.2], [np.nan] * 3])
    assert h.shape == (2, 3) and h[0, 2] == 1.8 and np.isnan(h[1]).all()
