"""Progress lines: drawn on a terminal only, with the time left estimated from the rate so far."""
import io

from sprintblur import progress
from sprintblur.progress import Progress, format_seconds


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_time_left_follows_the_rate(monkeypatch):
    clock = iter([100.0, 102.0, 104.0, 106.0, 108.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    out = _Terminal()
    with Progress("simulating", 4, stream=out) as bar:
        for _ in range(4):
            bar.step()
    lines = out.getvalue().split("\r")[1:]
    assert "1/4 2.0 s, ~6.0 s left" in lines[0]     # 2 s a step, 3 steps to go
    assert "3/4 6.0 s, ~2.0 s left" in lines[2]
    assert "4/4 8.0 s, done" in lines[3] and out.getvalue().endswith("\n")


def test_nothing_drawn_off_a_terminal():
    out = io.StringIO()
    with Progress("x", 3, stream=out) as bar:
        bar.step()
    assert out.getvalue() == ""


def test_seconds_read_as_people_read_them():
    assert format_seconds(4.26) == "4.3 s"
    assert format_seconds(245) == "4 min 05 s"
    assert format_seconds(3725) == "1 h 02 min"
    assert format_seconds(-1) == "0.0 s"
