import math
import threading

import numpy as np
import pytest

import sprintblur
from reference import brute_correction, clusters_with_outliers
from sprintblur.sim.synthetic import runner_like_cloud

INF = math.inf
REGIONS = [(0.0, 0.0, 0.0), (0.05, 0.01, 0.01), (0.2, 0.05, 0.03), (0.5, INF, INF), (0.3, 0.0, INF),
           (INF, 0.1, 0.1), (INF, INF, INF), (0.4, 0.05, 0.05), (0.1, 1e-3, 0.2)]


def clouds():
    rng = np.random.default_rng(0)
    yield "gaussian", rng.normal(0, [0.3, 0.2, 0.5], (600, 3))
    yield "clusters", clusters_with_outliers(500, 1)
    yield "runner", runner_like_cloud(1200, seed=2)
    base = rng.normal(0, 0.1, (150, 3))
    yield "duplicates", np.concatenate([base, base, base[:50]])
    g = np.stack(np.meshgrid(*[np.arange(6) * 0.05] * 3, indexing="ij"), -1).reshape(-1, 3)
    yield "grid", g


@pytest.mark.parametrize("name,pts", list(clouds()), ids=lambda v: v if isinstance(v, str) else "")
@pytest.mark.parametrize("region", REGIONS, ids=str)
def test_equals_brute_force(name, pts, region):
    want, want_counts = brute_correction(pts, *region)
    got, counts = sprintblur.correct_frame(pts, *region, return_counts=True)
    np.testing.assert_array_equal(counts, want_counts)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_lonely_points_stay_and_pairs_meet():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 5, 0]])
    np.testing.assert_array_equal(sprintblur.correct_frame(pts, 0.5), pts)
    out = sprintblur.correct_frame(pts, 1.0)
    np.testing.assert_array_equal(out[:2], [[0.5, 0, 0], [0.5, 0, 0]])
    # y_t keeps apart what the sphere alone would merge.
    side = np.array([[0.0, 0, 0], [0.0, 0.1, 0]])
    np.testing.assert_array_equal(sprintblur.correct_frame(side, 0.5, y_t=0.05), side)
    np.testing.assert_allclose(sprintblur.correct_frame(side, 0.5, y_t=0.1), [[0, 0.05, 0]] * 2)


def test_previous_method_is_the_unlimited_sphere():
    pts = runner_like_cloud(800, seed=3)
    np.testing.assert_array_equal(sprintblur.correct_frame_previous(pts, 0.3),
                                  sprintblur.correct_frame(pts, 0.3, INF, INF))


def test_order_invariance():
    pts = runner_like_cloud(1500, seed=4)
    perm = np.random.default_rng(5).permutation(len(pts))
    a = sprintblur.correct_frame(pts, 0.35, 0.04, 0.04)
    b = sprintblur.correct_frame(pts[perm], 0.35, 0.04, 0.04)
    np.testing.assert_allclose(b, a[perm], rtol=0, atol=1e-12)


def test_dtypes_and_strides():
    pts = runner_like_cloud(500, seed=6)
    out64 = sprintblur.correct_frame(pts, 0.2, 0.05, 0.05)
    f32 = pts.astype(np.float32)
    out32 = sprintblur.correct_frame(f32, 0.2, 0.05, 0.05)
    assert out32.dtype == np.float32 and out64.dtype == np.float64
    np.testing.assert_allclose(out32, brute_correction(f32.astype(np.float64), 0.2, 0.05, 0.05)[0].astype(np.float32))
    wide = np.zeros((500, 7))
    wide[:, 2:5] = pts
    strided = wide[:, 2:5]
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(sprintblur.correct_frame(strided, 0.2, 0.05, 0.05), out64)
    np.testing.assert_array_equal(sprintblur.correct_frame(np.asfortranarray(pts), 0.2, 0.05, 0.05), out64)
    # The caller's array is never modified.
    before = pts.copy()
    sprintblur.correct_frame(pts, 0.5)
    np.testing.assert_array_equal(pts, before)


