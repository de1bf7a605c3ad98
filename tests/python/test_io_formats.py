"""PCD, PLY, LAS/LAZ, NumPy and text readers: files from other libraries read back exactly, and refusals."""
import struct

import laspy
import lzf as c_lzf
import numpy as np
import plyfile
import pypcd4
import pytest

from sprintblur.io import lzf_codec
from sprintblur.io.las import iter_las, read_las
from sprintblur.io.livox_csv import iter_livox_csv, read_livox_csv, read_text
from sprintblur.io.numpy_formats import read_npy, read_npz
from sprintblur.io.pcd import read_pcd
from sprintblur.io.ply import read_ply


@pytest.fixture
def cloud():
    rng = np.random.default_rng(42)
    n = 500
    return {"xyz": rng.normal(0, 10, (n, 3)).astype(np.float32), "i": rng.integers(0, 256, n).astype(np.float32),
            "t": np.sort(rng.uniform(0, 0.1, n)), "ring": rng.integers(0, 6, n).astype(np.uint16)}


# ------------------------------------------------------------------------- LZF
def test_lzf_matches_the_c_library():
    rng = np.random.default_rng(0)
    samples = [b"", b"a", b"abcabcabcabcabcabc" * 50, bytes(rng.integers(0, 4, 20000, dtype=np.uint8)),
               rng.normal(size=3000).astype(np.float32).tobytes(), b"\0" * 10000]
    for raw in samples:
        mine = lzf_codec.compress(raw, use_c=False)
        assert lzf_codec.decompress(mine, len(raw), use_c=False) == raw
        if raw:
            assert c_lzf.decompress(mine, len(raw)) == raw            # the C library reads ours
            theirs = c_lzf.compress(raw, len(raw) + 64)
            if theirs is not None:
                assert lzf_codec.decompress(theirs, len(raw), use_c=False) == raw   # we read theirs
    assert len(lzf_codec.compress(b"\0" * 10000, use_c=False)) < 200


@pytest.mark.parametrize("data, n", [(b"\x05abc", 6), (b"\x20\x05", 3), (b"\x00a\x20\x00", 10), (b"\x00a", 2)])
def test_lzf_refuses_corrupt_streams(data, n):
    with pytest.raises(ValueError, match="corrupt LZF"):
        lzf_codec.decompress(data, n, use_c=False)
    with pytest.raises(ValueError, match="corrupt LZF"):
        lzf_codec.decompress(data, n, use_c=True)


# ------------------------------------------------------------------------- PCD
@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_written_by_pypcd4(tmp_path, cloud, encoding):
    pc = pypcd4.PointCloud.from_points([cloud["xyz"][:, 0], cloud["xyz"][:, 1], cloud["xyz"][:, 2], cloud["i"],
                                        cloud["ring"], cloud["t"]],
                                       ("x", "y", "z", "intensity", "ring", "time"),
                                       (np.float32, np.float32, np.float32, np.float32, np.uint16, np.float64))
    path = tmp_path / "c.pcd"
    pc.save(path, encoding=pypcd4.Encoding(encoding))
    rec = read_pcd(path)
    if encoding == "ascii":   # pypcd4 prints rounded decimals: compare with the printed values
        text = path.read_text().split("DATA ascii\n", 1)[1].split()
        vals = np.array([float(v) for v in text]).reshape(-1, 6)
        np.testing.assert_array_equal(rec.points, vals[:, :3].astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(rec.times, vals[:, 5])
        np.testing.assert_allclose(rec.points, cloud["xyz"], rtol=1e-6, atol=1e-9)
    else:
        np.testing.assert_array_equal(rec.points, cloud["xyz"].astype(np.float64))
        np.testing.assert_array_equal(rec.times, cloud["t"])
    assert rec.reflectivity.tolist() == cloud["i"].astype(int).tolist()
    assert rec.line.tolist() == cloud["ring"].tolist()
    assert rec.metadata["pcd_encoding"] == encoding


def test_pcd_integer_time_padding_and_counts(tmp_path):
    head = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z _ offset_time normal\nSIZE 4 4 4 1 4 4\nTYPE F F F U U F\n"
            "COUNT 1 1 1 3 1 2\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary\n")
    body = b"".join(struct.pack("<fff3sIff", 1.5, 2.5, 3.5, b"...", t, 0.0, 1.0) for t in (1000, 5167))
    path = tmp_path / "p.pcd"
    path.write_bytes(head.encode() + body)
    rec = read_pcd(path)
    assert rec.points.tolist() == [[1.5, 2.5, 3.5]] * 2
    assert rec.time_ns.tolist() == [1000, 5167]
    assert rec.times.tolist() == [0.0, 4.167e-6]
    assert "normal" in rec.metadata["fields"]


