import numpy as np
import pytest

from sprintblur.io.atomic import MANIFEST
from sprintblur.methods import FIGURE_METHODS, REGISTRY
from sprintblur.pipeline import process_sequence
from sprintblur.report import write_report
from sprintblur.sim.synthetic import runner_stream

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results():
    pts, t = runner_stream(duration=1.5, seed=4)
    return {m: process_sequence(pts, t, method=m) for m in ("none", "previous", "proposed")}


def test_report_files(tmp_path, results):
    out = write_report(tmp_path / "rep", results, show_frames=[3, 20],
                       tables={"Table I": [{"method": "proposed", "accuracy": 0.5}]}, notes=["a note"])
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MANIFEST, "fig2_displacement.png", "fig3_head.png", "fig3_head_thresholds.png", "index.html",
                            "lidar40_blur_curve.png", "parameters.csv", "parameters.json", "view3d.js", "view3d_data.js",
                            "views_frame_003.png", "views_frame_020.png"])
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 5000
    page = (out / "index.html").read_text()
    assert "views_frame_020.png" in page and "Table I" in page and "a note" in page
    assert "forty-class instrument" in page and "lidar40_blur_curve.png" in page
    rows = (out / "parameters.csv").read_text().splitlines()
    assert rows[0].startswith("frame_index,t_ref,r_t") and len(rows) == 1 + results["proposed"].n_frames


@pytest.mark.slow
def test_report_refuses_to_overwrite_and_replaces_on_request(tmp_path, results):
    target = tmp_path / "rep"
    write_report(target, results, show_frames=[3])
    first = sorted(p.name for p in target.iterdir())
    assert "views_frame_003.png" in first and MANIFEST in first
    with pytest.raises(FileExistsError, match="overwrite"):
        write_report(target, results)
    write_report(target, results, show_frames=[5], overwrite=True)
    names = sorted(p.name for p in target.iterdir())
    assert "views_frame_005.png" in names and "views_frame_003.png" not in names  # the old set is gone whole
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # no temporary folders left


@pytest.mark.slow
def test_report_never_replaces_a_folder_with_files_it_did_not_write(tmp_path, results):
    target = tmp_path / "rep"
    target.mkdir()
    (target / "mine.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="did not write"):
            write_report(target, results, overwrite=overwrite)
    assert [p.name for p in target.iterdir()] == ["mine.txt"]
    # A file added to an earlier report makes it the user's folder too.
    write_report(tmp_path / "r2", results, show_frames=[1])
    (tmp_path / "r2" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="notes.txt"):
        write_report(tmp_path / "r2", results, overwrite=True)
    assert (tmp_path / "r2" / "notes.txt").read_text() == "mine"
    # An empty folder is taken as it is; the input is never inside the folder replaced.
    (tmp_path / "empty").mkdir()
    write_report(tmp_path / "empty", results, show_frames=[1])
    assert (tmp_path / "empty" / "index.html").exists()
    with pytest.raises(ValueError, match="input"):
        write_report(tmp_path / "empty", results, overwrite=True, protect=[tmp_path / "empty" / "index.html"])


def test_views_figure_rows_come_from_the_registry():
    # the paper's three, deskew and the skeleton; a method added with in_figures=True gets its row too
    assert FIGURE_METHODS == ("none", "previous", "proposed", "deskew", "skeleton")
    assert all(REGISTRY[m].in_figures for m in FIGURE_METHODS)


def test_report_bad_frames_leave_nothing(tmp_path, results):
    with pytest.raises(ValueError, match="out of range"):
        write_report(tmp_path / "rep", results, show_frames=[999])
    assert list(tmp_path.iterdir()) == []
