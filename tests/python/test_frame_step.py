"""The per-frame step the live job calls: each frame it lets out is what the file path's chain gives
over the same window, recomputed from scratch (its own SOR, its own estimate)."""
import numpy as np
import pytest

from sprintblur import filters
from sprintblur.config import ChainConfig
from sprintblur.extraction import ExtractionConfig
from sprintblur.frame_step import FrameStep, frame_table
from sprintblur.frames import Frame
from sprintblur.pipeline import estimate_motion, process_frames
from sprintblur.study import select


def _runner_frames(rec, n):
    # Frames as a feeder cuts them: 50 ms from each frame's start.
    return [Frame(f.index, f.t_start, f.t_start + 0.05, f.points, f.times, f.source_indices)
            for f in select(rec, "labels").frames[20:20 + n]]


def _feed(step, frames):
    out = []
    for f in frames:
        out += step.add(f.index, f.t_start, f.points, f.times, f.points, tag=f.index)
    return out


@pytest.mark.parametrize("method", ["deskew", "deskew+proposed"])
def test_deskew_frames_are_the_file_paths_over_the_window(default_rec, method):
    cfg = ChainConfig(drop_sparse_frames=True)
    frames = _runner_frames(default_rec, 14)
    step = FrameStep(method, cfg, ExtractionConfig(), extract=False, window_frames=10, min_frames=4)
    out = _feed(step, frames)
    assert [cf.index for cf, _ in out] == [f.index for f in frames]
    for k, (cf, _) in enumerate(out):
        end = max(k, 3) + 1                      # the first three wait for the fourth
        window = frames[max(0, end - 10):end]
        j = k - max(0, end - 10)
        ref = process_frames(window, [f.t_ref for f in window], method, cfg)
        np.testing.assert_array_equal(cf.points, ref.frames[j])
        assert (cf.r_t, cf.y_t, cf.z_t) == (ref.params.r_t[j], ref.params.y_t[j], ref.params.z_t[j])
        assert cf.n_sor == ref.params.n_sor[j] and cf.n_raw == ref.params.n_raw[j]


def test_the_first_window_is_the_moving_estimate_and_the_correction(default_rec):
    cfg = ChainConfig(drop_sparse_frames=True)
    frames = _runner_frames(default_rec, 4)
    step = FrameStep("proposed", cfg, ExtractionConfig(), extract=False, window_frames=10, min_frames=4)
    out = _feed(step, frames)
    assert len(out) == 4 and all(cf.held for cf, _ in out[:3])
    cleaned = [f.points[filters.statistical_outlier_mask(f.points, 10, 2.0)] for f in frames]
    t_ref = np.array([f.t_ref for f in frames])
    est = estimate_motion(cleaned, t_ref, cfg, moving_window=True)
    want = filters.correct_frames(cleaned, est.r_t, est.y_t, est.z_t)
    for (cf, tag), w, f, r in zip(out, want, frames, est.r_t):
        assert tag == f.index and cf.r_t == r
        np.testing.assert_array_equal(cf.points, w)
    table = frame_table([cf for cf, _ in out])
    assert np.isnan(table["speed"][0]) and (table["speed"][1:] > 0).all()
    assert list(table["frame_index"]) == [f.index for f in frames]


def test_a_single_frame_at_the_end_is_no_result_and_reset_starts_again(default_rec):
    cfg = ChainConfig(drop_sparse_frames=True)
    frames = _runner_frames(default_rec, 6)
    step = FrameStep("proposed", cfg, ExtractionConfig(), extract=False, window_frames=10, min_frames=4)
    assert _feed(step, frames[:1]) == [] and step.finish() == []
    step.reset()
    assert _feed(step, frames[1:4]) == []
    rest = step.finish()                         # three frames: the window is fitted as it is
    assert [cf.index for cf, _ in rest] == [f.index for f in frames[1:4]] and all(cf.at_end for cf, _ in rest)
