"""LVX v1.1 / v0 / LVX2 reading, against files built here from the specification with struct.pack."""
import math
import struct

import numpy as np
import pytest

from sprintblur.io.lvx_reader import index_lvx, iter_lvx, read_lvx
from sprintblur.io.lvx2 import iter_lvx2, read_lvx2

MAGIC = 0xAC0EA767
REC = {  # data type -> (struct format of one record, records a package)
    0: ("<iiiB", 100), 1: ("<IHHB", 100), 2: ("<iiiBB", 96), 3: ("<IHHBB", 96),
    4: ("<iiiBBiiiBB", 48), 5: ("<HHIBBIBB", 48), 6: ("<ffffff", 1),
    7: ("<" + "iiiBB" * 3, 30), 8: ("<HH" + "IBB" * 3, 30),
}
V0_REC = {0: ("<fffB", 100), 2: ("<fffBB", 96)}


def _records(rng, d, n):
    """Random records of data type d as lists of tuples."""
    out = []
    for _ in range(n):
        if d in (0, 2):
            r = [int(v) for v in rng.integers(-200_000, 200_000, 3)] + [int(rng.integers(0, 256))]
            out.append(tuple(r + ([int(rng.integers(0, 256))] if d == 2 else [])))
        elif d in (1, 3):
            r = [int(rng.integers(0, 200_000)), int(rng.integers(0, 18000)), int(rng.integers(0, 36000)),
                 int(rng.integers(0, 256))]
            out.append(tuple(r + ([int(rng.integers(0, 256))] if d == 3 else [])))
        elif d == 4 or d == 7:
            k = 2 if d == 4 else 3
            r = []
            for _ in range(k):
                r += [int(v) for v in rng.integers(-200_000, 200_000, 3)] + [int(v) for v in rng.integers(0, 256, 2)]
            out.append(tuple(r))
        elif d == 5 or d == 8:
            k = 2 if d == 5 else 3
            r = [int(rng.integers(0, 18000)), int(rng.integers(0, 36000))]
            for _ in range(k):
                r += [int(rng.integers(0, 200_000))] + [int(v) for v in rng.integers(0, 256, 2)]
            out.append(tuple(r))
        elif d == 6:
            out.append(tuple(float(v) for v in rng.normal(size=6).astype(np.float32)))
    return out


def _expected(d, recs, ts, step):
    """(xyz metres, reflectivity, tag, time ns) as the specification defines them, by plain loops."""
    pts, refl, tag, t = [], [], [], []

    def sph(depth, theta, phi):
        th, ph = math.radians(theta * 0.01), math.radians(phi * 0.01)
        m = depth * 0.001
        return (m * math.sin(th) * math.cos(ph), m * math.sin(th) * math.sin(ph), m * math.cos(th))

    for i, r in enumerate(recs):
        ti = ts + i * step
        if d in (0, 2):
            pts.append(tuple(v * 0.001 for v in r[:3])); refl.append(r[3]); tag.append(r[4] if d == 2 else 0); t.append(ti)
        elif d in (1, 3):
            pts.append(sph(r[0], r[1], r[2])); refl.append(r[3]); tag.append(r[4] if d == 3 else 0); t.append(ti)
        elif d in (4, 7):
            for j in range(2 if d == 4 else 3):
                q = r[5 * j:5 * j + 5]
                pts.append(tuple(v * 0.001 for v in q[:3])); refl.append(q[3]); tag.append(q[4]); t.append(ti)
        elif d in (5, 8):
            for j in range(2 if d == 5 else 3):
                q = r[2 + 3 * j:5 + 3 * j]
                pts.append(sph(q[0], r[0], r[1])); refl.append(q[1]); tag.append(q[2]); t.append(ti)
    return pts, refl, tag, t


