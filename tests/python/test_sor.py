import numpy as np
import pytest

import sprintblur
from reference import brute_sor_open3d, brute_sor_pcl, clusters_with_outliers
from sprintblur import _core
from sprintblur.sim.synthetic import runner_like_cloud


def as_float32_values(p):
    return np.asarray(p, np.float32).astype(np.float64)


CLOUDS = {
    "clusters": clusters_with_outliers(800, 0),
    "runner": runner_like_cloud(1500, seed=1),
    "duplicates": np.repeat(clusters_with_outliers(200, 2), 3, axis=0),
    "tiny": np.random.default_rng(3).normal(size=(12, 3)),
}


@pytest.mark.parametrize("name", CLOUDS)
@pytest.mark.parametrize("k,ratio", [(10, 2.0), (1, 1.0), (5, 0.5), (10, 0.0)])
def test_pcl_definition_matches_brute_force_and_pcl(name, k, ratio):
    pts = as_float32_values(CLOUDS[name])
    if k + 1 > len(pts):
        pytest.fail("test cloud too small")
    want, want_mean, want_thr = brute_sor_pcl(pts, k, ratio)
    mask, mean, thr = sprintblur.statistical_outlier_mask(pts, k, ratio, return_details=True)
    np.testing.assert_allclose(mean, want_mean, rtol=1e-12, atol=1e-15)
    assert thr == pytest.approx(want_thr, rel=1e-12)
    np.testing.assert_array_equal(mask, want)
    if _core.HAS_PCL_REFERENCE:
        np.testing.assert_array_equal(mask, _core.pcl_statistical_outlier_mask(pts, k, ratio))
    else:
        with pytest.raises(RuntimeError, match="without PCL"):
            _core.pcl_statistical_outlier_mask(pts, k, ratio)


@pytest.mark.parametrize("name", CLOUDS)
def test_open3d_definition_matches_brute_force(name):
    pts = CLOUDS[name]
    want, want_mean, want_thr = brute_sor_open3d(pts, 10, 2.0)
    mask, mean, thr = sprintblur.statistical_outlier_mask(pts, 10, 2.0, "open3d", return_details=True)
    np.testing.assert_allclose(mean, want_mean, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(mask, want)


def test_definitions_differ_where_the_notes_say():
    # Exact duplicates have an Open3D mean of 0 when k <= copies, and Open3D drops them.
    pts = np.repeat(np.random.default_rng(4).normal(size=(50, 3)), 3, axis=0)
    o3d = sprintblur.statistical_outlier_mask(pts, 3, 2.0, "open3d")
    pcl = sprintblur.statistical_outlier_mask(pts, 3, 2.0, "pcl")
    assert not o3d.any()
    assert pcl.mean() > 0.8


def test_threshold_boundary_and_equal_distances():
    line = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 0, 0]])
    mask, mean, thr = sprintblur.statistical_outlier_mask(line, 1, 0.0, return_details=True)
    np.testing.assert_array_equal(mean, [1, 1, 1, 3])
    assert thr == 1.5
    np.testing.assert_array_equal(mask, [True, True, True, False])
    # sigma = 0: every point sits exactly on the threshold; PCL keeps them, Open3D's strict < drops them.
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0), [0.0], indexing="ij"), -1).reshape(-1, 3)
    ring = grid[[0, 3, 12, 15]]  # the four corners: equal nearest distances
    assert sprintblur.statistical_outlier_mask(ring, 1, 2.0).all()
    assert not sprintblur.statistical_outlier_mask(ring, 2, 2.0, "open3d").any()


def test_outliers_are_found():
    rng = np.random.default_rng(5)
    body = rng.normal(0, 0.05, (1000, 3))
    far = rng.uniform(3, 4, (10, 3))
    mask = sprintblur.statistical_outlier_mask(np.concatenate([body, far]))
    assert not mask[1000:].any()
    assert mask[:1000].mean() > 0.95
    kept = sprintblur.remove_statistical_outliers(np.concatenate([body, far]).astype(np.float32))
    assert kept.dtype == np.float32 and len(kept) == mask.sum()


def test_batch_equals_single():
    frames = [runner_like_cloud(n, seed=n) for n in (100, 700, 1500)] + [np.zeros((0, 3))]
    masks = sprintblur.statistical_outlier_masks(frames, threads=2)
    for f, m in zip(frames[:3], masks):
        np.testing.assert_array_equal(m, sprintblur.statistical_outlier_mask(f))
    assert masks[3].shape == (0,)


def test_empty_cloud():
    assert sprintblur.statistical_outlier_mask(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize("n,k,definition", [(10, 10, "pcl"), (5, 10, "pcl"), (9, 10, "open3d"), (1, 1, "open3d")])
def test_k_too_large(n, k, definition):
    with pytest.raises(ValueError, match="points"):
        sprintblur.statistical_outlier_mask(np.random.default_rng(0).normal(size=(n, 3)), k, definition=definition)


@pytest.mark.parametrize("kwargs,match", [
    (dict(k=0), "k"), (dict(k=-3), "k"), (dict(k=2.5), "k"), (dict(k=True), "k"),
    (dict(std_ratio=float("nan")), "std_ratio"), (dict(std_ratio="x"), "std_ratio"),
    (dict(definition="cloudcompare"), "definition"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sprintblur.statistical_outlier_mask(np.random.default_rng(0).normal(size=(50, 3)), **kwargs)


def test_bad_points():
    with pytest.raises(ValueError, match="NaN"):
        sprintblur.statistical_outlier_mask(np.array([[0, 0, 0]] * 20 + [[np.nan, 0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        sprintblur.statistical_outlier_mask(np.zeros((20, 4)))


def test_neighbor_index_queries():
    pts = clusters_with_outliers(400, 6)
    index = sprintblur.NeighborIndex(pts)
    assert len(index) == 400
    idx, dist = index.knn(pts[:5], 4)
    full = np.sqrt(((pts[:5, None] - pts[None]) ** 2).sum(-1))
    np.testing.assert_allclose(dist, np.sort(full, axis=1)[:, :4], atol=1e-12)
    q = pts[7]
    np.testing.assert_array_equal(index.radius(q, 0.1), np.flatnonzero(np.linalg.norm(pts - q, axis=1) <= 0.1))
    lo, hi = q - [0.2, 0.05, 0.05], q + [0.2, 0.05, 0.05]
    np.testing.assert_array_equal(index.box(lo, hi), np.flatnonzero(((pts >= lo) & (pts <= hi)).all(axis=1)))
    with pytest.raises(ValueError):
        index.knn(pts[:2], 401)
