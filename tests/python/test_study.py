"""The study and the chain with several methods: one pass of framing, SOR and the estimate gives
exactly what one run a method gives; selections are explicit and named."""
import numpy as np
import pytest

import sprintblur
from sprintblur.config import ChainConfig
from sprintblur.methods import DESKEW_METHODS, METHODS, REGISTRY, parse_methods
from sprintblur.pipeline import process_sequence
from sprintblur.study import SELECTIONS, run_study, select, Source
from sprintblur.sim.synthetic import runner_stream, scene_stream


@pytest.fixture(scope="module")
def stream():
    return runner_stream(duration=1.5, points_at_10m=8000, seed=3)


def _same(a, b):
    assert a.n_frames == b.n_frames
    for fa, fb in zip(a.frames, b.frames):
        np.testing.assert_array_equal(fa, fb)
    for fa, fb in zip(a.kept, b.kept):
        np.testing.assert_array_equal(fa, fb)
    for name in ("frame_index", "t_ref", "r_t", "y_t", "z_t", "n_raw", "n_sor", "n_out", "centroid", "head"):
        np.testing.assert_array_equal(getattr(a.params, name), getattr(b.params, name), err_msg=name)


def test_every_method_at_once_equals_one_run_a_method(stream):
    pts, t = stream
    together = process_sequence(pts, t, methods=METHODS)
    assert list(together) == list(METHODS)
    for m in METHODS:
        alone = process_sequence(pts, t, method=m)
        assert together[m].method == m
        _same(together[m], alone)
    # The shared stages ran once: every result carries the same SOR and estimate timings.
    assert len({r.timings["sor"] for r in together.values()}) == 1


def test_methods_are_checked_by_the_registry(stream):
    pts, t = stream
    with pytest.raises(ValueError, match="method must be one of"):
        process_sequence(pts, t, methods=["proposed", "blurry"])
    with pytest.raises(ValueError, match="named twice"):
        process_sequence(pts, t, methods=["sor", "sor"])
    with pytest.raises(ValueError, match="no method"):
        process_sequence(pts, t, methods=[])
    assert parse_methods("none, proposed") == ("none", "proposed")
    with pytest.raises(ValueError, match="method must be one of"):
        parse_methods("none,nope")
    assert set(DESKEW_METHODS) == {m.name for m in REGISTRY.values() if m.needs_times}
    assert sprintblur.METHODS == METHODS


def test_the_cli_offers_the_registry():
    from sprintblur.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for command in ("correct", "live", "batch"):
        method = next(a for a in sub.choices[command]._actions if a.dest == "method")
        assert tuple(method.choices) == METHODS, command


def test_study_on_points_finds_the_runner_and_names_its_input():
    pts, t, is_runner = scene_stream(duration=1.5, seed=2, background_points=30000, points_at_10m=8000)
    study = run_study(points=pts, times=t, methods=["none", "proposed"])
    assert study.selection.name == "extraction" and "full scene" in study.selection.caption
    assert study.geometry is None and study.recognition is None
    # Extraction hands its frames on: the chain's frames are the extracted runner points.
    chosen = np.concatenate([f.source_indices for f in study.selection.frames])
    assert np.array_equal(np.sort(chosen), np.sort(np.concatenate(study.extraction.frame_indices)))
    assert is_runner[chosen].mean() > 0.9
    given = run_study(points=pts[is_runner], times=t[is_runner], methods=["proposed"], selection="given")
    assert given.selection.caption.startswith("input: every point given")


def test_simulator_selections_need_a_simulated_recording(stream):
    pts, t = stream
    for name in ("labels", "region"):
        with pytest.raises(ValueError, match="needs a simulated recording"):
            select(Source.of(points=pts, times=t), selection=name)
    with pytest.raises(ValueError, match="selection must be one of"):
        select(Source.of(points=pts, times=t), selection="everything")
    with pytest.raises(ValueError, match="not a ndarray"):
        select(pts, "extraction")
    with pytest.raises(ValueError, match="geometry against the truth needs a simulated recording"):
        run_study(points=pts, times=t, selection="given", geometry=True)
    assert set(SELECTIONS) == {"labels", "region", "extraction", "given"}


def test_study_on_a_simulated_run_scores_every_method_against_the_truth():
    from sprintblur.sim import simulate

    rec = simulate(n_frames=8, t_start=2.0, seed=4)
    labels = run_study(rec, selection="labels", methods=["none", "proposed"], check_plausible=False)
    region = run_study(rec, selection="region", methods=["none", "proposed"], check_plausible=False)
    runner = rec.labels == 0
    assert labels.selection.mask.sum() == runner.sum()
    assert region.selection.mask.sum() >= runner.sum()
    for study in (labels, region):
        g = study.geometry
        assert set(g) == {"none", "proposed"}
        assert len(g["none"]["per_frame"]) == 8
        # At 8-9 m/s the correction brings the points closer to the true surface.
        assert g["proposed"]["summary"]["all"]["mean_error"] < g["none"]["summary"]["all"]["mean_error"]
    assert labels.selection.caption != region.selection.caption
    # The simulator's own frame times, not the middles recomputed from the frames' edges.
    np.testing.assert_array_equal(labels.results["none"].params.t_ref, rec.t_ref)
    cfg = ChainConfig(drop_sparse_frames=True)
    found = run_study(rec, selection="extraction", methods=["none"], config=cfg, check_plausible=False)
    precision, recall = found.selection.scores
    assert precision > 0.9 and recall > 0.8
