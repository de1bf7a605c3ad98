import subprocess
import sys

from sprintblur.cli import main


def test_demo_runs_and_reports(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    for word in ("frames: 106", "proposed", "previous", "r_t"):
        assert word in out


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2


def test_bad_option_exits_2():
    r = subprocess.run([sys.executable, "-m", "sprintblur", "demo", "--curve", "spline"], capture_output=True, text=True)
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_info(capsys):
    assert main(["info"]) == 0
    assert '"sor_k": 10' in capsys.readouterr().out
