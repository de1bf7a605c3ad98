"""Writers -> readers round trips, the parameter table, atomic and non-destructive output, read() dispatch."""
import json
import os

import laspy
import numpy as np
import plyfile
import pypcd4
import pytest

from sprintblur.frames import split_frames
from sprintblur.io.atomic import MANIFEST, atomic_open
from sprintblur.io.read import detect_format, read
from sprintblur.io.recording import PointRecording
from sprintblur.io.writers import write_frames, write_recording, write_table


@pytest.fixture
def rec():
    rng = np.random.default_rng(3)
    n = 1200
    t_ns = 1_700_000_000_000_000_000 + np.sort(rng.integers(0, 150_000_000, n))
    return PointRecording(rng.normal(0, 8, (n, 3)), (t_ns - t_ns[0]) * 1e-9, time_ns=t_ns,
                          reflectivity=rng.integers(0, 256, n), tag=rng.integers(0, 4, n), line=rng.integers(0, 6, n))


@pytest.mark.parametrize("fmt, kw", [("pcd", {"pcd_encoding": "binary"}), ("pcd", {"pcd_encoding": "ascii"}),
                                     ("pcd", {"pcd_encoding": "binary_compressed"}), ("ply", {}),
                                     ("ply", {"ply_binary": False}), ("csv", {}), ("npz", {}), ("las", {}),
                                     ("laz", {})])
def test_recording_round_trip(tmp_path, rec, fmt, kw):
    path = tmp_path / f"r.{fmt}"
    write_recording(path, rec, **kw)
    back = read(path)
    if fmt in ("las", "laz"):   # 0.1 mm grid, GPS time is the float seconds
        np.testing.assert_allclose(back.points, rec.points, atol=0.5e-4 + 1e-9)
        np.testing.assert_array_equal(back.times, rec.times)
    else:
        np.testing.assert_array_equal(back.points, rec.points)
        np.testing.assert_array_equal(back.times, rec.times)
    if fmt not in ("ply", "las", "laz"):
        np.testing.assert_array_equal(back.time_ns, rec.time_ns)
    for k in ("reflectivity", "tag", "line"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k))


def test_other_libraries_read_our_files(tmp_path, rec):
    write_recording(tmp_path / "a.pcd", rec, pcd_encoding="binary_compressed")
    pc = pypcd4.PointCloud.from_path(tmp_path / "a.pcd")
    np.testing.assert_array_equal(pc.numpy(("x", "y", "z")), rec.points)
    write_recording(tmp_path / "a.ply", rec)
    v = plyfile.PlyData.read(str(tmp_path / "a.ply"))["vertex"]
    np.testing.assert_array_equal(v["t"], rec.times)
    write_recording(tmp_path / "a.las", rec)
    las = laspy.read(tmp_path / "a.las")
    np.testing.assert_array_equal(np.asarray(las["line"]), rec.line)


@pytest.mark.parametrize("fmt", ["pcd", "ply", "las", "csv", "npz"])
def test_frames_per_file_and_one_file(tmp_path, rec, fmt):
    frames = split_frames(rec.points, rec.times, 0.05)
    corrected = [f.points + 0.01 for f in frames]
    params = {"r_t": np.array([0.1, 0.2, 0.3]), "n_out": np.array([len(c) for c in corrected])}
    metrics = {"rmse": 0.004, "per_frame_error": np.array([1.0, np.nan, 3.0])}
    out = write_frames(tmp_path / "dir", corrected, format=fmt, times=[f.times for f in frames],
                       parameters=params, metrics=metrics)
    assert [os.path.basename(p) for p in out["frames"]] == [f"frame_0000{i}.{fmt}" for i in range(3)]
    for p, c, f in zip(out["frames"], corrected, frames):
        back = read(p)
        np.testing.assert_allclose(back.points, c, atol=1e-4 if fmt == "las" else 0)
        np.testing.assert_array_equal(back.times, f.times)
    csv_path, json_path = out["table"]
    lines = open(csv_path).read().splitlines()
    assert lines[0] == "frame_index,r_t,n_out,per_frame_error" and lines[2].startswith("1,0.2,")
    doc = json.load(open(json_path))
    assert doc["metrics"]["rmse"] == 0.004 and doc["metrics"]["per_frame_error"][1] is None
    assert doc["files"] == [f"frame_0000{i}.{fmt}" for i in range(3)]
    one = tmp_path / f"all.{fmt}"
    res = write_frames(one, [{"points": c, "times": f.times} for c, f in zip(corrected, frames)], one_file=True,
                       parameters=params)
    back = read(one)
    assert back.metadata["detected"] == ("las" if fmt == "las" else "text" if fmt == "csv" else fmt)
    assert back.metadata["frame"].tolist() == [i for i, c in enumerate(corrected) for _ in range(len(c))]
    assert res["table"][0] == str(tmp_path / "all.frames.csv")


