"""The input options are parsed once (commands/inputs.py) and every command that reads a recording
honours them: the same renamed-column CSV, time in ms, read by info, correct, report, analyze and
batch with the same options."""
from __future__ import annotations

import argparse
import contextlib
import io
import json

import numpy as np
import pytest

from sprintblur.cli import main

DURATION = 2.0
OPTIONS = ["--columns", "x,y,z,time", "--time-unit", "ms"]
PLACEMENT = ["--track-axes", "--no-extract"]


@pytest.fixture(scope="module")
def renamed_csv(tmp_path_factory):
    """A runner in track axes as CSV with the header a,b,c,d (x, y, z, time in ms)."""
    from sprintblur.sim.synthetic import runner_stream

    p, t = runner_stream(duration=DURATION, seed=3)
    path = tmp_path_factory.mktemp("csv") / "renamed.csv"
    with open(path, "w") as f:
        f.write("a,b,c,d\n")
        for row in np.column_stack([p, t * 1e3]):
            f.write("%.6f,%.6f,%.6f,%.4f\n" % tuple(row))
    return path, p, t


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_without_the_options_the_columns_are_not_found(renamed_csv, tmp_path):
    path, _, _ = renamed_csv
    for argv in (["info", str(path)], ["correct", str(path), *PLACEMENT, "-o", str(tmp_path / "c")],
                 ["analyze", str(path), *PLACEMENT, "-o", str(tmp_path / "a")]):
        code, _, err = _run(argv)
        assert code == 2 and "columns" in err, (argv, err)


def test_info_reads_the_times_in_ms(renamed_csv):
    path, p, t = renamed_csv
    code, out, err = _run(["info", str(path), *OPTIONS])
    assert code == 0, err
    assert f"{len(p)} points, {t.max() - t.min():.3f} s" in out


def test_correct_report_analyze_and_batch_honour_the_same_options(renamed_csv, tmp_path):
    path, p, t = renamed_csv
    frames = int(np.ceil((t.max() - t.min()) / 0.05))
    code, _, err = _run(["correct", str(path), *OPTIONS, *PLACEMENT, "-o", str(tmp_path / "c"), "--format", "npz"])
    assert code == 0, err
    corrected = sorted((tmp_path / "c").glob("frame_*.npz"))
    assert abs(len(corrected) - frames) <= 1     # 50 ms frames of a 2 s run: the unit reached the reader

    code, _, err = _run(["report", str(path), *OPTIONS, *PLACEMENT, "-o", str(tmp_path / "r")])
    assert code == 0, err
    assert (tmp_path / "r" / "index.html").is_file()

    code, out, err = _run(["analyze", str(path), *OPTIONS, *PLACEMENT, "-o", str(tmp_path / "a")])
    assert code == 0, err
    profile = json.loads((tmp_path / "a" / "profile.json").read_text())
    # runner_stream's sprint: v_max 10 m/s, tau 1.2 s; two seconds of it, from the time column in ms.
    assert 7.0 < profile["mss"] < 13.0 and 0.6 < profile["tau"] < 2.4, (profile["mss"], profile["tau"])

    pytest.importorskip("distributed")
    code, out, err = _run(["batch", str(path), *OPTIONS, *PLACEMENT, "-o", str(tmp_path / "b"), "--workers", "1",
                           "--format", "npz"])
    assert code == 0, out + err
    got = sorted(p for p in (tmp_path / "b").rglob("frame_*.npz"))
    assert len(got) == len(corrected)
    from sprintblur.io.read import read

    for a, b in zip(corrected, got):
        np.testing.assert_array_equal(read(a).points, read(b).points)


def test_a_config_reaches_correct_and_batch(renamed_csv, tmp_path):
    path, _, t = renamed_csv
    cfg = tmp_path / "chain.json"
    cfg.write_text(json.dumps({"frame_duration": 0.1}))
    code, _, err = _run(["correct", str(path), *OPTIONS, *PLACEMENT, "--config", str(cfg), "-o", str(tmp_path / "c"),
                         "--format", "npz"])
    assert code == 0, err
    assert abs(len(list((tmp_path / "c").glob("frame_*.npz"))) - np.ceil((t.max() - t.min()) / 0.1)) <= 1


def test_the_options_are_parsed_once_into_one_object(renamed_csv, tmp_path):
    from sprintblur.commands.inputs import InputOptions, add_input_options

    path, _, _ = renamed_csv
    p = argparse.ArgumentParser()
    add_input_options(p)
    args = p.parse_args([str(path), "--columns", "x=0,y=1,z=2,time=3", "--time-column", "3", "--time-unit", "ms",
                         "--lane-box", "0,40,-1,1,0,2.5", "--mount=-10,0,0.8", "--allow-implausible"])
    opts = InputOptions.from_args(args)
    assert opts.reader == {"columns": {"x": 0, "y": 1, "z": 2, "time": 3}, "time_column": 3, "time_unit": "ms"}
    assert opts.lane_box == ((0.0, 40.0), (-1.0, 1.0), (0.0, 2.5)) and opts.extraction().lane_box == opts.lane_box
    assert opts.mount is not None and not opts.check_plausible and opts.chain.drop_sparse_frames
    # What batch gives each input's correct: the same options again.
    again = InputOptions.from_args(p.parse_args([str(path), *opts.argv]))
    assert again == opts
    for bad, word in ((["--lane-box", "1,0,0,1,0,1"], "--lane-box"), (["--mount", "a,b"], "mount"),
                      (["--config", str(tmp_path / "none.json")], "no such file")):
        with pytest.raises(ValueError, match=word):
            InputOptions.from_args(p.parse_args([str(path), *bad]))
