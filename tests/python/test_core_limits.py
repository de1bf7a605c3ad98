"""The core's numeric range: coordinates and finite radii beyond 1e7 m, and integer arguments out of
range, are refused with a ValueError naming the problem (by the compiled core itself and by the
public wrappers); inside the range the answers are exact, also at its edge."""
import math

import numpy as np
import pytest

from reference import brute_correction, brute_sor_pcl, clusters_with_outliers
from sprintblur import _core
from sprintblur.filters import correct_frame, correct_frames, statistical_outlier_mask, statistical_outlier_masks

LIMIT = 1e7
FAR = [1e8, -1e8, 1e155, 1e308, -1e308]


def cloud(n=40, seed=0):
    return np.random.default_rng(seed).normal(0, 0.3, (n, 3))


def with_value(v, row=5, axis=1):
    p = cloud()
    p[row, axis] = v
    return p


# --- coordinates ---------------------------------------------------------------------------------

CORE_ON_POINTS = {
    "NeighborIndex": lambda p: _core.NeighborIndex(p),
    "statistical_outlier_removal": lambda p: _core.statistical_outlier_removal(p, 10, 2.0),
    "statistical_outlier_removal open3d": lambda p: _core.statistical_outlier_removal(p, 10, 2.0, "open3d"),
    "statistical_outlier_removal_frames": lambda p: _core.statistical_outlier_removal_frames([cloud(), p], 10, 2.0),
    "constrained_centroid": lambda p: _core.constrained_centroid(p, 0.1, 0.05, 0.05),
    "constrained_centroid previous": lambda p: _core.constrained_centroid(p, math.inf, math.inf, math.inf),
    "constrained_centroid_frames": lambda p: _core.constrained_centroid_frames([p], [0.1], [0.05], [0.05]),
    "euclidean_clusters": lambda p: _core.euclidean_clusters(p, 0.1),
    "pcl_statistical_outlier_mask": lambda p: _core.pcl_statistical_outlier_mask(p, 10, 2.0),
    "knn query": lambda p: _core.NeighborIndex(cloud()).knn(p, 3),
    "radius query": lambda p: _core.NeighborIndex(cloud()).radius(p[5], 0.5),
    "farthest_point_sample": lambda p: _core.farthest_point_sample(p[None].astype(np.float32), 4),
    "ball_query xyz": lambda p: _core.ball_query(p[None].astype(np.float32), cloud()[None, :4].astype(np.float32),
                                                 0.2, 8),
    "ball_query centers": lambda p: _core.ball_query(cloud()[None].astype(np.float32), p[None].astype(np.float32),
                                                     0.2, 8),
}


@pytest.mark.parametrize("value", FAR)
@pytest.mark.parametrize("entry", CORE_ON_POINTS)
def test_core_refuses_far_coordinates(entry, value):
    with np.errstate(over="ignore"):  # 1e155 and 1e308 overflow to inf in float32: refused as well
        with pytest.raises(ValueError, match=r"coordinate|NaN or inf") as info:
            CORE_ON_POINTS[entry](with_value(value))
    assert "row" in str(info.value)


def test_core_names_the_coordinate_and_the_range():
    with pytest.raises(ValueError, match=r"1e\+155.*row 5.*1e7") as info:
        _core.constrained_centroid(with_value(1e155), 0.1, 0.05, 0.05)
    assert "points" in str(info.value)
    with pytest.raises(ValueError, match=r"frame 1 has coordinate 1e\+308"):
        _core.statistical_outlier_removal_frames([cloud(), with_value(1e308)], 10, 2.0)
    with pytest.raises(ValueError, match="NaN or inf"):
        _core.constrained_centroid(with_value(math.nan), 0.1, 0.05, 0.05)
    with pytest.raises(ValueError, match="NaN or inf"):
        _core.NeighborIndex(with_value(-math.inf))


