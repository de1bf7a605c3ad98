import math

import numpy as np
import pytest

import sprintblur
from sprintblur.config import ChainConfig
from sprintblur.pipeline import process_frames, process_sequence
from sprintblur.sim.synthetic import runner_stream


@pytest.fixture(scope="module")
def stream():
    return runner_stream(duration=2.0, seed=1)


@pytest.fixture(scope="module")
def results(stream):
    return {m: process_sequence(*stream, method=m) for m in ("none", "sor", "previous", "proposed")}


def test_every_method_on_the_same_frames(stream, results):
    pts, t = stream
    frames = sprintblur.frames.split_frames(pts, t)
    assert all(r.n_frames == len(frames) == 40 for r in results.values())
    raw, sor, prev, prop = (results[m] for m in ("none", "sor", "previous", "proposed"))
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(raw.frames[k], f.points)
        mask = sprintblur.statistical_outlier_mask(f.points)
        np.testing.assert_array_equal(sor.frames[k], f.points[mask])
        np.testing.assert_array_equal(prev.kept[k], np.flatnonzero(mask))
        p = prop.params
        np.testing.assert_array_equal(prev.frames[k], sprintblur.correct_frame(f.points[mask], p.r_t[k]))
        np.testing.assert_array_equal(prop.frames[k],
                                      sprintblur.correct_frame(f.points[mask], p.r_t[k], p.y_t[k], p.z_t[k]))
    np.testing.assert_array_equal(prop.params.n_raw, [len(f) for f in frames])
    assert (prop.params.n_sor <= prop.params.n_raw).all() and (prop.params.n_out == prop.params.n_sor).all()
    # The parameters do not depend on the method applied.
    for m in ("none", "sor", "previous"):
        np.testing.assert_array_equal(results[m].params.r_t, prop.params.r_t)


def test_parameters_follow_the_sprint(results):
    p = results["proposed"].params
    curve = results["proposed"].curve
    assert curve.form == "sprint" and 8.5 < curve.params["v_max"] < 11.5
    assert np.all(np.diff(p.r_t) >= -1e-12)  # the runner accelerates: r_t grows
    assert (p.y_t >= 0.02).all() and (p.z_t >= 0.02).all()
    assert set(results["proposed"].timings) == {"split", "sor", "estimate", "correct"}
    table = p.as_table()
    assert all(len(v) == 40 for v in table.values())


def test_correction_shrinks_the_blur(results):
    def depth(r):
        return np.mean([np.ptp(f[:, 0]) for f in r.frames[20:]])
    assert depth(results["proposed"]) < depth(results["sor"]) < depth(results["none"])


def test_float32_in_float32_out(stream):
    pts, t = stream
    r = process_sequence(pts.astype(np.float32), t, method="proposed")
    assert all(f.dtype == np.float32 for f in r.frames)


def test_sparse_frames(stream):
    pts, t = stream
    keep = ~((t > 0.5) & (t < 0.55))
    with pytest.raises(ValueError, match="too few for SOR"):
        process_sequence(pts[keep], t[keep])
    r = process_sequence(pts[keep], t[keep], config=ChainConfig(drop_sparse_frames=True))
    assert r.n_frames == 39 and 10 not in r.params.frame_index


def test_process_frames_and_errors():
    rng = np.random.default_rng(0)
    frames = [rng.normal(0, 0.2, (200, 3)) + [0.3 * k, 0, 1] for k in range(6)]
    r = process_frames(frames, np.arange(6) * 0.05 + 0.025, "proposed", ChainConfig(curve="polynomial", poly_degree=1))
    assert r.n_frames == 6
    with pytest.raises(ValueError, match="method"):
        process_frames(frames, np.arange(6) * 0.05, "magic")
    with pytest.raises(ValueError, match="increasing"):
        process_frames(frames, np.zeros(6))
    with pytest.raises(ValueError, match="one reference time"):
        process_frames(frames, np.arange(5))
    with pytest.raises(ValueError, match="at least two frames"):
        process_frames(frames[:1], [0.0])


@pytest.mark.parametrize("changes,match", [
    (dict(frame_duration=0), "frame_duration"), (dict(sor_k=0), "sor_k"), (dict(curve="spline"), "curve"),
    (dict(sor_definition="x"), "sor_definition"), (dict(threshold_floor=math.nan), "threshold_floor"),
    (dict(threads=-1), "threads"),
])
def test_config_validation(changes, match):
    with pytest.raises(ValueError, match=match):
        ChainConfig(**changes)


def test_config_round_trip(tmp_path):
    c = ChainConfig(curve="polynomial", sor_k=8)
    assert ChainConfig.from_dict(c.to_dict()) == c
    f = tmp_path / "chain.json"
    f.write_text('{"sor_k": 12, "bogus": 1}')
    with pytest.raises(ValueError, match="bogus"):
        ChainConfig.from_file(f)
    f.write_text("{not json")
    with pytest.raises(ValueError, match="JSON"):
        ChainConfig.from_file(f)


def test_deskew_methods_in_the_chain(stream, results):
    pts, t = stream
    desk = process_sequence(pts, t, method="deskew")
    both = process_sequence(pts.astype(np.float32), t, method="deskew+proposed")
    sor = results["sor"]
    assert desk.n_frames == both.n_frames == sor.n_frames
    for k in range(sor.n_frames):
        np.testing.assert_array_equal(desk.kept[k], sor.kept[k])
        assert desk.frames[k].shape == sor.frames[k].shape
    assert both.frames[0].dtype == np.float32
    assert set(desk.timings) == {"split", "sor", "estimate", "deskew"}
    assert {"deskew", "estimate_deskewed", "correct"} <= set(both.timings)
    assert (both.params.r_t >= both.config.deskew_r_floor).all()
    # The body's motion within each frame is taken out: the frames are shorter along x.
    def depth(r):
        return np.mean([np.ptp(f[:, 0]) for f in r.frames[20:]])
    assert depth(desk) < depth(sor)
    # Plain arrays carry no per-point time.
    frames = sprintblur.frames.split_frames(pts, t)
    with pytest.raises(ValueError, match="needs per-point time"):
        process_frames([f.points for f in frames], [f.t_ref for f in frames], "deskew")
    same = process_frames(frames, [f.t_ref for f in frames], "deskew")
    for a, b in zip(same.frames, desk.frames):
        np.testing.assert_array_equal(a, b)