def build_lvx(frames, devices=((b"0TFDH5R006", 2),), v0=False, frame_ms=50):
    """frames: list of lists of (device_index, data_type, timestamp_type, ts_bytes8, records)."""
    out = bytearray(struct.pack("<16s4BI", b"livox_tech", 1, 0 if v0 else 1, 0, 0, MAGIC))
    if v0:
        out += struct.pack("<B", len(devices))
    else:
        out += struct.pack("<IB", frame_ms, len(devices))
    for i, (sn, dtype) in enumerate(devices):
        if v0:
            out += struct.pack("<16s16sBB6f", sn, b"", i, dtype, 1.0, 2.0, 3.0, 0.1, 0.2, 0.8)
        else:
            out += struct.pack("<16s16sBBB6f", sn, b"HUB", i, dtype, 1, 1.0, 2.0, 3.0, 0.1, 0.2, 0.8)
    for k, pkgs in enumerate(frames):
        body = bytearray()
        for dev, d, tst, tsb, recs in pkgs:
            body += struct.pack("<BBBBBIBB8s", dev, 5, 1, 1, 0, 0, tst, d, tsb)
            fmt = (V0_REC if v0 else REC)[d][0]
            for r in recs:
                body += struct.pack(fmt, *r)
        hsize = 32 if v0 else 24
        cur = len(out)
        nxt = cur + hsize + len(body)
        out += struct.pack("<QQQQ", cur, nxt, k, len(pkgs)) if v0 else struct.pack("<QQQ", cur, nxt, k)
        out += body
    return bytes(out)


def _u64(v):
    return struct.pack("<Q", v)