@pytest.mark.parametrize("value", FAR)
def test_public_wrappers_refuse_far_coordinates(value):
    p = with_value(value)
    for call in (lambda: correct_frame(p, 0.1, 0.05, 0.05), lambda: correct_frame(p, 0.1),
                 lambda: statistical_outlier_mask(p), lambda: statistical_outlier_masks([cloud(), p]),
                 lambda: correct_frames([cloud(), p], 0.1, 0.05, 0.05),
                 lambda: correct_frame(p.astype(np.float32) if abs(value) < 3e38 else p, 0.1)):
        with pytest.raises(ValueError, match="coordinate"):
            call()


# --- radii and limits ----------------------------------------------------------------------------

@pytest.mark.parametrize("value", [1e154, 1.3e154, 1e8, 1e308, LIMIT * (1 + 1e-15)])
def test_finite_radii_beyond_the_range_are_refused(value):
    p = cloud()
    for name, args in (("r_t", (value, 0.05, 0.05)), ("y_t", (0.1, value, 0.05)), ("z_t", (0.1, 0.05, value))):
        with pytest.raises(ValueError, match=name):
            _core.constrained_centroid(p, *args)
        with pytest.raises(ValueError, match=name):
            _core.constrained_centroid_frames([p, p], *[[1.0, a] for a in args])
        with pytest.raises(ValueError, match=name):
            correct_frame(p, *args)
        with pytest.raises(ValueError, match=name):
            correct_frames([p, p], *args)
    with pytest.raises(ValueError, match="tolerance"):
        _core.euclidean_clusters(p, value)
    with pytest.raises(ValueError, match=r"\br\b"):
        _core.NeighborIndex(p).radius(p[0], value)
    with np.errstate(over="ignore"):
        as_float32 = np.float32(value)
    if as_float32 > LIMIT:
        with pytest.raises(ValueError, match="radius"):
            _core.ball_query(p[None].astype(np.float32), p[None].astype(np.float32), value, 4)


def test_core_names_the_radius_value():
    with pytest.raises(ValueError, match=r"r_t = 1e\+154"):
        _core.constrained_centroid(cloud(), 1e154, math.inf, math.inf)


def test_inf_stays_allowed_where_it_was():
    p = cloud()
    out, counts = _core.constrained_centroid(p, math.inf, math.inf, math.inf)
    np.testing.assert_allclose(out, np.broadcast_to(p.mean(axis=0), p.shape), rtol=0, atol=1e-15)
    assert (counts == len(p)).all()
    assert len(_core.NeighborIndex(p).radius(p[0], math.inf)) == len(p)
    np.testing.assert_allclose(correct_frame(p, LIMIT), out, rtol=0, atol=1e-15)  # all lie within 1e7 m
    with pytest.raises(ValueError, match="tolerance"):
        _core.euclidean_clusters(p, math.inf)
    with pytest.raises(ValueError, match="radius"):
        _core.ball_query(p[None].astype(np.float32), p[None].astype(np.float32), math.inf, 4)


# --- integer arguments ---------------------------------------------------------------------------

BAD_THREADS = [2**40, -1, 2**70, -(2**70), 1.5, "2", True]

CORE_WITH_THREADS = {
    "statistical_outlier_removal": lambda t: _core.statistical_outlier_removal(cloud(), 10, 2.0, threads=t),
    "statistical_outlier_removal_frames": lambda t: _core.statistical_outlier_removal_frames([cloud()], 10, 2.0,
                                                                                           threads=t),
    "constrained_centroid": lambda t: _core.constrained_centroid(cloud(), 0.1, 0.05, 0.05, threads=t),
    "constrained_centroid_frames": lambda t: _core.constrained_centroid_frames([cloud()], [0.1], [0.1], [0.1],
                                                                             threads=t),
    "farthest_point_sample": lambda t: _core.farthest_point_sample(cloud()[None].astype(np.float32), 4, None, t),
    "ball_query": lambda t: _core.ball_query(cloud()[None].astype(np.float32), cloud()[None].astype(np.float32),
                                             0.2, 4, t),
    "gather_rows": lambda t: _core.gather_rows(cloud()[None].astype(np.float32), np.zeros((1, 2), np.int64), t),
}