def test_no_overwrite_and_inputs_untouched(tmp_path, rec):
    src = tmp_path / "in.pcd"
    write_recording(src, rec)
    before = src.read_bytes()
    loaded = read(src)
    with pytest.raises(FileExistsError):
        write_recording(src, rec)
    with pytest.raises(ValueError, match="input file"):
        write_recording(src, loaded, overwrite=True)       # the recording's own source is protected
    assert src.read_bytes() == before
    d = tmp_path / "out"
    write_frames(d, [rec.points[:10], rec.points[10:20]], format="ply")
    stamp = (d / "frame_00001.ply").stat().st_mtime_ns
    with pytest.raises(FileExistsError, match="exists"):
        write_frames(d, [rec.points[:5], rec.points[5:9]], format="ply")
    assert (d / "frame_00001.ply").stat().st_mtime_ns == stamp   # nothing was written
    write_frames(d, [rec.points[:5]], format="ply", overwrite=True)
    assert len(read(d / "frame_00000.ply")) == 5
    # The new set replaces the old one whole: no frame of the earlier run is left beside it.
    assert sorted(os.listdir(d)) == ["frame_00000.ply", MANIFEST]
    assert sorted(os.listdir(tmp_path)) == ["in.pcd", "out"]   # no temporary files left


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.bin"
    with pytest.raises(RuntimeError):
        with atomic_open(target, "wb") as f:
            f.write(b"partial")
            raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_open(target, "wb", overwrite=True) as f:
            f.write(b"new")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["x.bin"]


def test_table_and_frame_argument_checks(tmp_path, rec):
    with pytest.raises(ValueError, match="one value a frame"):
        write_frames(tmp_path / "d", [rec.points[:3]], parameters={"r_t": [1.0, 2.0]})
    with pytest.raises(ValueError, match="1-D arrays of one length"):
        write_table(tmp_path / "t", {"a": [1, 2], "b": [1]})
    with pytest.raises(ValueError, match="unknown output format"):
        write_frames(tmp_path / "d", [rec.points[:3]], format="xyz")
    with pytest.raises(ValueError, match="extension"):
        write_recording(tmp_path / "r.dat", rec)


def test_read_dispatch_by_content(tmp_path, rec):
    write_recording(tmp_path / "a.pcd", rec)
    os.rename(tmp_path / "a.pcd", tmp_path / "a.ply")         # content wins over the extension
    r = read(tmp_path / "a.ply")
    assert r.metadata["detected"] == "pcd" and r.metadata["extension_mismatch"] == ".ply"
    (tmp_path / "junk.las").write_bytes(b"not a las file at all")
    with pytest.raises(ValueError, match="bad magic"):
        read(tmp_path / "junk.las")
    (tmp_path / "junk.bin").write_bytes(b"\x00\x01")
    with pytest.raises(ValueError, match="unknown point-cloud format"):
        read(tmp_path / "junk.bin")
    with pytest.raises(FileNotFoundError):
        read(tmp_path / "missing.pcd")
    with pytest.raises(ValueError, match="no option topic"):
        read(tmp_path / "a.ply", topic="/x")
    write_recording(tmp_path / "b.npz", rec)
    assert detect_format(tmp_path / "b.npz") == "npz"
    frames = read(tmp_path / "b.npz").frames(0.05)
    assert sum(len(f) for f in frames) == len(rec)


def test_iter_chunks_cover_the_file(tmp_path, rec):
    from sprintblur.io.read import iter_chunks

    for name in ("c.las", "c.pcd"):
        write_recording(tmp_path / name, rec)
        parts = list(iter_chunks(tmp_path / name, chunk_points=500))
        assert [len(p) for p in parts] == [500, 500, 200]
        whole = read(tmp_path / name)
        np.testing.assert_array_equal(np.concatenate([p.points for p in parts]), whole.points)
        np.testing.assert_array_equal(np.concatenate([p.times for p in parts]), whole.times)


def test_laz_output_is_compressed(tmp_path, rec):
    # laspy picks compression by the file name; the temporary name must keep the .laz ending.
    one = write_recording(tmp_path / "a.laz", rec)
    frames = write_frames(tmp_path / "d", [rec.points[:100], rec.points[100:300]], format="laz")["frames"]
    merged = write_frames(tmp_path / "all.laz", [rec.points[:100], rec.points[100:300]], one_file=True)["frames"]
    for path in [one, *frames, *merged]:
        with laspy.open(path) as f:
            assert f.header.are_points_compressed, path
    np.testing.assert_allclose(read(one).points, rec.points, atol=1e-4)
    plain = write_recording(tmp_path / "a.las", rec)
    with laspy.open(plain) as f:
        assert not f.header.are_points_compressed
    assert os.path.getsize(one) < 0.8 * os.path.getsize(plain)
