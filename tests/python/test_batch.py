"""Batch on a real Dask LocalCluster: good recordings and a corrupt one, results equal to
`sprintblur correct` per file, exit 1, summary files, a rerun skipping what is done."""
import csv
import json
import shutil

import numpy as np
import pytest

pytest.importorskip("distributed")

from sprintblur.batch import folder_names
from sprintblur.cli import main


def test_folder_names_unique():
    names = folder_names(["a/run.lvx", "b/run.lvx", "c/other.csv"])
    assert names[2] == "other" and names[0] != names[1] and all(n.startswith("run-") for n in names[:2])


@pytest.mark.slow
def test_batch_with_corrupt_input(tmp_path, capsys):
    from sprintblur.sim import default_recording

    src = default_recording().lvx_path
    good = [tmp_path / "a.lvx", tmp_path / "b.lvx"]
    for g in good:
        shutil.copy(src, g)
    bad = tmp_path / "bad.lvx"
    bad.write_bytes(open(src, "rb").read()[:5000])
    out = tmp_path / "out"
    args = ["batch", str(good[0]), str(bad), str(good[1]), "-o", str(out), "--workers", "2", "--format", "npz"]
    assert main(args) == 1
    assert "bad.lvx" in capsys.readouterr().out
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["done", "failed", "done"]
    assert "past the end of the file" in rows[1]["error"]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["recordings"][0]["frames"] > 90 and doc["recordings"][0]["top_speed_m_s"] > 5
    # The same as `correct` on the file.
    ref = tmp_path / "ref"
    assert main(["correct", str(good[0]), "-o", str(ref), "--format", "npz"]) == 0
    names = sorted(p.name for p in ref.glob("frame_*.npz"))
    assert names == sorted(p.name for p in (out / "a").glob("frame_*.npz"))
    for n in names:
        a, b = np.load(ref / n), np.load(out / "a" / n)
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    assert (ref / "frames.csv").read_text() == (out / "a" / "frames.csv").read_text()
    # A rerun does only what failed.
    assert main(args) == 1
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["skipped", "failed", "skipped"] and rows[0]["frames"] == "106"
