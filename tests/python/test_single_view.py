"""Single views: hidden-point removal (Katz et al.) and the LiDAR-like view generator."""
import numpy as np
import pytest

pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from sprintblur.recognition.views import (ViewConfig, hidden_point_removal, rotation_z, sample_to,
                                          single_view, view_batch)


def _sphere(n=3000, seed=0):
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def test_sphere_from_one_side_gives_about_half():
    pts = _sphere()
    view = np.array([20.0, 0.0, 0.0])
    idx = hidden_point_removal(pts, view)
    share = len(idx) / len(pts)
    # A unit sphere seen from distance 20 shows the cap x > 1/20: (1 - 1/20) / 2 = 47.5 % of it.
    assert 0.38 <= share <= 0.55, share
    # The points kept face the viewpoint; the far side is gone.
    assert (pts[idx, 0] > 0).mean() >= 0.97
    assert (pts[idx, 0] > 0.3).sum() >= 0.8 * (pts[:, 0] > 0.3).sum()


def test_seen_points_are_a_subset():
    pts = _sphere(800, seed=1) * [0.3, 0.2, 0.9]
    idx = hidden_point_removal(pts, [0.0, -5.0, 1.0])
    assert idx.dtype == np.int64 and len(idx) == len(np.unique(idx))
    assert idx.min() >= 0 and idx.max() < len(pts) and np.all(np.diff(idx) > 0)
    rng = np.random.default_rng(3)
    for _ in range(5):
        out, kept = single_view(pts, rng, ViewConfig(range_noise=(0, 0), scale=(1, 1), yaw=False), return_index=True)
        assert len(kept) == len(out) and set(kept.tolist()) <= set(range(len(pts)))
        # Without noise, scale and yaw the view is the kept source points, centred and scaled.
        src = pts[kept] - pts[kept].mean(axis=0)
        src /= np.linalg.norm(src, axis=1).max()
        np.testing.assert_allclose(out, src, atol=1e-5)


@pytest.mark.parametrize("jitter", [0.0, 1e-4])
def test_plane_seen_edge_on_gives_few_points(jitter):
    rng = np.random.default_rng(2)
    xy = rng.uniform(-1, 1, (2000, 2))
    plane = np.c_[xy, jitter * rng.normal(size=2000)]
    edge = hidden_point_removal(plane, [10.0, 0.0, 0.0])
    face = hidden_point_removal(plane, [0.0, 0.0, 10.0])
    assert len(edge) <= 0.08 * len(plane), len(edge)
    assert len(face) >= 0.3 * len(plane), len(face)


def test_single_view_density_range_and_unit_sphere():
    shape = _sphere(1024, seed=4) * [0.3, 0.25, 0.9]
    rng = np.random.default_rng(5)
    sizes = []
    for _ in range(30):
        v = single_view(shape, rng)
        assert v.dtype == np.float32 and v.ndim == 2 and v.shape[1] == 3
        assert 1 <= len(v) <= min(2048, len(shape))
        np.testing.assert_allclose(np.linalg.norm(v, axis=1).max(), 1.0, rtol=1e-5)
        sizes.append(len(v))
    assert min(sizes) < 100 and max(sizes) > 300   # log-uniform 32..2048, capped by what is seen
    few = single_view(shape, np.random.default_rng(6), ViewConfig(density=(32, 32)))
    assert len(few) == 32


def test_single_view_deterministic_for_a_seed_and_batches():
    shape = _sphere(1024, seed=7)
    a = single_view(shape, np.random.default_rng(11))
    b = single_view(shape, np.random.default_rng(11))
    c = single_view(shape, np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)
    batch = view_batch(np.stack([shape, shape * 0.5]), np.random.default_rng(0), 256)
    assert batch.shape == (2, 256, 3) and batch.dtype == np.float32


def test_yaw_is_about_z_only():
    r = rotation_z(0.7)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r @ [0, 0, 1.0], [0, 0, 1.0])
    shape = _sphere(1024, seed=8) * [0.3, 0.3, 1.0]
    for s in range(5):   # a tall shape stays tall: z up is kept
        v = single_view(shape, np.random.default_rng(s))
        assert np.ptp(v[:, 2]) > 1.5 * max(np.ptp(v[:, 0]), np.ptp(v[:, 1]))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="shape"):
        hidden_point_removal(np.zeros((10, 2)), [1, 0, 0])
    with pytest.raises(ValueError, match="at least 4"):
        hidden_point_removal(np.zeros((3, 3)), [1, 0, 0])
    with pytest.raises(ValueError, match="coincides"):
        hidden_point_removal(_sphere(10), _sphere(10)[0])
    with pytest.raises(ValueError, match="finite"):
        hidden_point_removal(_sphere(10), [np.nan, 0, 0])
    with pytest.raises(ValueError, match="no points"):
        sample_to(np.zeros((0, 3)), 16, np.random.default_rng(0))
    with pytest.raises(ValueError):
        single_view(np.zeros((2, 3)), np.random.default_rng(0))
