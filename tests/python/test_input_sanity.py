"""Absurd times, coordinates and parameters: clear refusals that name the likely cause, and
no allocation that follows a hostile time span."""
import re
import tracemalloc

import numpy as np
import pytest

import sprintblur
from sprintblur import _validation, filters
from sprintblur import _core
from sprintblur.background import background_mask
from sprintblur.extraction import extract_runner
from sprintblur.frames import split_frames
from sprintblur.pipeline import FrameParameters
from sprintblur.plausibility import check_track
from sprintblur.study import run_study
from sprintblur.sim.synthetic import runner_stream, scene_stream


def _stream(n=400, span=2.0, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)), np.sort(rng.uniform(0, span, n))


def test_a_stray_timestamp_days_away_is_refused_naming_the_gap():
    p, t = _stream()
    t = np.r_[t, t[-1] + 11.6 * 86400]
    p = np.r_[p, [[0.0, 0.0, 0.0]]]
    tracemalloc.start()
    with pytest.raises(ValueError, match=r"one gap of .* after point 399.*stray or corrupt timestamp"):
        split_frames(p, t)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6


def test_occupied_frames_equal_the_non_empty_frames_of_the_full_split():
    for seed in range(5):
        p, t = _stream(3000, 3.0, seed)
        t[500:900] = t[500]               # a burst at one instant
        t[1000:1010] = 0.05 * 21          # points exactly on a boundary
        t = np.sort(t)
        full = [f for f in split_frames(p, t, t0=-0.01) if len(f)]
        occupied = split_frames(p, t, t0=-0.01, keep_empty=False)
        assert [f.index for f in full] == [f.index for f in occupied]
        for a, b in zip(full, occupied):
            assert np.array_equal(a.source_indices, b.source_indices)
            assert (a.t_start, a.t_end) == (b.t_start, b.t_end)
            assert np.array_equal(a.points, b.points)


def test_occupied_frames_skip_a_long_gap_without_allocating():
    p, t = _stream()
    t = np.r_[t, 1e9]
    p = np.r_[p, [[0.0, 0.0, 0.0]]]
    tracemalloc.start()
    frames = split_frames(p, t, keep_empty=False)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6
    assert sum(len(f) for f in frames) == len(t)
    assert frames[-1].index == int(np.floor((1e9 - t[0]) / 0.05))


def test_t0_after_the_last_time_names_t0():
    p, t = _stream()
    with pytest.raises(ValueError, match=r"t0 = 5.0 s is after the last time"):
        split_frames(p, t, t0=5.0)
    with pytest.raises(ValueError, match="n_frames must be an integer"):
        split_frames(p, t, n_frames="3")


@pytest.mark.parametrize("scale, cause", [(1e9, "nanoseconds"), (1e12, "nanoseconds")])
def test_epoch_nanoseconds_given_as_seconds_are_refused(scale, cause):
    p, t = _stream()
    with pytest.raises(ValueError, match=cause):
        split_frames(p, 1.7e9 * scale + t * scale)


@pytest.mark.parametrize("value", [1e8, -3e7, 1e155, 1e308])
def test_coordinates_beyond_the_range_are_refused(value):
    p, _ = _stream(50)
    p[7, 1] = value
    for call in (lambda: filters.correct_frame(p, 0.3, 0.05, 0.05),
                 lambda: filters.statistical_outlier_mask(p),
                 lambda: sprintblur.correct_frames([p], 0.3, 0.05, 0.05)):
        with pytest.raises(ValueError, match=r"beyond .*\(row 7"):
            call()


def test_the_edge_of_the_coordinate_range_still_works():
    p, _ = _stream(60)
    far = p * 0.1 + np.array([_validation.COORDINATE_LIMIT - 10.0, 0.0, 0.0])
    near = p * 0.1
    a = filters.correct_frame(far, 0.2, 0.1, 0.1) - far
    b = filters.correct_frame(near, 0.2, 0.1, 0.1) - near
    assert np.allclose(a, b, atol=1e-6)   # the same neighbourhoods, to float64's precision at 1e7 m
    assert np.array_equal(filters.statistical_outlier_mask(far), filters.statistical_outlier_mask(near))


