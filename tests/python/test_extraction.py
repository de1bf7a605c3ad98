import numpy as np
import pytest

from sprintblur import _core
from sprintblur.extraction import ExtractionConfig, background_mask, extract_runner, precision_recall
from sprintblur.synthetic import scene_stream


@pytest.fixture(scope="module")
def scene():
    return scene_stream(duration=3.0, seed=2, background_points=80000)


def test_runner_found_in_scene(scene):
    pts, t, is_runner = scene
    result = extract_runner(pts, t)
    precision, recall = precision_recall(result.mask, is_runner)
    assert precision > 0.97 and recall > 0.97
    assert np.isfinite(result.centroids).all()
    # The track moves forward like a sprinter.
    assert np.all(np.diff(result.centroids[5:, 0]) > 0)
    assert sum(len(i) for i in result.frame_indices) == result.mask.sum()


def test_background_is_static(scene):
    pts, t, is_runner = scene
    bg = background_mask(pts, t)
    # This scene's background is sparse (few hits per voxel and window): most of it, not all,
    # is recognised as static; the rest is left to the tracker.
    assert bg[~is_runner].mean() > 0.5
    assert bg[is_runner].mean() < 0.03


def test_lane_box_crops(scene):
    pts, t, is_runner = scene
    box = ((-1.0, 100.0), (-0.2, 0.2), (0.0, 3.0))  # narrower than the body: loses the arms
    result = extract_runner(pts, t, ExtractionConfig(lane_box=box))
    kept = pts[result.mask]
    assert (np.abs(kept[:, 1]) <= 0.2).all()


def test_empty_scene_finds_nothing():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 2, 20000))
    ground = np.stack([rng.uniform(0, 30, t.size), rng.uniform(-2, 2, t.size), rng.normal(0, 0.01, t.size)], 1)
    result = extract_runner(ground, t)
    assert result.mask.sum() < 0.01 * t.size


def test_config_validation():
    with pytest.raises(ValueError, match="voxel_size"):
        ExtractionConfig(voxel_size=0)
    with pytest.raises(ValueError, match="lane_box"):
        ExtractionConfig(lane_box=((1, 0), (0, 1), (0, 1)))


def test_clusters_against_scipy_components():
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.normal(c, 0.05, (200, 3)) for c in ([0, 0, 0], [1, 0, 0], [0.3, 0, 0])])
    labels = _core.euclidean_clusters(pts, 0.1, 1)
    graph = cKDTree(pts).sparse_distance_matrix(cKDTree(pts), 0.1, output_type="coo_matrix")
    n, ref = connected_components(graph, directed=False)
    # The same partition, whatever the numbering.
    pairs = set(zip(labels.tolist(), ref.tolist()))
    assert len(pairs) == n == labels.max() + 1
    with pytest.raises(ValueError, match="tolerance"):
        _core.euclidean_clusters(pts, -1.0)
