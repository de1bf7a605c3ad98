import numpy as np
import pytest

from sprintblur.pipeline import process_sequence
from sprintblur.report import write_report
from sprintblur.synthetic import runner_stream

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results():
    pts, t = runner_stream(duration=1.5, seed=4)
    return {m: process_sequence(pts, t, method=m) for m in ("none", "previous", "proposed")}


def test_report_files(tmp_path, results):
    out = write_report(tmp_path / "rep", results, show_frames=[3, 20],
                       tables={"Table I": [{"method": "proposed", "accuracy": 0.5}]}, notes=["a note"])
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["fig2_displacement.png", "fig3_head.png", "fig3_head_thresholds.png", "index.html",
                            "parameters.csv", "parameters.json", "views_frame_003.png", "views_frame_020.png"])
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 5000
    page = (out / "index.html").read_text()
    assert "views_frame_020.png" in page and "Table I" in page and "a note" in page
    rows = (out / "parameters.csv").read_text().splitlines()
    assert rows[0].startswith("frame_index,t_ref,r_t") and len(rows) == 1 + results["proposed"].n_frames


def test_report_refuses_to_overwrite_and_replaces_on_request(tmp_path, results):
    target = tmp_path / "rep"
    target.mkdir()
    (target / "mine.txt").write_text("keep me")
    with pytest.raises(FileExistsError):
        write_report(target, results)
    assert (target / "mine.txt").read_text() == "keep me"
    write_report(target, results, overwrite=True)
    assert not (target / "mine.txt").exists() and (target / "index.html").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # no temporary folders left


def test_report_bad_frames_leave_nothing(tmp_path, results):
    with pytest.raises(ValueError, match="out of range"):
        write_report(tmp_path / "rep", results, show_frames=[999])
    assert list(tmp_path.iterdir()) == []