@pytest.mark.parametrize("kwargs, match", [
    ({"r_t": "0.2"}, "r_t must be a number"),
    ({"r_t": True}, "r_t must be a number"),
    ({"r_t": 1.3e154}, "r_t = .* beyond"),
    ({"r_t": 0.2, "y_t": 2e7}, "y_t = .* beyond"),
    ({"r_t": 0.2, "threads": 2 ** 40}, "threads must be in 0..4096"),
    ({"r_t": 0.2, "threads": -1}, "threads must be in 0..4096"),
    ({"r_t": 0.2, "threads": 1.5}, "threads must be an integer"),
])
def test_bad_parameters_are_value_errors(kwargs, match):
    p, _ = _stream(50)
    with pytest.raises(ValueError, match=match):
        filters.correct_frame(p, **kwargs)


def test_per_frame_parameters_refuse_strings_and_wrong_lengths():
    p, _ = _stream(50)
    with pytest.raises(ValueError, match="r_t must be numbers"):
        filters.correct_frames([p, p], ["0.2", "0.3"], 0.05, 0.05)
    with pytest.raises(ValueError, match=r"one per frame \(2\)"):
        filters.correct_frames([p, p], [0.2, 0.3, 0.4], 0.05, 0.05)
    with pytest.raises(ValueError, match="threads must be in"):
        filters.statistical_outlier_masks([p], threads=2 ** 40)


def _brute_voxel_ids(points, size):
    cells = np.floor(points / size).astype(np.int64)
    return np.unique(cells, axis=0, return_inverse=True)[1].reshape(-1)


@pytest.mark.parametrize("size", [0.15, 1e-3, 1e-5])
def test_voxels_never_alias_across_the_coordinate_range(size):
    rng = np.random.default_rng(3)
    base = rng.integers(-3, 3, (200, 3)) * size
    # A 21-bit packing would alias cells 2**21 apart (about 315 km at 0.15 m).
    shifts = np.array([[0, 0, 0], [2 ** 21 * size, 0, 0], [0, 2 ** 21 * size, 0], [9.9e6, -9.9e6, 9.9e6]])
    pts = np.concatenate([base + s for s in shifts])
    # Each point alone in its own window: a voxel's window count is how many points share it.
    occupancy = _core.VoxelOccupancy(size, 1.0, 0.0)
    occupancy.add(pts, np.arange(len(pts), dtype=float))
    ref = _brute_voxel_ids(pts, size)
    assert occupancy.voxels == len(np.unique(ref))
    np.testing.assert_array_equal(occupancy.window_counts(pts), np.bincount(ref)[ref])


def test_a_pause_in_the_recording_does_not_turn_the_background_into_foreground():
    pts, t, is_runner = scene_stream(duration=6.0, background_points=30000)
    base = background_mask(pts, t)
    late = t >= t[0] + 3.0                          # on a window boundary
    t_gap = t + np.where(late, 3600.0, 0.0)        # the sensor paused for an hour half-way
    gapped = background_mask(pts, t_gap)
    assert base[~is_runner].mean() > 0.3 and not base[is_runner].any()
    # The same windows: equal but for points within rounding of a window's edge.
    assert np.mean(gapped == base) > 0.999


def test_extraction_with_a_stray_point_days_later_stays_small():
    pts, t, is_runner = scene_stream(duration=3.0, background_points=30000)
    pts = np.r_[pts, [[1.0, 1.0, 1.0]]]
    t = np.r_[t, t[-1] + 11.6 * 86400]
    tracemalloc.start()
    found = extract_runner(pts, t)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 300e6
    assert found.mask[:-1][is_runner].mean() > 0.8


