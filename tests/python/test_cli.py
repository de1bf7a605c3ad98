import subprocess
import sys

import pytest

from sprintblur.cli import main


@pytest.mark.slow
def test_demo_runs_and_reports(capsys, tmp_path):
    out_dir = tmp_path / "demo"
    assert main(["demo", "--out", str(out_dir), "--no-recognition"]) == 0
    out = capsys.readouterr().out
    for word in ("frames: 106", "proposed", "previous", "r_t", "precision"):
        assert word in out
    assert (out_dir / "index.html").exists()
    page = (out_dir / "index.html").read_text()
    assert "id='view3d'" in page and (out_dir / "view3d_data.js").stat().st_size > 1e6
    for f in ("velocity.png", "step_metrics.png", "force_velocity.png"):   # the demo gives the mass
        assert (out_dir / "sprint" / f).exists()
    # Running it again replaces its own earlier report; a foreign folder is left alone.
    assert main(["demo", "--out", str(out_dir), "--no-recognition"]) == 0
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["demo", "--out", str(other), "--no-recognition"]) == 2
    assert main(["demo", "--out", str(other), "--no-recognition", "--overwrite"]) == 2
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2


def test_bad_option_exits_2():
    r = subprocess.run([sys.executable, "-m", "sprintblur", "correct", "x.lvx", "-o", "o", "--method", "magic"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_info(capsys):
    assert main(["info"]) == 0
    assert '"sor_k": 10' in capsys.readouterr().out


def _scene_file(tmp_path):
    import numpy as np

    from sprintblur.mounting import Mounting
    from sprintblur.sim.synthetic import scene_stream

    p, t, _ = scene_stream(duration=1.5, seed=5, background_points=40000)
    path = tmp_path / "scene.npz"
    np.savez(path, points=Mounting().to_sensor(p), times=t)  # as the sensor reports it
    return path


def test_correct_writes_frames_and_refuses_to_overwrite(tmp_path, capsys):
    import numpy as np

    from sprintblur.io.read import read

    src = _scene_file(tmp_path)
    before = src.read_bytes()
    out = tmp_path / "out"
    assert main(["correct", str(src), "-o", str(out), "--format", "npz"]) == 0
    assert "runner found in 30 of 30 frames" in capsys.readouterr().out
    files = sorted(out.glob("frame_*.npz"))
    assert len(files) == 30
    frame = read(files[10])
    assert len(frame) > 100 and np.isfinite(frame.points).all()
    assert (out / "frames.csv").exists()
    assert main(["correct", str(src), "-o", str(out), "--format", "npz"]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["correct", str(src), "-o", str(out), "--format", "npz", "--overwrite"]) == 0
    assert src.read_bytes() == before  # the input is never touched


@pytest.mark.slow
def test_report_and_info_commands(tmp_path, capsys):
    src = _scene_file(tmp_path)
    assert main(["info", str(src)]) == 0
    assert "npz" in capsys.readouterr().out
    assert main(["report", str(src), "-o", str(tmp_path / "rep"), "--frames", "5,20"]) == 0
    assert (tmp_path / "rep" / "views_frame_020.png").exists()
    assert main(["report", str(src), "-o", str(tmp_path / "rep2"), "--frames", "x"]) == 2


def test_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.lvx"
    bad.write_bytes(b"not an lvx file at all, just text" * 3)
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sprintblur info: error:")
    assert main(["correct", str(tmp_path / "missing.lvx"), "-o", str(tmp_path / "o")]) == 2


def _one_line_exit_2(capsys, argv, *words):
    try:
        code = main(argv)
    except SystemExit as e:   # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, (argv, err)
    assert len(err) == 1 and err[0].startswith("sprintblur "), (argv, err)
    for w in words:
        assert w in err[0], (argv, err)


def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys):
    src = _scene_file(tmp_path)
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "unknown.json").write_text('{"no_such_parameter": 1}')
    (tmp_path / "file.txt").write_text("a file")
    (tmp_path / "dir").mkdir()
    o = str(tmp_path / "o")
    cases = [
        (["correct", str(src), "-o", str(tmp_path / "file.txt")], "not a folder"),   # directory mode onto a file
        (["correct", str(tmp_path / "missing.npz"), "-o", o], "no such file"),
        (["correct", str(tmp_path / "dir"), "-o", o], "dir"),
        (["correct", str(src), "-o", o, "--config", str(tmp_path / "bad.json")], "JSON"),
        (["correct", str(src), "-o", o, "--config", str(tmp_path / "list.json")], "JSON object"),
        (["correct", str(src), "-o", o, "--config", str(tmp_path / "unknown.json")], "no_such_parameter"),
        (["correct", str(src), "-o", o, "--config", str(tmp_path / "none.json")], "no such file"),
        (["correct", str(src), "-o", o, "--config", str(tmp_path / "dir")], "folder"),
        (["correct", str(src), "-o", o, "--mount", "1,2"], "mounting"),
        (["correct", str(src), "-o", o, "--lane-box", "0,1,a,1,0,1"], "--lane-box"),
        (["correct", str(src), "-o", o, "--lane-box", "0,1,0,1,2,1"], "--lane-box"),
        (["correct", str(src), "-o", o, "--lane-box", "0,nan,0,1,0,1"], "--lane-box"),
        (["correct", str(src), "-o", o, "--columns", "x=one"], "--columns"),
        (["correct", str(src), "-o", o, "--columns", "x,y,z"], "columns"),   # not a text file
        (["correct", str(src), "-o", o, "--time-unit", "days"], "invalid choice"),
        (["correct", str(src), "-o", str(tmp_path / "all.xyz"), "--one-file"], "--format"),
        (["report", str(src), "-o", o, "--frames", "1,-2"], "--frames"),
        (["simulate", "--out", o, "--frames", "0"], "n_frames"),
        (["simulate", "--out", o, "--v-max", "nan"], "finite"),
        (["simulate", "--out", o, "--sensor-distance", "-1"], "positive"),
        (["simulate", "--out", str(tmp_path / "file.txt")], "not a folder"),
        (["simulate", "--out", o, "--seed", "x"], "invalid int"),
        (["evaluate", "--repeats", "0"], "--repeats"),
        (["evaluate", "--up", "w"], "--up"),
        (["evaluate", "--frames", str(tmp_path / "missing.npz")], "no such file"),
        (["evaluate", "--frames", str(tmp_path / "file.txt")], "npz"),
        (["train", "--threads", str(2 ** 40), "--out", o], "threads"),
        (["train", "--epochs", "0", "--out", o], "epochs"),
        (["info", str(tmp_path / "missing.lvx")], "no such file"),
        (["demo", "--out", str(tmp_path / "file.txt")], "not a folder"),
    ]
    try:
        import torch  # noqa: F401
        has_torch = True
    except ImportError:
        has_torch = False
    for argv, word in cases:
        if argv[0] == "train" and not has_torch:
            word = "needs PyTorch"      # training's options are checked by its configuration, which needs torch
        _one_line_exit_2(capsys, argv, word)
    assert not (tmp_path / "o").exists()
    assert (tmp_path / "file.txt").read_text() == "a file"


