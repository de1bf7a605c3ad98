"""Progress of long work on stderr, drawn only when stderr is a terminal (scripts and logs
get the plain result lines instead): a bar, the count, the time spent and an estimate of the
time left from the rate so far. Every long command draws it this way (the study's methods,
simulation, training epochs, batch)."""
from __future__ import annotations

import sys
import time


def format_seconds(s: float) -> str:
    """12.3 s, 4 min 05 s, 1 h 02 min."""
    s = max(float(s), 0.0)
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


class Progress:
    def __init__(self, label: str, total: int, stream=None):
        self.label, self.total, self.done = label, max(int(total), 1), 0
        self.stream = stream or sys.stderr
        self.live = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()

    def step(self, note: str = "") -> None:
        self.done += 1
        if self.live:
            width = 30
            filled = int(width * self.done / self.total)
            bar = "#" * filled + "-" * (width - filled)
            elapsed = time.perf_counter() - self.start
            left = elapsed / self.done * (self.total - self.done)
            eta = f"~{format_seconds(left)} left" if self.done < self.total else "done"
            self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {format_seconds(elapsed)}, "
                              f"{eta:<12} {note:<24.24}")
            if self.done >= self.total:
                self.stream.write("\n")
            self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.live and self.done < self.total:
            self.stream.write("\n")
        return False