def test_empty_and_single():
    assert sprintblur.correct_frame(np.zeros((0, 3)), 0.5).shape == (0, 3)
    assert sprintblur.correct_frame(np.zeros((0, 3), np.float32), 0.5).dtype == np.float32
    np.testing.assert_array_equal(sprintblur.correct_frame([[1.0, 2.0, 3.0]], 0.5), [[1, 2, 3]])


def test_batch_equals_single_and_threads_agree():
    frames = [runner_like_cloud(n, seed=s) for s, n in enumerate([300, 900, 50, 1200])]
    r, y, z = [0.2, 0.3, 0.1, 0.4], [0.02, 0.05, INF, 0.03], [0.03, 0.02, 0.1, INF]
    batch = sprintblur.correct_frames(frames, r, y, z, threads=3)
    for f, ri, yi, zi, b in zip(frames, r, y, z, batch):
        np.testing.assert_array_equal(b, sprintblur.correct_frame(f, ri, yi, zi))
    big = runner_like_cloud(30000, seed=9)
    np.testing.assert_array_equal(sprintblur.correct_frame(big, 0.3, 0.04, 0.04, threads=1),
                                  sprintblur.correct_frame(big, 0.3, 0.04, 0.04, threads=4))


def test_safe_from_many_python_threads():
    frames = [runner_like_cloud(2000, seed=s) for s in range(6)]
    want = [sprintblur.correct_frame(f, 0.4, 0.05, 0.05) for f in frames]
    got = [None] * len(frames)
    errors = []

    def work(i):
        try:
            for _ in range(3):
                got[i] = sprintblur.correct_frame(frames[i], 0.4, 0.05, 0.05)
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(frames))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("bad,match", [
    (np.zeros((5, 2)), r"shape \(N, 3\)"),
    (np.zeros(3), r"shape \(N, 3\)"),
    (np.zeros((2, 3, 1)), r"shape \(N, 3\)"),
    (np.array([[0, 0, np.nan]]), "NaN or inf"),
    (np.array([[0, 0, 0], [np.inf, 0, 0]]), r"NaN or inf \(first at row 1\)"),
    (np.array([["a", "b", "c"]]), "dtype"),
    (np.zeros((2, 3), complex), "dtype"),
])
def test_bad_points(bad, match):
    with pytest.raises(ValueError, match=match):
        sprintblur.correct_frame(bad, 0.5)


@pytest.mark.parametrize("kwargs,match", [
    (dict(r_t=-0.1), "r_t"), (dict(r_t=float("nan")), "r_t"), (dict(r_t="big"), "r_t"),
    (dict(r_t=0.1, y_t=-1), "y_t"), (dict(r_t=0.1, z_t=float("nan")), "z_t"),
])
def test_bad_region(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sprintblur.correct_frame(np.zeros((4, 3)), **kwargs)


def test_batch_errors_name_the_frame():
    with pytest.raises(ValueError, match="frame 1"):
        sprintblur.correct_frames([np.zeros((3, 3)), np.full((3, 3), np.nan)], 0.1, 0.1, 0.1)
    with pytest.raises(ValueError, match=r"r_t\[1\]"):
        sprintblur.correct_frames([np.zeros((3, 3))] * 2, [0.1, -1.0], 0.1, 0.1)


def test_heavy_work_releases_the_gil():
    # While one thread runs a long correction, Python code in another thread keeps running:
    # with the GIL held it could not take a single step until the call returned.
    big = runner_like_cloud(150000, seed=11)
    started, done = threading.Event(), threading.Event()
    steps = 0

    def work():
        started.set()
        sprintblur.correct_frame(big, 2.0, 0.5, 0.5)  # large region: a long call
        done.set()

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    while not done.is_set():
        steps += 1
    t.join()
    assert steps > 1000