def test_text_columns_and_time_options_reach_the_reader(tmp_path, capsys):
    import numpy as np

    from sprintblur.sim.synthetic import runner_stream

    p, t = runner_stream(duration=1.0, seed=2)
    path = tmp_path / "runner.csv"
    # A Livox-style export: no header, every row ends with the delimiter, time in ms.
    with open(path, "w") as f:
        for row in np.column_stack([p, np.full(len(p), 9.0), t * 1e3]):
            f.write("%.6f,%.6f,%.6f,%d,%.6f,\n" % tuple(row))
    base = ["correct", str(path), "--track-axes", "--no-extract", "--format", "npz"]
    assert main(base + ["-o", str(tmp_path / "a"), "--columns", "x,y,z,intensity,t,", "--time-column", "t",
                        "--time-unit", "ms"]) == 0
    assert main(base + ["-o", str(tmp_path / "b"), "--columns", "x=0,y=1,z=2,time=4", "--time-unit", "ms"]) == 0
    assert main(base + ["-o", str(tmp_path / "c"), "--time-column", "4", "--time-unit", "ms"]) == 0
    capsys.readouterr()
    a, b, c = (sorted((tmp_path / d).glob("frame_*.npz")) for d in "abc")
    assert len(a) == len(b) == len(c) == 20
    from sprintblur.io.read import read

    for fa, fb, fc in zip(a, b, c):
        pa, pb, pc = read(fa).points, read(fb).points, read(fc).points
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(pa, pc)
    # Without a time column every time is 0: refused with the cause, not a wrong answer.
    _one_line_exit_2(capsys, base + ["-o", str(tmp_path / "d")], "time")


@pytest.mark.slow
def test_help_imports_no_torch():
    code = "import sys; from sprintblur.cli import build_parser; build_parser(); print('torch' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr
    for cmd in ([], ["correct"], ["report"], ["simulate"], ["evaluate"], ["train"], ["info"], ["demo"]):
        r = subprocess.run([sys.executable, "-c", "import sys\nimport sprintblur.cli as c\n"
                            "try:\n c.main(sys.argv[1:])\nexcept SystemExit: pass\n"
                            "print('torch' in sys.modules, file=sys.stderr)", *cmd, "--help"],
                           capture_output=True, text=True)
        assert r.returncode == 0 and "usage:" in r.stdout and r.stderr.strip() == "False", (cmd, r.stderr)


def test_the_readme_lists_every_command_and_stays_short():
    import re
    from pathlib import Path

    from sprintblur.cli import build_parser

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    listed = set(re.findall(r"^\| `sprintblur (\w+)", readme, flags=re.M))
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert listed == set(sub.choices), (sorted(listed), sorted(sub.choices))
    assert len(readme.splitlines()) <= 200
