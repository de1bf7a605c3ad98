import subprocess
import sys

from sprintblur.cli import main


def test_demo_runs_and_reports(capsys, tmp_path):
    out_dir = tmp_path / "demo"
    assert main(["demo", "--out", str(out_dir), "--no-recognition"]) == 0
    out = capsys.readouterr().out
    for word in ("frames: 106", "proposed", "previous", "r_t", "precision"):
        assert word in out
    assert (out_dir / "index.html").exists()
    # Running it again replaces its own earlier report; a foreign folder is left alone.
    assert main(["demo", "--out", str(out_dir), "--no-recognition"]) == 0
    other = tmp_path / "mine"
    other.mkdir()
    assert main(["demo", "--out", str(other), "--no-recognition"]) == 2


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
    from sprintblur.synthetic import scene_stream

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
