import numpy as np
import pytest

from sprintblur import _core
from sprintblur.background import background_mask
from sprintblur.extraction import ExtractionConfig, extract_runner, precision_recall
from sprintblur.sim.synthetic import scene_stream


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


def _reference_background(points, times, voxel_size=0.15, window=0.5, static_fraction=0.5):
    """The background mask by numpy alone: voxels from np.floor, windows as runs of the stream,
    a voxel counted once a run."""
    t = np.asarray(times, float)
    span = float(t[-1] - t[0])
    window = min(window, span / 6.0) if span > 0 else window
    win = np.floor((t - t[0]) / window)
    run = np.cumsum(np.r_[True, win[1:] != win[:-1]])
    _, voxel = np.unique(np.floor(points / voxel_size).astype(np.int64), axis=0, return_inverse=True)
    voxel = voxel.reshape(-1)
    pairs = np.unique(voxel * (int(run.max()) + 1) + run)
    per_voxel = np.bincount(pairs // (int(run.max()) + 1), minlength=voxel.max() + 1)
    return per_voxel[voxel] >= static_fraction * run.max()


def test_background_equals_a_numpy_reference_whole_and_in_pieces(default_rec):
    from sprintblur.background import occupancy as background_model

    pts, t = default_rec.points_track(), default_rec.times
    ref = _reference_background(pts, t)
    np.testing.assert_array_equal(background_mask(pts, t), ref)
    # Fed in uneven pieces, as a file read chunk by chunk: the same mask.
    model = background_model(0.15, 0.5, float(t[0]))
    cuts = np.r_[0, np.sort(np.random.default_rng(1).choice(len(t), 40, replace=False)), len(t)]
    for a, b in zip(cuts[:-1], cuts[1:]):
        model.add(pts[a:b], t[a:b])
    np.testing.assert_array_equal(model.static_mask(pts, 0.5), ref)


def test_background_model_refuses_bad_input():
    from sprintblur.background import occupancy as background_model

    with pytest.raises(ValueError, match="voxel_size"):
        background_model(0.0, 0.5, 0.0)
    model = background_model(0.15, 0.5, 0.0)
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        model.add(np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match="times must have shape"):
        model.add(np.zeros((4, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        model.add(np.zeros((2, 3)), np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="too small"):
        background_model(1e-300, 0.5, 0.0).add(np.ones((1, 3)), np.zeros(1))


def test_voxel_ids_give_the_static_mask_and_bad_ids_are_refused():
    from sprintblur.background import occupancy as background_model

    rng = np.random.default_rng(2)
    pts = rng.normal(0, 2, (5000, 3))
    t = np.sort(rng.uniform(0, 6, 5000))
    model = background_model(0.5, 0.5, 0.0)
    ids = model.add(pts, t, return_ids=True)
    assert ids.dtype == np.uint32 and ids.max() + 1 == model.voxels
    np.testing.assert_array_equal(model.static_of_ids(ids, 0.3), model.static_mask(pts, 0.3))
    with pytest.raises(ValueError, match="not one of the"):
        model.static_of_ids(np.array([model.voxels], np.uint32), 0.5)
    with pytest.raises(ValueError, match="uint32 array"):
        model.static_of_ids(ids.astype(np.int64), 0.5)
