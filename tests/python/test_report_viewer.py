"""The report's 3-D view: its data round trip, and the page in a real browser (headless
Chromium), driven through its own controls by the page's ``#selftest`` hook."""
import base64
import html
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from sprintblur.methods import METHODS
from sprintblur.pipeline import process_sequence
from sprintblur.report import write_report
from sprintblur.report_viewer import DATA_FILE, SCRIPT_FILE
from sprintblur.sim.synthetic import runner_stream

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)


@pytest.fixture(scope="module")
def results():
    pts, t = runner_stream(duration=1.5, seed=4)
    return process_sequence(pts, t, methods=METHODS)


@pytest.fixture(scope="module")
def report(tmp_path_factory, results):
    return write_report(tmp_path_factory.mktemp("view") / "rep", results, show_frames=[3])


def _data(folder):
    text = (folder / DATA_FILE).read_text()
    prefix = "window.SPRINTBLUR_VIEW3D_DATA = "
    assert text.startswith(prefix) and text.rstrip().endswith(";")
    return json.loads(text[len(prefix):].rstrip().rstrip(";"))


def test_view_data_holds_every_frame_of_every_method(report, results):
    data = _data(report)
    assert [m["name"] for m in data["methods"]] == list(results)
    assert len(data["frames"]) == results["none"].n_frames
    step, centre = data["step"], np.array(data["centre"])
    assert step < 1e-3        # under a millimetre
    for m in data["methods"]:
        r = results[m["name"]]
        xyz = np.frombuffer(base64.b64decode(m["xyz"]), "<i2").reshape(-1, 3) * step + centre
        assert m["counts"] == [len(f) for f in r.frames]
        assert np.abs(xyz - np.concatenate(r.frames)).max() <= 0.51 * step
        phase = np.frombuffer(base64.b64decode(data["time_sets"][m["times"]]), np.uint8) / 255
        src = r.input_frames[7]
        first = sum(m["counts"][:7])
        t = (src.times[r.kept[7]] - src.t_start) / (src.t_end - src.t_start)
        assert np.abs(phase[first:first + len(t)] - t).max() <= 0.5 / 255 + 1e-9
    # SOR and every correction after it keep the same points: one time array for all of them
    assert len(data["time_sets"]) == 2
    page = (report / "index.html").read_text()
    assert f"src='{DATA_FILE}'" in page and f"src='{SCRIPT_FILE}'" in page and "id='view3d'" in page
    assert "http://" not in page + (report / SCRIPT_FILE).read_text() and "https://" not in page


def _open_in_chromium(page_url, profile):
    """The page after its self-test in headless Chromium: (what the self-test wrote, console lines)."""
    if CHROMIUM is None:
        pytest.fail("the report's browser test needs headless Chromium: apt-get install chromium "
                    "(scripts/setup.sh installs it)")
    cmd = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run", f"--user-data-dir={profile}",
           "--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0", "--dump-dom", page_url]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    found = re.search(r'<pre id="view3d-selftest">(.*?)</pre>', run.stdout, re.S)
    console = [line for line in run.stderr.splitlines() if ":CONSOLE" in line]
    return (json.loads(html.unescape(found.group(1))) if found else None), console


def test_page_in_a_browser_moves_with_its_controls(report, results, tmp_path):
    got, console = _open_in_chromium((report / "index.html").as_uri() + "#selftest", tmp_path / "profile")
    assert got is not None, "the self-test wrote nothing"
    assert got["errors"] == [] and console == []
    steps = {s["label"]: s for s in got["steps"]}
    shown = ["none", "proposed", "deskew"]
    n = results["none"].n_frames
    mid = (n - 1) // 2

    def points(k):
        return sum(len(results[m].frames[k]) for m in shown)

    first, moved = steps["initial"], steps["slider"]
    assert got["frames"] == n and first["methods"] == shown
    assert first["frame"] == 0 and first["count"] == points(0) and first["lit"] > 500
    # the slider, moved by an input event, draws another frame's points
    assert moved["frame"] == moved["slider"] == mid and moved["count"] == points(mid) != points(0)
    assert moved["checksum"] != first["checksum"] and moved["lit"] > 500
    # dragging turns the view: the same points, drawn elsewhere
    turned = steps["turned"]
    assert turned["frame"] == mid and turned["count"] == moved["count"] and turned["checksum"] != moved["checksum"]
    # play steps through the frames; pause stops it
    assert steps["playing"]["playing"] and steps["playing"]["frame"] > mid
    assert steps["playing"]["count"] == points(steps["playing"]["frame"])
    assert not steps["paused"]["playing"]


def test_the_browser_check_sees_a_script_error(report, tmp_path):
    # The same page with a faulty script after the viewer: the check must report it.
    broken = tmp_path / "broken"
    shutil.copytree(report, broken)
    page = (broken / "index.html").read_text()
    (broken / "index.html").write_text(page.replace("</body>", "<script>undefinedFunction();</script></body>"))
    got, console = _open_in_chromium((broken / "index.html").as_uri() + "#selftest", tmp_path / "profile")
    assert any("undefinedFunction" in e for e in got["errors"]) and any("undefinedFunction" in c for c in console)


def test_frames_without_point_times_are_coloured_in_stream_order(results):
    from sprintblur.pipeline import process_frames
    from sprintblur.report_viewer import viewer_data

    arrays = [np.asarray(f.points) for f in results["none"].input_frames]
    plain = {"none": process_frames(arrays, results["none"].params.t_ref, method="none")}
    data = viewer_data(plain)
    phase = np.frombuffer(base64.b64decode(data["time_sets"][0]), np.uint8)
    n0 = data["methods"][0]["counts"][0]
    assert phase[0] == 0 and phase[n0 - 1] == 255 and np.all(np.diff(phase[:n0].astype(int)) >= 0)
    assert data["shown"] == ["none"]