@pytest.mark.parametrize("threads", BAD_THREADS, ids=repr)
@pytest.mark.parametrize("entry", CORE_WITH_THREADS)
def test_core_refuses_bad_thread_counts(entry, threads):
    with pytest.raises(ValueError, match="threads must be") as info:
        CORE_WITH_THREADS[entry](threads)
    assert "Invoked with" not in str(info.value)  # no signature dump


@pytest.mark.parametrize("threads", [2**40, -1])
def test_public_wrappers_refuse_bad_thread_counts(threads):
    p = cloud()
    for call in (lambda: correct_frame(p, 0.1, threads=threads), lambda: statistical_outlier_mask(p, threads=threads),
                 lambda: statistical_outlier_masks([p], threads=threads),
                 lambda: correct_frames([p], 0.1, 0.05, 0.05, threads=threads)):
        with pytest.raises(ValueError, match="threads"):
            call()


def test_core_accepts_the_thread_counts_in_range_and_gives_one_answer():
    p = clusters_with_outliers(3000, 1)
    ref = _core.constrained_centroid(p, 0.1, 0.05, 0.05, threads=1)[0]
    for t in (0, 2, np.int64(3), 4096):
        np.testing.assert_array_equal(_core.constrained_centroid(p, 0.1, 0.05, 0.05, threads=t)[0], ref)


@pytest.mark.parametrize("k", [2**40, -1, 0, 2**70, 2.0, "10", True], ids=repr)
def test_core_refuses_bad_k(k):
    p = cloud()
    f = p[None].astype(np.float32)
    for call in (lambda: _core.statistical_outlier_removal(p, k, 2.0),
                 lambda: _core.statistical_outlier_removal_frames([p], k, 2.0),
                 lambda: _core.pcl_statistical_outlier_mask(p, k, 2.0),
                 lambda: _core.NeighborIndex(p).knn(p, k),
                 lambda: _core.ball_query(f, f, 0.2, k)):
        with pytest.raises(ValueError, match=r"\bk\b") as info:
            call()
        assert "Invoked with" not in str(info.value)


def test_core_refuses_other_bad_integers_and_huge_outputs():
    p = cloud()
    f = p[None].astype(np.float32)
    for m in (-1, 2**70, 41):
        with pytest.raises(ValueError, match=r"\bm\b"):
            _core.farthest_point_sample(f, m)
    for min_size in (-1, 2**70, 1.0):
        with pytest.raises(ValueError, match="min_size"):
            _core.euclidean_clusters(p, 0.1, min_size)
    # (1, 40, 2^23) would be 2.5 GiB of indices: refused before anything is allocated.
    with pytest.raises(ValueError, match="2\\^28"):
        _core.ball_query(f, f, 0.2, 2**23)
    with pytest.raises(ValueError, match="std_ratio"):
        _core.statistical_outlier_removal(p, 10, "2.0")
    with pytest.raises(ValueError, match="r_t"):
        _core.constrained_centroid(p, "0.2", 0.05, 0.05)
    with pytest.raises(ValueError, match="definition"):
        _core.statistical_outlier_removal(p, 10, 2.0, 3)
    with pytest.raises(ValueError, match="frames"):
        _core.constrained_centroid_frames(p[0, 0], [0.1], [0.1], [0.1])
    with pytest.raises(ValueError, match="frame 1"):
        _core.statistical_outlier_removal_frames([p, "not a cloud"], 10, 2.0)


# --- inside the range ----------------------------------------------------------------------------

