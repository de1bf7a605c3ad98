"""Damaged files: random truncations and byte changes give a PointRecording or a ValueError, nothing else."""
import os

import numpy as np
import pytest

from sprintblur.io.read import read
from sprintblur.io.recording import PointRecording
from sprintblur.io.writers import write_recording

from test_io_lvx import _records, _u64, build_lvx, build_lvx2


def _good_files(tmp_path):
    rng = np.random.default_rng(0)
    files = {}
    lvx = build_lvx([[(0, d, 0, _u64(10 + p), _records(rng, d, n)) for p, (d, n) in
                      enumerate([(2, 96), (4, 48), (6, 1), (1, 100)])] for _ in range(2)])
    files["a.lvx"] = lvx
    files["a.lvx2"] = build_lvx2([(7, 1, 5, [(1, 2, 3, 4, 5)] * 20), (7, 2, 6, [(1, 2, 3, 4, 5)] * 7)])
    n = 60
    rec = PointRecording(rng.normal(size=(n, 3)), np.linspace(0, 1, n), time_ns=np.arange(n) * 10,
                         reflectivity=rng.integers(0, 255, n), tag=np.zeros(n), line=np.ones(n))
    for name, kw in (("b.pcd", {}), ("c.pcd", {"pcd_encoding": "binary_compressed"}),
                     ("d.pcd", {"pcd_encoding": "ascii"}), ("b.ply", {}), ("b.las", {}), ("b.csv", {}),
                     ("b.npz", {})):
        p = tmp_path / ("src_" + name)
        write_recording(p, rec, **kw)
        files[name] = p.read_bytes()
    return files


def test_damaged_files_never_crash(tmp_path):
    rng = np.random.default_rng(1)
    files = _good_files(tmp_path)
    outcomes = {"ok": 0, "refused": 0}
    for name, good in files.items():
        for trial in range(int(os.environ.get("FUZZ", 60))):
            b = bytearray(good)
            if trial % 3 == 0:
                b = b[:int(rng.integers(0, len(b)))]
            else:   # anywhere, or in the headers, where most of the structure is
                span = len(b) if trial % 3 == 1 else min(len(b), 400)
                for _ in range(int(rng.integers(1, 4))):
                    b[int(rng.integers(0, span))] = int(rng.integers(0, 256))
            path = tmp_path / f"t{trial}_{name}"
            path.write_bytes(bytes(b))
            try:
                r = read(path)
            except ValueError:
                outcomes["refused"] += 1
            else:
                assert isinstance(r, PointRecording)
                outcomes["ok"] += 1
            path.unlink()
    assert outcomes["refused"] > 100 and outcomes["ok"] > 10


def test_damaged_bags_never_crash(tmp_path):
    import shutil

    from test_io_rosbag import CUSTOM, _custom, _store, _write

    rng = np.random.default_rng(2)
    _write(tmp_path / "g.bag", False, {"/l": (CUSTOM, [_custom(_store(False), k, 20, rng)[0] for k in range(3)])})
    _write(tmp_path / "g2", True, {"/l": (CUSTOM, [_custom(_store(True), k, 20, rng)[0] for k in range(3)])})
    db = next((tmp_path / "g2").glob("*.db3"))
    refused = 0
    for name, src in (("bag", tmp_path / "g.bag"), ("db3", db)):
        good = src.read_bytes()
        for trial in range(int(os.environ.get("FUZZ", 60))):
            b = bytearray(good)
            if trial % 3 == 0:
                b = b[:int(rng.integers(0, len(b)))]
            else:
                span = len(b) if trial % 3 == 1 else min(len(b), 600)
                for _ in range(int(rng.integers(1, 4))):
                    b[int(rng.integers(0, span))] = int(rng.integers(0, 256))
            if name == "bag":
                target = tmp_path / f"t{trial}.bag"
                target.write_bytes(bytes(b))
            else:
                target = tmp_path / f"d{trial}"
                target.mkdir()
                shutil.copy(db.parent / "metadata.yaml", target)
                (target / db.name).write_bytes(bytes(b))
            try:
                assert isinstance(read(target, topic="/l"), PointRecording)
            except ValueError:
                refused += 1
    assert refused > 20