def test_a_file_without_per_point_time_is_named_as_such():
    p, _ = _stream(5000)
    with pytest.raises(ValueError, match="no per-point time"):
        run_study(points=p, times=np.zeros(len(p)), methods=["proposed"])
    with pytest.raises(ValueError, match="less than two 50 ms frames"):
        run_study(points=p, times=np.linspace(0, 0.04, len(p)), methods=["proposed"], selection="given")


def test_a_track_no_sprinter_can_run_is_refused_with_its_cause():
    pts, t = runner_stream(duration=3.0, points_at_10m=20000)
    ok = run_study(points=pts, times=t, methods=["proposed"], selection="given")
    assert ok.warnings == []
    # Milliseconds read as centiseconds: the same run ten times as fast.
    with pytest.raises(ValueError, match=r"implausible runner track: .*faster than any sprinter"):
        run_study(points=pts, times=t / 10, methods=["proposed"], selection="given")
    kept = run_study(points=pts, times=t / 10, methods=["proposed"], selection="given", check_plausible=False)
    assert any("r_t reaches" in w for w in kept.warnings)
    assert any(n.startswith("warning: ") for n in kept.notes)


def test_an_implausible_track_is_refused_before_any_method_runs(monkeypatch):
    import dataclasses

    from sprintblur import methods

    pts, t = runner_stream(duration=3.0, points_at_10m=20000)
    ran = []
    entry = methods.REGISTRY["proposed"]
    spy = dataclasses.replace(entry, apply=lambda w, idx: ran.append(len(idx)) or entry.apply(w, idx))
    monkeypatch.setitem(methods.REGISTRY, "proposed", spy)
    with pytest.raises(ValueError, match="implausible runner track"):
        run_study(points=pts, times=t / 10, methods=["proposed"], selection="given")
    assert ran == []
    run_study(points=pts, times=t, methods=["proposed"], selection="given")
    assert len(ran) == 1 and ran[0] > 10       # the spy is the entry the chain applies


def _params(centroid, t, r_t=0.3, y_t=0.05, z_t=0.05):
    n = len(t)
    full = lambda v: np.full(n, v, float)
    return FrameParameters(np.arange(n), np.asarray(t, float), full(r_t), full(y_t), full(z_t),
                           full(100), full(90), full(90), np.asarray(centroid, float), np.full((n, 3), np.nan))


def test_check_track_flags_jumps_and_thresholds_beyond_a_body():
    t = np.arange(20) * 0.05
    run = np.stack([8.0 * t, np.zeros(20), np.ones(20)], 1)
    assert check_track(_params(run, t), 0.05) == []
    jumped = run.copy()
    jumped[10:, 1] += 4.0                      # the track moves to an object 4 m aside
    assert any(re.search(r"jumps 4\.0\d m between frames 9 and 10", p) for p in check_track(_params(jumped, t), 0.05))
    wide = check_track(_params(run, t, y_t=13.6, z_t=0.9), 0.05)
    assert any(p.startswith("y_t reaches 13.600 m") for p in wide)
    assert any(p.startswith("z_t reaches 0.900 m") for p in wide)
    fast = check_track(_params(run, t, r_t=16.0), 0.05)
    assert any("r_t reaches 16.000 m a frame (320.0 m/s)" in p for p in fast)


@pytest.mark.slow
def test_the_default_recording_is_plausible():
    from sprintblur.sim import default_recording
    sim = default_recording()
    job = run_study(points=sim.points_track(), times=sim.times, methods=["proposed"])
    assert job.warnings == []


def test_a_stray_package_days_later_is_noted_and_cut_around():
    pts, t = runner_stream(duration=2.0, points_at_10m=20000)
    pts = np.r_[pts, pts[-5:] + [100.0, 0.0, 0.0]]
    t = np.r_[t, t[-1] + 11.6 * 86400 + np.arange(5) * 1e-6]
    job = run_study(points=pts, times=t, methods=["proposed"], selection="given", config=sprintblur.ChainConfig(drop_sparse_frames=True))
    assert any("times jump by 1.00224e+06 s" in n for n in job.notes)