@pytest.mark.parametrize("d", [0, 1, 2, 3, 4, 5, 7, 8])
def test_every_point_type_to_the_mm_and_ns(tmp_path, d):
    rng = np.random.default_rng(d)
    n = REC[d][1]
    t0 = 1_700_000_000_123_456_789
    pk = [[(0, d, 0, _u64(t0 + 1_000_000 * (3 * f + p)), _records(rng, d, n)) for p in range(3)] for f in range(2)]
    path = tmp_path / f"t{d}.lvx"
    path.write_bytes(build_lvx(pk))
    rec = read_lvx(path)
    exp_p, exp_r, exp_t, exp_ns = [], [], [], []
    for frame in pk:
        for _, _, _, tsb, recs in frame:
            p, r, tg, t = _expected(d, recs, struct.unpack("<Q", tsb)[0], 4167)
            exp_p += p; exp_r += r; exp_t += tg; exp_ns += t
    assert len(rec) == len(exp_p)
    np.testing.assert_allclose(rec.points, np.array(exp_p), atol=1e-9)
    assert rec.reflectivity.tolist() == exp_r and rec.tag.tolist() == exp_t
    assert rec.time_ns.tolist() == exp_ns
    assert rec.metadata["time_origin_ns"] == t0
    np.testing.assert_allclose(rec.times, (np.array(exp_ns) - t0) * 1e-9, atol=1e-12)
    if d in (4, 5, 7, 8):
        k = 2 if d in (4, 5) else 3
        assert rec.return_index.tolist() == list(range(k)) * (len(exp_p) // k)
    assert rec.device["type"] == "tele-15" and rec.device["serial"] == "0TFDH5R006"
    assert rec.device["extrinsics"]["z"] == pytest.approx(0.8)


def test_mixed_types_imu_mid40_interval_and_gps_time(tmp_path):
    rng = np.random.default_rng(7)
    # UTC 2024-03-05 14h + 1,234,567 us; device 1 is a Mid-40 (10,000 ns spacing).
    utc = struct.pack("<BBBBI", 24, 3, 5, 14, 1_234_567)
    utc_ns = (np.datetime64("2024-03-05T14:00:00", "ns").astype(np.int64) + 1_234_567_000).item()
    r2, r0, imu = _records(rng, 2, 96), _records(rng, 0, 100), _records(rng, 6, 1)
    frames = [[(0, 2, 3, utc, r2), (1, 6, 0, _u64(5), imu), (1, 0, 0, _u64(utc_ns + 10), r0)]]
    path = tmp_path / "mixed.lvx"
    path.write_bytes(build_lvx(frames, devices=((b"TELE", 2), (b"MID40", 1))))
    rec = read_lvx(path)
    assert len(rec) == 196
    assert rec.time_ns[:96].tolist() == [utc_ns + 4167 * i for i in range(96)]
    assert rec.time_ns[96:].tolist() == [utc_ns + 10 + 10_000 * i for i in range(100)]
    assert rec.metadata["device_index"].tolist() == [0] * 96 + [1] * 100
    np.testing.assert_allclose(rec.points[96:], np.array([r[:3] for r in r0]) * 0.001)
    assert rec.metadata["imu"]["time_ns"].tolist() == [5]
    assert rec.metadata["imu"]["gyro_x"][0] == np.float32(imu[0][0])
    assert rec.metadata["data_types"] == [0, 2, 6]
    assert index_lvx(path).package_offset.tolist()[0] == 24 + 5 + 2 * 59 + 24


def test_v0_layout_floats(tmp_path):
    rng = np.random.default_rng(3)
    recs = [tuple(float(np.float32(v)) for v in rng.normal(5, 1, 3)) + (int(rng.integers(0, 256)),) for _ in range(100)]
    recs2 = [r + (7,) for r in recs[:96]]
    path = tmp_path / "v0.lvx"
    path.write_bytes(build_lvx([[(0, 0, 0, _u64(1000), recs)], [(0, 2, 0, _u64(500_000), recs2)]], v0=True))
    rec = read_lvx(path)
    assert rec.metadata["layout"] == "v0"
    np.testing.assert_array_equal(rec.points[:100], np.array([r[:3] for r in recs]))
    assert rec.tag[100:].tolist() == [7] * 96
    assert rec.time_ns[:3].tolist() == [1000, 5167, 9334]
    assert rec.device["extrinsics"]["enabled"] is None


def test_iter_window_and_max_points(tmp_path):
    rng = np.random.default_rng(1)
    pk = [[(0, 2, 0, _u64(1_000_000_000 + 400_000 * (4 * f + p)), _records(rng, 2, 96)) for p in range(4)]
          for f in range(5)]
    path = tmp_path / "long.lvx"
    path.write_bytes(build_lvx(pk))
    full = read_lvx(path)
    chunks = list(iter_lvx(path, chunk_frames=2))
    assert [len(c) for c in chunks] == [768, 768, 384]
    np.testing.assert_array_equal(np.concatenate([c.points for c in chunks]), full.points)
    np.testing.assert_array_equal(np.concatenate([c.times for c in chunks]), full.times)
    w = read_lvx(path, time_window=(0.001, 0.002))
    assert len(w) and (w.times >= 0.001).all() and (w.times < 0.002).all()
    np.testing.assert_array_equal(w.points, full.points[(full.times >= 0.001) & (full.times < 0.002)])
    m = read_lvx(path, max_points=100)
    np.testing.assert_array_equal(m.points, full.points[:100])
    assert m.metadata["limited_to_max_points"] == 100
    frames = full.frames(0.002)
    assert sum(len(fr) for fr in frames) == len(full)


def _good(tmp_path, name="g.lvx"):
    rng = np.random.default_rng(0)
    data = build_lvx([[(0, 2, 0, _u64(10), _records(rng, 2, 96)) for _ in range(2)] for _ in range(2)])
    return data


@pytest.mark.parametrize("mutate, message", [
    (lambda b: b"XXvox_tech" + b[10:], "signature"),
    (lambda b: b[:20] + b"\0\0\0\0" + b[24:], "magic"),
    (lambda b: b[:16] + bytes([1, 7]) + b[18:], "version"),
    (lambda b: b[:-100], "past the end"),
    (lambda b: b[:10], "too short"),
    (lambda b: b[:24 + 5 + 30], "truncated device info"),
    (lambda b: b[:28] + bytes([200]) + b[29:], "absurd device count"),
    (lambda b: b[:112 + 10] + bytes([9]) + b[113 + 10:], "unknown point data type 9"),
    (lambda b: b[:112 + 9] + bytes([2]) + b[113 + 9:], "unknown timestamp type 2"),
    (lambda b: b[:112] + bytes([3]) + b[113:], "device 3"),
    (lambda b: b[:88] + struct.pack("<Q", 5) + b[96:], "current_offset"),
    (lambda b: b[:96] + struct.pack("<Q", 1 << 40) + b[104:], "past the end"),
    (lambda b: b[:96] + struct.pack("<Q", 100) + b[104:], "does not move forward"),
    (lambda b: b[:96] + struct.pack("<Q", 88 + 24 + 1363 + 100) + b[104:], "truncated package"),
])
def test_refusals(tmp_path, mutate, message):
    good = _good(tmp_path)
    assert good[88:96] == struct.pack("<Q", 88)   # first frame header sits at byte 88
    path = tmp_path / "bad.lvx"
    path.write_bytes(mutate(good))
    with pytest.raises(ValueError, match=message) as e:
        read_lvx(path)
    assert str(path) in str(e.value)


def test_truncated_file_kept_only_on_request(tmp_path):
    good = _good(tmp_path)
    path = tmp_path / "cut.lvx"
    path.write_bytes(good[:-500])
    with pytest.raises(ValueError, match="past the end"):
        read_lvx(path)
    rec = read_lvx(path, allow_truncated=True)
    assert rec.metadata["truncated"] and len(rec) == 3 * 96


# --------------------------------------------------------------------------- LVX2
def build_lvx2(packages, devices=((b"MID360SN", 7, 9),), frame_of=None):
    """packages: list of (lidar_id, data_type, ts, records as list of tuples)."""
    out = bytearray(struct.pack("<16s4BI", b"livox_tech", 2, 0, 0, 0, MAGIC))
    out += struct.pack("<IB", 50, len(devices))
    for sn, lid, dtype in devices:
        out += struct.pack("<16s16sIBBB6f", sn, b"", lid, 8, dtype, 1, 0.5, 0.0, 90.0, 0.0, 0.0, 1.2)
    frame_of = frame_of or [0] * len(packages)
    for k in sorted(set(frame_of)):
        body = bytearray()
        for (lid, d, ts, recs), fk in zip(packages, frame_of):
            if fk != k:
                continue
            fmt = "<iiiBB" if d == 1 else "<hhhBB"
            pts = b"".join(struct.pack(fmt, *r) for r in recs)
            body += struct.pack("<BIBBQHBIB4s", 0, lid, 8, 0, ts, 1, d, len(pts), 0, b"\0" * 4) + pts
        cur = len(out)
        out += struct.pack("<QQQ", cur, cur + 24 + len(body), k) + body
    return bytes(out)


def test_lvx2_types_to_mm_cm_and_ns(tmp_path):
    rng = np.random.default_rng(11)
    r1 = [tuple(int(v) for v in rng.integers(-100_000, 100_000, 3)) + (5, 1) for _ in range(96)]
    r2 = [tuple(int(v) for v in rng.integers(-30_000, 30_000, 3)) + (9, 2) for _ in range(96)]
    r3 = r1[:40]
    pk = [(7, 1, 2_000_000_000, r1), (7, 2, 2_000_480_000, r2), (7, 1, 2_000_960_000, r3)]
    path = tmp_path / "a.lvx2"
    path.write_bytes(build_lvx2(pk, frame_of=[0, 0, 1]))
    rec = read_lvx2(path)
    assert len(rec) == 232
    np.testing.assert_allclose(rec.points[:96], np.array([r[:3] for r in r1]) * 0.001, atol=1e-12)
    np.testing.assert_allclose(rec.points[96:192], np.array([r[:3] for r in r2]) * 0.01, atol=1e-12)
    assert rec.time_ns[:96].tolist() == [2_000_000_000 + 5000 * i for i in range(96)]
    assert rec.time_ns[192:].tolist() == [2_000_960_000 + 5000 * i for i in range(40)]
    assert rec.tag.tolist() == [1] * 96 + [2] * 96 + [1] * 40
    assert rec.device["type"] == "mid-360" and rec.device["extrinsics"]["yaw"] == 90.0
    # Uniform frames take the vectorised path; the result is the same.
    uni = tmp_path / "u.lvx2"
    uni.write_bytes(build_lvx2([(7, 1, 10 + 480_000 * i, r1) for i in range(5)]))
    u = read_lvx2(uni, point_interval_ns=1000)
    assert len(u) == 480 and u.time_ns[95] == 10 + 95_000 and u.time_ns[96] == 480_010
    parts = list(iter_lvx2(path, chunk_frames=1))
    assert [len(p) for p in parts] == [192, 40]
    np.testing.assert_array_equal(np.concatenate([p.time_ns for p in parts]), rec.time_ns)
    w = read_lvx2(path, time_window=(0.0005, 0.001))
    np.testing.assert_array_equal(w.points, rec.points[(rec.times >= 0.0005) & (rec.times < 0.001)])
    assert len(read_lvx2(path, max_points=100)) == 100


@pytest.mark.parametrize("mutate, message", [
    (lambda b: b[:20] + b"\1\2\3\4" + b[24:], "magic"),
    (lambda b: b[:-10], "past the end"),
    (lambda b: b[:92 + 24 + 17] + bytes([5]) + b[92 + 24 + 18:], "unknown point data type 5"),
    (lambda b: b[:92 + 24 + 18] + struct.pack("<I", 13) + b[92 + 24 + 22:], "length 13|past its frame"),
    (lambda b: b[:92 + 24 + 1] + struct.pack("<I", 99) + b[92 + 24 + 5:], "lidar 99"),
    (lambda b: b[:92 + 24 + 18] + struct.pack("<I", 10**9) + b[92 + 24 + 22:], "past its frame"),
])
def test_lvx2_refusals(tmp_path, mutate, message):
    r1 = [(1, 2, 3, 4, 5)] * 10
    good = build_lvx2([(7, 1, 5, r1), (7, 1, 6, r1)])
    assert good[92:100] == struct.pack("<Q", 92)
    path = tmp_path / "bad.lvx2"
    path.write_bytes(mutate(good))
    with pytest.raises(ValueError, match=message):
        read_lvx2(path)


def test_a_long_tele15_file_agrees_with_the_projects_lvx_module(tmp_path):
    """6 s of Tele-15 packages (1.44 M points) from the project's LVX writer, read by both readers."""
    from sprintblur.io import lvx as project_lvx
    from sprintblur.io.read import read

    rng = np.random.default_rng(2)
    p = 2_500 * 6                       # more packages than one decoding block
    ts = 5_000_000_000 + np.arange(p, dtype=np.int64) * 400_000
    pts = rng.integers(-100_000, 100_000, (p * 96, 3)).astype(np.int32)
    refl, tag = rng.integers(0, 256, p * 96).astype(np.uint8), rng.integers(0, 4, p * 96).astype(np.uint8)
    path = tmp_path / "long.lvx"
    project_lvx.write_lvx(path, pts, refl, tag, ts)
    mine = read(path)
    assert mine.metadata["detected"] == "lvx"
    theirs = project_lvx.read_lvx(path)
    np.testing.assert_array_equal(mine.points, theirs.points)
    np.testing.assert_array_equal(mine.time_ns, theirs.point_time_ns)
    np.testing.assert_array_equal(mine.points, pts * 0.001)
    assert mine.time_ns[96 * 7 + 5] == ts[7] + 5 * 4167
    frames = mine.frames(0.05)
    assert len(frames) == 120 and frames[0].source_indices[0] == 0 and len(frames[5]) == 12_000


def test_read_dispatches_lvx2(tmp_path):
    from sprintblur.io.read import read

    path = tmp_path / "x.bin"
    path.write_bytes(build_lvx2([(7, 2, 5, [(1, 2, 3, 4, 5)])]))
    r = read(path)
    assert r.metadata["detected"] == "lvx2" and r.points.tolist() == [[0.01, 0.02, 0.03]]


def test_v0_refusals(tmp_path):
    recs = [(1.0, 2.0, 3.0, 4)] * 100
    good = build_lvx([[(0, 0, 0, _u64(1), recs), (0, 0, 0, _u64(2), recs)]], v0=True)
    frame_at = 24 + 1 + 58
    assert good[frame_at:frame_at + 8] == struct.pack("<Q", frame_at)
    path = tmp_path / "v0.lvx"
    path.write_bytes(good[:frame_at + 24] + struct.pack("<Q", 5) + good[frame_at + 32:])
    with pytest.raises(ValueError, match="announces 5 packages but holds 2"):
        read_lvx(path)
    path.write_bytes(good[:frame_at + 20])
    with pytest.raises(ValueError, match="truncated frame header"):
        read_lvx(path)
    path.write_bytes(good[:24] + bytes([3]) + good[25:])   # three devices announced, bytes for one
    with pytest.raises(ValueError, match="current_offset|device"):
        read_lvx(path)
