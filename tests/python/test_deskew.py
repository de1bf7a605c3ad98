"""Per-point-time motion compensation ("deskew"): exact on rigid motion, 3-D, and as safe as
the other methods."""
import threading

import numpy as np
import pytest

from sprintblur import _core
from sprintblur.config import ChainConfig, METHODS
from sprintblur.deskew import deskew_frames, fit_body_track
from sprintblur.frames import Frame
from sprintblur.sprint_model import distance as sprint_distance
from sprintblur.pipeline import process_frames, process_sequence

D = 0.05  # frame duration


def body_shape(n=500, seed=0):
    """A person-sized cloud (0.4 x 0.5 x 1.7 m), fixed in the body's own frame."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u * [0.2, 0.25, 0.85] + [0.0, 0.0, 0.9]


def rigid_frames(track, n_frames=14, t0=0.0, seed=0):
    """Frames of a rigid body whose reference point follows track(t) -> (n, 3); every frame
    samples the same body points at their own times. Returns (frames, truth at t_ref)."""
    shape = body_shape(seed=seed)
    rng = np.random.default_rng(seed + 1)
    frames, truth = [], []
    for k in range(n_frames):
        start = t0 + k * D
        t = np.sort(start + D * rng.random(len(shape)))
        pts = shape + track(t)
        f = Frame(k, start, start + D, pts, t, np.arange(len(shape)))
        frames.append(f)
        truth.append(shape + track(np.array([f.t_ref]))[0])
    return frames, truth


def run(frames, method="deskew", **cfg):
    # SOR keeps every point of these clean clouds, so each frame's centroid is the body's.
    cfg.setdefault("sor_std_ratio", 1e6)
    return process_frames(frames, [f.t_ref for f in frames], method, ChainConfig(**cfg))


def max_error(res, truth):
    return max(float(np.abs(out - truth[i][kept]).max()) for i, (out, kept) in enumerate(zip(res.frames, res.kept)))


def raw_error(frames, truth):
    return max(float(np.abs(f.points - t).max()) for f, t in zip(frames, truth))


def test_methods_listed_once():
    assert "deskew" in METHODS and "deskew+proposed" in METHODS
    assert len(set(METHODS)) == len(METHODS)


@pytest.mark.parametrize("limbs", [True, False])
@pytest.mark.parametrize("track_form", ["sprint", "local"])
def test_rigid_body_constant_velocity_restored(limbs, track_form):
    v = np.array([8.0, 0.6, -0.1])
    frames, truth = rigid_frames(lambda t: np.outer(t, v) + [3.0, 0.2, 0.0])
    assert raw_error(frames, truth) > 0.15   # the blur is there
    res = run(frames, deskew_limbs=limbs, deskew_track=track_form)
    assert max_error(res, truth) < 1e-9


def test_rigid_body_on_sprint_track_restored():
    # Acceleration: x follows the sprint model, from the start; y, z drift slowly.
    def track(t):
        x = 1.0 + sprint_distance(t, 9.5, 1.1, -0.1)
        return np.stack([x, 0.05 + 0.1 * t, 0.02 * t], axis=1)

    frames, truth = rigid_frames(track, n_frames=30)
    res = run(frames)
    assert max_error(res, truth) < 1e-9
    # The fitted sprint model is the one the body ran.
    frames_only = run(frames, deskew_limbs=False)
    assert max_error(frames_only, truth) < 1e-9


def test_sprint_acceleration_needs_more_than_constant_velocity():
    # A first-degree local track (constant velocity per window) without the sprint model leaves
    # an error on an accelerating run that the default track does not.
    def track(t):
        x = sprint_distance(t, 10.0, 0.6, 0.0)
        return np.stack([x, np.zeros_like(t), np.zeros_like(t)], axis=1)

    frames, truth = rigid_frames(track, n_frames=20)
    assert max_error(run(frames, deskew_track="local", deskew_degree=1, deskew_window=3), truth) > 1e-4
    assert max_error(run(frames), truth) < 1e-9


def test_curved_path_compensates_y():
    # The reference point runs a circle of radius 20 m at 8 m/s: heading changes, y moves fast.
    radius, speed = 20.0, 8.0

    def track(t):
        a = speed * (t + 1.0) / radius
        return np.stack([radius * np.sin(a), radius * (1 - np.cos(a)), np.zeros_like(a)], axis=1)

    frames, truth = rigid_frames(track, n_frames=14)
    # The limbs' mean-shift adds millimetres where the local tracks of neighbouring frames differ.
    assert max_error(run(frames), truth) < 1e-2
    res = run(frames, deskew_limbs=False)
    y_err = max(float(np.abs(o[:, 1] - truth[i][k, 1]).max()) for i, (o, k) in enumerate(zip(res.frames, res.kept)))
    assert max_error(res, truth) < 5e-4
    # Compensating x alone (the same shift without its y, z parts) fails.
    x_only_y_err = 0.0
    for i, (o, k) in enumerate(zip(res.frames, res.kept)):
        raw = frames[i].points[k]
        x_only = raw.copy()
        x_only[:, 0] = o[:, 0]
        x_only_y_err = max(x_only_y_err, float(np.abs(x_only[:, 1] - truth[i][k, 1]).max()))
    assert x_only_y_err > 0.05
    assert y_err < 5e-4


def test_limbs_move_relative_to_the_body():
    # Body at constant velocity; a compact "foot" moves 6 m/s faster than it. The whole-body
    # step leaves the foot blurred; the limb step removes most of that.
    rng = np.random.default_rng(3)
    shape = body_shape(800, seed=3)
    foot = rng.normal(scale=0.02, size=(150, 3)) + [0.0, 0.15, 0.1]
    v_body, v_foot = np.array([7.0, 0.0, 0.0]), np.array([6.0, 0.0, 1.0])
    frames, truth = [], []
    for k in range(12):
        start = k * D
        t_b = np.sort(start + D * rng.random(len(shape)))
        t_f = np.sort(start + D * rng.random(len(foot)))
        t_ref = start + D / 2
        pts = np.vstack([shape + np.outer(t_b, v_body), foot + np.outer(t_f, v_body + v_foot)])
        times = np.concatenate([t_b, t_f])
        order = np.argsort(times, kind="stable")
        frames.append(Frame(k, start, start + D, pts[order], times[order], np.arange(len(pts))))
        tr = np.vstack([shape + t_ref * v_body, foot + t_ref * (v_body + v_foot)])
        truth.append(tr[order])

    def foot_error(res):
        errs = []
        for i, (o, k) in enumerate(zip(res.frames, res.kept)):
            near_foot = np.linalg.norm(truth[i][k] - (foot.mean(axis=0) + frames[i].t_ref * (v_body + v_foot)),
                                       axis=1) < 0.1
            errs.append(np.linalg.norm(o[near_foot] - truth[i][k][near_foot], axis=1).mean())
        return float(np.mean(errs[1:-1]))

    whole = foot_error(run(frames, deskew_limbs=False))
    assert whole > 0.05
    for cell in (0.0, 0.075):  # one match per point, or per cell
        limbs = foot_error(run(frames, deskew_limbs=True, deskew_flow_cell=cell))
        assert limbs < 0.5 * whole, (cell, whole, limbs)


def test_frames_without_times_are_refused():
    frames, _ = rigid_frames(lambda t: np.outer(t, [8.0, 0, 0]))
    arrays = [f.points for f in frames]
    for method in ("deskew", "deskew+proposed"):
        with pytest.raises(ValueError, match="needs per-point time"):
            process_frames(arrays, [f.t_ref for f in frames], method)
    # The other methods still take plain arrays.
    assert process_frames(arrays, [f.t_ref for f in frames], "proposed").n_frames == len(frames)


def test_times_must_match_points():
    frames, _ = rigid_frames(lambda t: np.outer(t, [8.0, 0, 0]), n_frames=4)
    bad = Frame(1, frames[1].t_start, frames[1].t_end, frames[1].points, frames[1].times[:-1],
                frames[1].source_indices)
    with pytest.raises(ValueError, match="times"):
        run([frames[0], bad] + frames[2:])
    nan_t = frames[2].times.copy()
    nan_t[3] = np.nan
    bad = Frame(2, frames[2].t_start, frames[2].t_end, frames[2].points, nan_t, frames[2].source_indices)
    with pytest.raises(ValueError, match="NaN"):
        run(frames[:2] + [bad] + frames[3:])


def test_empty_and_tiny_frames_as_the_other_methods():
    frames, truth = rigid_frames(lambda t: np.outer(t, [6.0, 0, 0]), n_frames=10)
    tiny = Frame(4, frames[4].t_start, frames[4].t_end, frames[4].points[:3], frames[4].times[:3],
                 frames[4].source_indices[:3])
    empty = Frame(6, frames[6].t_start, frames[6].t_end, frames[6].points[:0], frames[6].times[:0],
                  frames[6].source_indices[:0])
    mixed = frames[:4] + [tiny] + frames[5:6] + [empty] + frames[7:]
    for method in ("proposed", "deskew"):
        with pytest.raises(ValueError, match="fewer than 11 points"):
            run(mixed, method)
    res = run(mixed, "deskew", drop_sparse_frames=True)
    assert list(res.params.frame_index) == [0, 1, 2, 3, 5, 7, 8, 9]
    keep = [0, 1, 2, 3, 5, 7, 8, 9]
    assert max_error(res, [truth[i] for i in keep]) < 1e-9
    with pytest.raises(ValueError, match="at least two frames"):
        run(mixed[:1], "deskew")


def test_empty_frames_inside_deskew_frames():
    frames, _ = rigid_frames(lambda t: np.outer(t, [6.0, 0, 0]), n_frames=8)
    pts = [f.points for f in frames]
    tim = [f.times for f in frames]
    pts[3], tim[3] = pts[3][:0], tim[3][:0]
    out = deskew_frames(pts, tim, [f.t_ref for f in frames])
    assert out.frames[3].shape == (0, 3)
    assert all(o.shape == p.shape for o, p in zip(out.frames, pts))


def test_order_invariance():
    frames, _ = rigid_frames(lambda t: np.outer(t, [7.0, 0.3, 0]) + np.sin(9 * t)[:, None] * [0, 0.1, 0.05],
                             n_frames=10)
    rng = np.random.default_rng(5)
    base = run(frames, "deskew+proposed")
    perms = [rng.permutation(len(f)) for f in frames]
    shuffled = [Frame(f.index, f.t_start, f.t_end, f.points[p], f.times[p], f.source_indices[p])
                for f, p in zip(frames, perms)]
    res = run(shuffled, "deskew+proposed")
    for i, p in enumerate(perms):
        inverse = np.argsort(p)
        # Kept points in the original order of frame i.
        got = np.full((len(p), 3), np.nan)
        got[res.kept[i]] = res.frames[i]
        want = np.full((len(p), 3), np.nan)
        want[base.kept[i]] = base.frames[i]
        np.testing.assert_allclose(got[inverse], want, rtol=0, atol=1e-9)


def test_threads_agree_and_calls_from_many_threads_are_safe():
    frames, _ = rigid_frames(lambda t: np.outer(t, [7.0, 0.3, 0]) + np.sin(9 * t)[:, None] * [0, 0.1, 0.05],
                             n_frames=10)
    one = run(frames, threads=1)
    many = run(frames, threads=3)
    for a, b in zip(one.frames, many.frames):
        np.testing.assert_array_equal(a, b)
    inputs = [rigid_frames(lambda t, s=s: np.outer(t, [6.0 + s, 0.2 * s, 0]), n_frames=8, seed=s)[0]
              for s in range(4)]
    expected = [run(f).frames for f in inputs]
    results = [None] * len(inputs)

    def work(i):
        results[i] = run(inputs[i], threads=2).frames

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(inputs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for got, want in zip(results, expected):
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)


def test_process_sequence_carries_times():
    frames, truth = rigid_frames(lambda t: np.outer(t, [8.0, 0.5, 0]), n_frames=8)
    points = np.vstack([f.points for f in frames])
    times = np.concatenate([f.times for f in frames])
    res = process_sequence(points, times, method="deskew", config=ChainConfig(sor_std_ratio=1e6), t0=0.0, n_frames=8)
    assert res.n_frames == 8
    assert max_error(res, truth) < 1e-9
    assert res.timings["deskew"] > 0
    assert res.method_seconds_per_frame() > 0


def test_deskew_then_proposed_uses_parameters_of_the_compensated_frames():
    frames, _ = rigid_frames(lambda t: np.outer(t, [8.0, 0.0, 0]), n_frames=10)
    res = run(frames, "deskew+proposed", deskew_r_floor=0.05)
    prop = run(frames, "proposed")
    # Rigid motion leaves no residual motion: r_t sits at its floor, far below the body's step.
    np.testing.assert_allclose(res.params.r_t, 0.05)
    assert np.all(prop.params.r_t > 0.3)
    assert np.all(res.params.y_t >= 0.02) and np.all(res.params.z_t >= 0.02)


def test_body_track_and_core_argument_checks():
    with pytest.raises(ValueError, match="track form"):
        fit_body_track(np.zeros((4, 3)), [np.zeros(2)] * 4, form="spline")
    with pytest.raises(ValueError, match="two frames"):
        fit_body_track(np.full((3, 3), np.nan), [np.zeros(2)] * 3)
    with pytest.raises(ValueError, match="deskew_track"):
        ChainConfig(deskew_track="x")
    with pytest.raises(ValueError, match="deskew_flow_radius"):
        ChainConfig(deskew_flow_radius=0.0)
    with pytest.raises(ValueError, match="deskew_limbs"):
        ChainConfig(deskew_limbs=1)
    for bad in (-0.1, 1e-9, float("nan"), True):
        with pytest.raises(ValueError, match="deskew_flow_cell"):
            ChainConfig(deskew_flow_cell=bad)
    pts = [np.zeros((3, 3)), np.ones((2, 3))]
    with pytest.raises(ValueError, match="radius"):
        _core.residual_velocities(pts, [0.0, 0.05], np.zeros((2, 3)), 0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        _core.residual_velocities(pts, [0.0, 0.0], np.zeros((2, 3)), 0.1)
    with pytest.raises(ValueError, match="body"):
        _core.residual_velocities(pts, [0.0, 0.05], np.zeros((3, 3)), 0.1)
    with pytest.raises(ValueError, match="1e7"):
        _core.residual_velocities([np.full((2, 3), 3e7), pts[1]], [0.0, 0.05], np.zeros((2, 3)), 0.1)
    with pytest.raises(ValueError, match="cell"):
        _core.residual_velocities(pts, [0.0, 0.05], np.zeros((2, 3)), 0.1, cell=-1.0)
    with pytest.raises(ValueError, match="times"):
        _core.residual_velocities(pts, [0.0, 0.05], np.zeros((2, 3)), 0.1, times=[np.zeros(3)])
    with pytest.raises(ValueError, match="times of frame 1"):
        _core.residual_velocities(pts, [0.0, 0.05], np.zeros((2, 3)), 0.1, times=[np.zeros(3), np.zeros(5)])


@pytest.mark.slow
def test_on_a_simulated_run_deskew_beats_the_paper():
    from sprintblur.sim import simulate
    from sprintblur.study import run_study

    rec = simulate(n_frames=16, t_start=2.0, seed=2)
    study = run_study(rec, selection="region", methods=("sor", "proposed", "deskew"), check_plausible=False)
    err = {m: g["summary"]["all"]["mean_error"] for m, g in study.geometry.items()}
    # Measured on the calibrated simulator: 0.031 against 0.041 (0.75) and 0.7 on the original models.
    assert err["deskew"] < 0.8 * err["proposed"] < err["sor"]


def test_standing_body_skips_the_sprint_fit():
    # No advance along x: the sprint model is not fitted (it degenerates), the local fits hold
    # the body exactly where it stands.
    rng = np.random.default_rng(8)
    times = [k * D + D * rng.random(40) for k in range(20)]
    c = np.tile([5.0, 0.2, 1.0], (20, 1)) + rng.normal(scale=1e-3, size=(20, 3))
    track = fit_body_track(c, times)
    assert track.sprint is None
    for k in range(20):
        assert np.abs(track.position(k, times[k]) - c[k]).max() < 5e-3