@pytest.mark.parametrize("mutate, message", [
    (lambda h, b: (h.replace("DATA binary", "DATA zip"), b), "unknown PCD DATA"),
    (lambda h, b: (h.replace("DATA binary\n", ""), b), "no DATA line|lacks DATA"),
    (lambda h, b: (h, b[:-3]), "truncated"),
    (lambda h, b: (h.replace("POINTS 2", "POINTS 3"), b), "does not match WIDTH"),
    (lambda h, b: (h.replace("WIDTH 2", "WIDTH 200000000").replace("POINTS 2", "POINTS 200000000"), b), "truncated"),
    (lambda h, b: (h.replace("TYPE F F F", "TYPE F F Q"), b), "unsupported type"),
    (lambda h, b: (h.replace("FIELDS x y z", "FIELDS a b c"), b), "no x/y/z field"),
    (lambda h, b: (h.replace("SIZE 4 4 4", "SIZE 4 4"), b), "different lengths"),
])
def test_pcd_refusals(tmp_path, mutate, message):
    h = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n"
    b = struct.pack("<6f", *range(6))
    h2, b2 = mutate(h, b)
    path = tmp_path / "bad.pcd"
    path.write_bytes(h2.encode() + b2)
    with pytest.raises(ValueError, match=message) as e:
        read_pcd(path)
    assert str(path) in str(e.value)


def test_pcd_compressed_and_ascii_refusals(tmp_path):
    h = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA "
    raw = np.arange(6, dtype="<f4").tobytes()
    comp = lzf_codec.compress(raw, use_c=False)
    p = tmp_path / "c.pcd"
    p.write_bytes((h + "binary_compressed\n").encode() + struct.pack("<II", len(comp), 99) + comp)
    with pytest.raises(ValueError, match="raw size 99"):
        read_pcd(p)
    p.write_bytes((h + "binary_compressed\n").encode() + struct.pack("<II", len(comp), 24) + comp[:-2])
    with pytest.raises(ValueError, match="truncated"):
        read_pcd(p)
    p.write_bytes((h + "binary_compressed\n").encode() + struct.pack("<II", len(comp), 24) + b"\x1f" + comp[1:])
    with pytest.raises(ValueError, match="corrupt LZF"):
        read_pcd(p)
    p.write_bytes((h + "ascii\n1 2 3\n").encode())
    with pytest.raises(ValueError, match="2 points but its ascii data has 1"):
        read_pcd(p)
    p.write_bytes((h + "ascii\n1 2 3\n4 five 6\n").encode())
    with pytest.raises(ValueError, match="bad PCD ascii"):
        read_pcd(p)


# ------------------------------------------------------------------------- PLY
@pytest.mark.parametrize("text, byte_order", [(True, "="), (False, "<"), (False, ">")])
def test_ply_written_by_plyfile(tmp_path, cloud, text, byte_order):
    n = len(cloud["t"])
    v = np.empty(n, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "u1"), ("timestamp", "f8")])
    v["x"], v["y"], v["z"] = cloud["xyz"].T
    v["intensity"] = cloud["i"].astype(np.uint8)
    v["timestamp"] = cloud["t"]
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    el = [plyfile.PlyElement.describe(v, "vertex"), plyfile.PlyElement.describe(faces, "face")]
    path = tmp_path / "c.ply"
    plyfile.PlyData(el, text=text, byte_order=byte_order, comments=["made elsewhere"]).write(str(path))
    rec = read_ply(path)
    np.testing.assert_array_equal(rec.points, cloud["xyz"].astype(np.float64))
    np.testing.assert_array_equal(rec.times, cloud["t"])
    assert rec.reflectivity.tolist() == cloud["i"].astype(int).tolist()
    assert "made elsewhere" in rec.metadata["comments"]


def test_ply_skips_elements_before_the_vertices(tmp_path):
    head = ("ply\nformat binary_little_endian 1.0\nelement camera 2\nproperty float a\nproperty uchar b\n"
            "element vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n")
    body = struct.pack("<fBfB", 1, 2, 3, 4) + struct.pack("<6d", 1, 2, 3, 4, 5, 6)
    path = tmp_path / "s.ply"
    path.write_bytes(head.encode() + body)
    rec = read_ply(path)
    assert rec.points.tolist() == [[1, 2, 3], [4, 5, 6]] and rec.metadata["time_source"] is None
    with pytest.raises(ValueError, match="no time field"):
        read_ply(path, require_time=True)


