"""Tables I-III of the paper from a RecognitionResult: text, Markdown and CSV, the paper's
figures beside ours. Files are written atomically (temporary file, then rename)."""
from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from pathlib import Path

# The paper's reported values (section IV-B); methods it does not report are left blank.
PAPER = {
    "none": {"all": 37.0, "first": 27.8, "second": 45.9, "points_first": 1859.0, "points_second": 614.5},
    "previous": {"all": 53.2, "seconds_per_frame": 3.11},
    "proposed": {"all": 69.6, "first": 61.2, "second": 80.6, "points_first": 1782.4, "points_second": 590.6,
                 "seconds_per_frame": 3.73},
}
LABELS = {"none": "Original", "sor": "SOR only", "previous": "Previous [12]", "proposed": "Proposed",
          "deskew": "Deskew", "deskew+proposed": "Deskew + proposed"}
TITLES = {"all": "Table I: recognition as person, all frames",
          "first": "Table II: first half of the run",
          "second": "Table III: second half of the run"}


def _fmt(v, digits=1):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) else str(v)


def table_rows(result, part: str) -> tuple[list[str], list[list]]:
    """(header, rows of raw values) of Table I ('all') or II/III ('first'/'second')."""
    summary = result.summary()
    metric_keys = []
    for row in summary:
        for k in row:
            if k not in metric_keys and not k.startswith(("acc_", "points_")) and k not in (
                    "method", "frames", "seconds_per_frame"):
                metric_keys.append(k)
    if part == "all":
        header = ["method", "frames", "accuracy_mean", "accuracy_std", "paper_accuracy", "mean_points",
                  "seconds_per_frame", "paper_seconds_per_frame"] + metric_keys
    else:
        header = ["method", "frames", "mean_points", "paper_mean_points", "accuracy_mean", "accuracy_std",
                  "paper_accuracy"]
    rows = []
    for row in summary:
        m = row["method"]
        paper = PAPER.get(m, {})
        n = row["frames"]
        if part == "all":
            rows.append([m, n, row["acc_all_mean"], row["acc_all_std"], paper.get("all"), row["points_all_mean"],
                         row["seconds_per_frame"], paper.get("seconds_per_frame")]
                        + [row.get(k) for k in metric_keys])
        else:
            frames = n // 2 if part == "first" else n - n // 2
            rows.append([m, frames, row[f"points_{part}_mean"], paper.get(f"points_{part}"),
                         row[f"acc_{part}_mean"], row[f"acc_{part}_std"], paper.get(part)])
    return header, rows


def to_markdown(result) -> str:
    out = []
    seeds = ", ".join(str(s) for s in result.seeds)
    for part in ("all", "first", "second"):
        header, rows = table_rows(result, part)
        out.append(f"### {TITLES[part]}\n")
        if part == "all":
            extra = header[8:]
            cols = ["Method", "Frames", "Accuracy [%] (mean ± std)", "Paper [%]", "Mean points",
                    "Time [s/frame]", "Paper [s/frame]"] + extra
            lines = [[LABELS.get(r[0], r[0]), str(r[1]), f"{_fmt(r[2])} ± {_fmt(r[3])}", _fmt(r[4]), _fmt(r[5]),
                      _fmt(r[6], 4), _fmt(r[7], 2)] + [_fmt(v, 4) for v in r[8:]] for r in rows]
        else:
            cols = ["Method", "Frames", "Mean points", "Paper points", "Accuracy [%] (mean ± std)", "Paper [%]"]
            lines = [[LABELS.get(r[0], r[0]), str(r[1]), _fmt(r[2]), _fmt(r[3]), f"{_fmt(r[4])} ± {_fmt(r[5])}",
                      _fmt(r[6])] for r in rows]
        out.append("| " + " | ".join(cols) + " |")
        out.append("|" + "|".join("---" for _ in cols) + "|")
        out.extend("| " + " | ".join(line) + " |" for line in lines)
        out.append("")
    out.append(f"{len(result.seeds)} repeats (sampling seeds {seeds}), {result.num_points} points per frame; "
               f"classification {1000 * result.seconds_classify_per_frame:.1f} ms per frame.")
    return "\n".join(out) + "\n"


def to_text(result) -> str:
    """A plain-text version for the terminal (the Markdown tables read fine as text)."""
    return to_markdown(result).replace("### ", "")


def to_csv(result, part: str) -> str:
    header, rows = table_rows(result, part)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def _chmod_like_open(fd: int) -> None:
    """mkstemp creates files 0600; give the result the mode open() would (0666 less umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        _chmod_like_open(fd)
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_tables(result, out_dir: str | os.PathLike, stem: str = "recognition") -> list[Path]:
    """<stem>_table1.csv, _table2.csv, _table3.csv and <stem>_tables.md in out_dir."""
    out_dir = Path(out_dir)
    written = []
    for i, part in enumerate(("all", "first", "second"), start=1):
        p = out_dir / f"{stem}_table{i}.csv"
        atomic_write_text(p, to_csv(result, part))
        written.append(p)
    p = out_dir / f"{stem}_tables.md"
    atomic_write_text(p, to_markdown(result))
    written.append(p)
    return written
