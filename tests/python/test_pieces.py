"""The stream read in pieces: the same extraction and study as the stream taken whole, with
nothing the size of the stream kept."""
import numpy as np
import pytest

from sprintblur.extraction import ExtractionConfig, extract_runner, extract_runner_pieces
from sprintblur.frames import TimeSummary
from sprintblur.io.read import iter_chunks, read
from sprintblur.mounting import recording_to_track
from sprintblur.study import gap_notes, run_study


def _pieces(p, t, size):
    cuts = np.r_[0:len(t):size, len(t)]
    return lambda: ((p[a:b], t[a:b]) for a, b in zip(cuts[:-1], cuts[1:]))


def _same_extraction(res, ref, p, t):
    assert [(f.index, f.t_start, f.t_end) for f in res.frames] == [(f.index, f.t_start, f.t_end) for f in ref.frames]
    for a, b in zip(res.frame_indices, ref.frame_indices):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(res.centroids, ref.centroids)
    for f, idx in zip(res.frames, ref.frame_indices):
        s = np.sort(idx)
        np.testing.assert_array_equal(f.source_indices, s)
        np.testing.assert_array_equal(f.points, p[s])
        np.testing.assert_array_equal(f.times, t[s])
    assert res.mask is None and ref.mask is not None
    assert res.points_seen == len(t) and res.runner_count == ref.mask.sum()


@pytest.mark.parametrize("size, keep", [(10 ** 9, 4_000_000), (100_000, 4_000_000), (37_777, 0), (250_000, 0)])
def test_pieces_give_the_whole_streams_extraction(default_rec, size, keep):
    p, t = default_rec.points_track(), default_rec.times
    ref = extract_runner(p, t)
    res = extract_runner_pieces(_pieces(p, t, size), keep_points=keep)
    _same_extraction(res, ref, p, t)


def test_pieces_with_a_lane_box_a_later_start_and_fewer_frames(default_rec):
    p, t = default_rec.points_track(), default_rec.times
    cfg = ExtractionConfig(lane_box=((-5.0, 60.0), (-1.5, 1.5), (-0.5, 2.5)))
    t0 = float(t[0]) + 0.6
    ref = extract_runner(p, t, cfg, t0=t0, n_frames=60)
    res = extract_runner_pieces(_pieces(p, t, 90_001), cfg, t0=t0, n_frames=60, keep_points=0)
    assert len(res.frames) == 60 and res.frames[0].index == 0
    _same_extraction(res, ref, p, t)


def test_short_streams_bad_times_and_empty_streams(default_rec):
    p, t = default_rec.points_track(), default_rec.times
    short = t < t[0] + 2.9          # under six windows of 0.5 s: the windows shrink with the length
    ref = extract_runner(p[short], t[short])
    # Kept between the passes or read twice: the background counted again with the shorter windows.
    for keep in (4_000_000, 0):
        _same_extraction(extract_runner_pieces(_pieces(p[short], t[short], 100_000), keep_points=keep), ref,
                         p[short], t[short])
    from sprintblur.background import background_mask

    span = float(t[short][-1] - t[short][0])
    kept = np.concatenate(ref.frame_indices)
    assert not background_mask(p[short], t[short], window=span / 6)[kept].any()
    back = t.copy()
    back[500_000:] -= 0.2           # the times go back between two pieces
    with pytest.raises(ValueError, match=r"non-decreasing: times\[500000\]"):
        extract_runner_pieces(_pieces(p, back, 500_000))
    back = t.copy()
    back[700_000:] -= 0.2           # ... and within one
    with pytest.raises(ValueError, match=r"non-decreasing: times\[200000\].*piece from point 500000"):
        extract_runner_pieces(_pieces(p, back, 500_000))
    empty = extract_runner_pieces(lambda: iter(()))
    assert empty.points_seen == 0 and empty.frames == [] and empty.centroids.shape == (0, 3)
    with pytest.raises(ValueError, match="after the last time"):
        extract_runner_pieces(_pieces(p, t, 400_000), t0=float(t[-1]) + 1.0)


def test_time_summary_matches_the_gap_note_of_the_whole_stream():
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0, 10, 50_000))
    t[30_000:] += 7.5
    t[40_000:] += 2.0
    s = TimeSummary()
    for a in range(0, t.size, 7_000):
        assert s.add(t[a:a + 7_000])
    assert s.count == t.size and s.first == t[0] and s.last == t[-1]
    from sprintblur.study import _gap_note

    assert _gap_note(s.largest_gap, s.largest_gap_after, s.long_gaps, s.long_gap) == gap_notes(t)
    assert not s.add(np.array([t[-1] - 1.0]))


def test_the_study_in_pieces_equals_the_study_whole(default_rec):
    """The job as the CLI runs it on the default LVX: chunks of the file against the file read whole."""
    path = default_rec.lvx_path
    whole_pts, whole_t, _ = recording_to_track(read(path))

    def pieces():
        for chunk in iter_chunks(path, chunk_points=200_000):
            pts, t, _ = recording_to_track(chunk)
            yield pts, t

    a = run_study(pieces=pieces, methods=["proposed", "previous"])
    b = run_study(points=whole_pts, times=whole_t, methods=["proposed", "previous"], t0=float(whole_t.min()))
    assert a.notes == b.notes
    np.testing.assert_array_equal(a.points, b.points)
    for m in ("proposed", "previous"):
        ra, rb = a.results[m], b.results[m]
        assert ra.n_frames == rb.n_frames
        for fa, fb in zip(ra.frames, rb.frames):
            np.testing.assert_array_equal(fa, fb)
        for col in ("r_t", "y_t", "z_t", "n_raw", "n_out"):
            np.testing.assert_array_equal(getattr(ra.params, col), getattr(rb.params, col))


def test_one_source_at_a_time(default_rec):
    with pytest.raises(ValueError, match="not several"):
        run_study(default_rec, pieces=lambda: iter(()))
    with pytest.raises(ValueError, match="no runner points"):
        run_study(pieces=lambda: iter(()), selection="given")