@pytest.mark.parametrize("head, body, message", [
    ("plx\n", b"", "not a PLY"),
    ("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     "property float z\nend_header\n", struct.pack("<6f", *range(6)), "truncated"),
    ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n", b"", "no end_header"),
    ("ply\nformat binary_middle_endian 1.0\nend_header\n", b"", "unknown PLY format"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", b"", "unknown PLY property"),
    ("ply\nformat ascii 1.0\nelement face 1\nproperty float x\nend_header\n", b"1\n", "no vertex element"),
    ("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
     b"1 2 3\n", "announces 2 vertices"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
     b"1 two 3\n", "bad PLY ascii"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar int x\nend_header\n", b"1 2\n", "list property"),
    ("ply\nformat ascii 1.0\nelement vertex -1\nproperty float x\nend_header\n", b"", "negative"),
])
def test_ply_refusals(tmp_path, head, body, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(head.encode() + body)
    with pytest.raises(ValueError, match=message):
        read_ply(path)


# ------------------------------------------------------------------------- LAS / LAZ
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_las_written_by_laspy(tmp_path, cloud, ext):
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([0.0, 0.0, 0.0])
    las = laspy.LasData(header)
    xyz = np.round(cloud["xyz"].astype(np.float64), 3)
    las.x, las.y, las.z = xyz.T
    las.gps_time = 1.4e9 + cloud["t"]
    las.intensity = cloud["i"].astype(np.uint16)
    las.return_number = np.where(np.arange(len(xyz)) % 2, 2, 1)
    las.number_of_returns = np.full(len(xyz), 2)
    path = tmp_path / ("c" + ext)
    las.write(str(path))
    rec = read_las(path)
    np.testing.assert_allclose(rec.points, xyz, atol=1e-9)
    np.testing.assert_array_equal(rec.times, 1.4e9 + cloud["t"])
    assert rec.reflectivity.tolist() == cloud["i"].astype(int).tolist()
    assert rec.return_index.tolist() == [i % 2 for i in range(len(xyz))]
    assert rec.metadata["format"] == ext[1:]
    chunks = list(iter_las(path, chunk_points=128))
    assert [len(c) for c in chunks] == [128, 128, 128, 116]
    np.testing.assert_array_equal(np.concatenate([c.points for c in chunks]), rec.points)
    assert len(read_las(path, max_points=10)) == 10


def test_las_refusals(tmp_path, cloud):
    p = tmp_path / "x.las"
    p.write_bytes(b"LASF" + b"\0" * 50)
    with pytest.raises(ValueError, match=str(p)):
        read_las(p)
    las = laspy.LasData(laspy.LasHeader(point_format=6, version="1.4"))
    las.x, las.y, las.z = cloud["xyz"].astype(np.float64).T
    las.write(str(p))
    good = p.read_bytes()
    p.write_bytes(good[:-300])
    with pytest.raises(ValueError, match="truncated"):
        read_las(p)
    p.write_bytes(good[:100] + struct.pack("<I", 4_000_000_000) + good[104:])   # number of VLRs
    with pytest.raises(ValueError, match="absurd LAS VLR count"):
        read_las(p)
    p.write_bytes(good[:96] + struct.pack("<I", 10**9) + good[100:])            # offset to the points
    with pytest.raises(ValueError, match="do not fit"):
        read_las(p)


# ------------------------------------------------------------------------- NumPy
def test_npy_and_npz(tmp_path, cloud):
    a = np.column_stack([cloud["xyz"].astype(np.float64), cloud["t"], cloud["i"]])
    np.save(tmp_path / "a.npy", a)
    rec = read_npy(tmp_path / "a.npy")
    np.testing.assert_array_equal(rec.points, a[:, :3])
    np.testing.assert_array_equal(rec.times, cloud["t"])
    assert rec.reflectivity.tolist() == cloud["i"].astype(int).tolist()
    np.save(tmp_path / "b.npy", a[:, :3])
    assert read_npy(tmp_path / "b.npy").metadata["time_source"] is None
    st = np.zeros(3, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("t", "f8")])
    st["t"] = [0, 1, 2]
    np.save(tmp_path / "s.npy", st)
    assert read_npy(tmp_path / "s.npy").times.tolist() == [0, 1, 2]
    ns = 1_700_000_000_000_000_001 + np.arange(len(a))
    np.savez(tmp_path / "c.npz", points=a[:, :3], time_ns=ns, tag=np.ones(len(a), np.uint8), calib=np.eye(3))
    rz = read_npz(tmp_path / "c.npz")
    assert rz.time_ns.tolist() == ns.tolist() and rz.times[1] == 1e-9
    assert rz.tag.tolist() == [1] * len(a) and rz.metadata["arrays"]["calib"].shape == (3, 3)


@pytest.mark.parametrize("make, message", [
    (lambda p: np.save(p, np.zeros((4, 2))), "must be numeric"),
    (lambda p: np.save(p, np.array(["a", "b"])), "must be numeric"),
    (lambda p: p.write_bytes(b"\x93NUMPY\x01\x00garbage"), "not a readable"),
])
def test_npy_refusals(tmp_path, make, message):
    p = tmp_path / "bad.npy"
    make(p)
    with pytest.raises(ValueError, match=message):
        read_npy(p)


def test_npz_refusals(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, pts=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="no 'points'"):
        read_npz(p)
    np.savez(p, points=np.zeros((3, 3)), times=np.zeros(4))
    with pytest.raises(ValueError, match="'times' has shape"):
        read_npz(p)
    p.write_bytes(b"PK\x03\x04broken")
    with pytest.raises(ValueError, match="not a readable"):
        read_npz(p)


# ------------------------------------------------------------------------- text
LIVOX_HEAD = ("Version,Slot ID,LiDAR Index,Rsvd,Error Code,Timestamp Type,Data Type,Timestamp,X,Y,Z,"
              "Reflectivity,Tag,Ori_x,Ori_y,Ori_z,Ori_radius,Ori_theta,Ori_phi\n")


def _livox_rows(ts, n, dtype=2, lidar=1):
    rows = []
    for i in range(n):
        x, y, z = 4971 + i, -365 - i, 411
        rows.append(f"5,1,{lidar},0,0x00000000,0,{dtype},{ts},{x / 1000:.3f},{y / 1000:.3f},{z / 1000:.3f},"
                    f"{i % 256},{i % 3},{x},{y},{z},0,0,0\n")
    return rows


def test_livox_viewer_csv(tmp_path):
    t0 = 1_700_000_000_000_000_000
    rows = _livox_rows(t0, 96) + _livox_rows(t0 + 400_000, 96) + _livox_rows(t0 + 800_000, 10, dtype=4)
    p = tmp_path / "v.csv"
    p.write_text(LIVOX_HEAD + "".join(rows))
    rec = read_livox_csv(p)
    assert len(rec) == 202
    assert rec.time_ns[:96].tolist() == [t0 + 4167 * i for i in range(96)]
    assert rec.time_ns[96] == t0 + 400_000
    assert rec.time_ns[192:].tolist() == [t0 + 800_000 + 4167 * (i // 2) for i in range(10)]  # pairs share a time
    assert rec.points[0].tolist() == [4.971, -0.365, 0.411]
    assert rec.tag[:3].tolist() == [0, 1, 2]
    chunks = list(iter_livox_csv(p, chunk_rows=50))   # packages split across chunks keep their count
    np.testing.assert_array_equal(np.concatenate([c.time_ns for c in chunks]), rec.time_ns)
    np.testing.assert_array_equal(np.concatenate([c.times for c in chunks]), rec.times)
    m40 = tmp_path / "m.csv"
    m40.write_text(LIVOX_HEAD + "".join(_livox_rows(5, 3, dtype=0)))
    assert read_livox_csv(m40).time_ns.tolist() == [5, 10_005, 20_005]


def test_livox_csv_refusals(tmp_path):
    p = tmp_path / "v.csv"
    p.write_text(LIVOX_HEAD + "".join(_livox_rows(5, 2))[:-30] + "\n")
    with pytest.raises(ValueError, match="bad Livox CSV row"):
        read_livox_csv(p)
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a Livox Viewer CSV"):
        read_livox_csv(p)


def test_plain_text(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("# comment\n1 2 3 0.5\n4 5 6 0.75\n")
    r = read_text(p)     # a 4th column without a name is no time: only a name or the user makes it one
    assert r.points.tolist() == [[1, 2, 3], [4, 5, 6]] and not r.has_time and r.times.tolist() == [0, 0]
    assert r.metadata["fields"]["c3"].tolist() == [0.5, 0.75]
    r = read_text(p, time_column=3)
    assert r.has_time and r.times.tolist() == [0.5, 0.75]
    q = tmp_path / "b.csv"
    q.write_text("stamp;px;py;pz;i\n1000;1;2;3;9\n2000;4;5;6;8\n")
    r = read_text(q, x="px", y=2, z="pz", time_column="stamp", time_unit="ms")
    assert r.points.tolist() == [[1, 2, 3], [4, 5, 6]] and r.times.tolist() == [1.0, 2.0]
    r = read_text(q, x="px", y="py", z="pz", time_column=0, time_unit="ns")
    assert r.time_ns.tolist() == [1000, 2000]
    big = tmp_path / "c.csv"
    big.write_text("x,y,z,t\n0,0,0,1700000000000000001\n0,0,1,1700000000000000002\n")
    assert read_text(big, time_unit="ns").time_ns.tolist() == [1700000000000000001, 1700000000000000002]
    with pytest.raises(ValueError, match="no column 'q'"):
        read_text(q, x="q")
    with pytest.raises(ValueError, match="cannot find x, y, z"):
        read_text(q)
    bad = tmp_path / "d.csv"
    bad.write_text("x,y,z\n1,2,3\n1,2\n")
    with pytest.raises(ValueError, match="bad row"):
        read_text(bad)
    with pytest.raises(ValueError, match="time_unit"):
        read_text(p, time_unit="fortnights")