def test_corners_of_the_range_give_exact_answers():
    corners = np.array([[sx, sy, sz] for sx in (-LIMIT, LIMIT) for sy in (-LIMIT, LIMIT) for sz in (-LIMIT, LIMIT)])
    mask, mean, thr = statistical_outlier_mask(corners, k=3, std_ratio=1.0, return_details=True)
    assert mask.all() and (mean == 2 * LIMIT).all() and thr == 2 * LIMIT
    # Nothing else within r_t = 1e7: every corner keeps its place; with no limit all meet in the middle.
    out, counts = correct_frame(corners, LIMIT, LIMIT, LIMIT, return_counts=True)
    np.testing.assert_array_equal(out, corners)
    assert (counts == 1).all()
    out, counts = correct_frame(corners, math.inf, return_counts=True)
    np.testing.assert_array_equal(out, np.zeros_like(corners))
    assert (counts == 8).all()
    # The neighbour index at the corners: the three nearest others at exactly 2e7, the far one at 2e7 sqrt(3).
    idx, dist = _core.NeighborIndex(corners).knn(corners, 8)
    np.testing.assert_array_equal(dist[:, 1:4], 2 * LIMIT)
    np.testing.assert_allclose(dist[:, 7], 2 * LIMIT * math.sqrt(3), rtol=1e-15)


def test_a_cloud_at_the_edge_of_the_range_matches_brute_force():
    rng = np.random.default_rng(5)
    p = np.clip(rng.normal(0, 2e6, (250, 3)) + [7e6, -7e6, 7e6], -LIMIT, LIMIT)
    assert np.abs(p).max() == LIMIT
    for r_t, y_t, z_t in ((LIMIT, LIMIT, LIMIT), (3e6, 1e6, 2e6), (LIMIT, 0.0, math.inf)):
        want, want_counts = brute_correction(p, r_t, y_t, z_t)
        got, counts = correct_frame(p, r_t, y_t, z_t, return_counts=True)
        np.testing.assert_array_equal(counts, want_counts)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-4)
    want_mask, want_mean, _ = brute_sor_pcl(p, 10, 1.0)
    mask, mean, _ = statistical_outlier_mask(p, k=10, std_ratio=1.0, return_details=True)
    np.testing.assert_allclose(mean, want_mean, rtol=1e-12)
    np.testing.assert_array_equal(mask, want_mask)


@pytest.mark.parametrize("exponent", [-40, -10, 3, 21])
def test_sor_masks_and_corrections_scale_exactly_by_powers_of_two(exponent):
    p = clusters_with_outliers(1200, 7)
    s = 2.0 ** exponent
    assert np.abs(p * s).max() <= LIMIT
    mask, mean, thr = statistical_outlier_mask(p, k=10, std_ratio=1.0, return_details=True)
    assert 0 < (~mask).sum()
    smask, smean, sthr = statistical_outlier_mask(p * s, k=10, std_ratio=1.0, return_details=True)
    np.testing.assert_array_equal(smask, mask)
    np.testing.assert_array_equal(smean, mean * s)
    assert sthr == thr * s
    np.testing.assert_array_equal(statistical_outlier_mask(p * s, 8, 2.0, "open3d"),
                                  statistical_outlier_mask(p, 8, 2.0, "open3d"))
    out, counts = correct_frame(p, 0.1, 0.03, 0.05, return_counts=True)
    sout, scounts = correct_frame(p * s, 0.1 * s, 0.03 * s, 0.05 * s, return_counts=True)
    np.testing.assert_array_equal(scounts, counts)
    np.testing.assert_array_equal(sout, out * s)


def test_a_tiny_radius_far_from_the_origin_keeps_every_point():
    p = np.repeat(np.random.default_rng(8).normal(0, 3e6, (30, 3)), 2, axis=0)
    for r in (1e-305, 5e-324):
        out, counts = correct_frame(p, r, r, r, return_counts=True)
        np.testing.assert_array_equal(out, p)
        assert (counts == 2).all()
