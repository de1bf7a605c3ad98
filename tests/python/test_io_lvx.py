"""LVX v1.1 / v0 / LVX2: reading files built here from the specification with struct.pack, the
simulator's files parsed by the published layout, the writer, and the package reader against the
strict oracle (lvx_oracle) on the same files."""
import math
import os
import struct

import numpy as np
import pytest

from lvx_oracle import read_lvx as strict_read_lvx
from sprintblur.io import DeviceInfo, write_lvx
from sprintblur.io.lvx import index_lvx, iter_lvx, iter_lvx2, read_lvx, read_lvx2
from sprintblur.sim import simulate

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


def test_a_long_tele15_file_agrees_with_the_oracle(tmp_path):
    """6 s of Tele-15 packages (1.44 M points) from the project's LVX writer, read by the reader and the oracle."""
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
    theirs = strict_read_lvx(path)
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


# --------------------------------------------------------------------------- the writer and the simulator's files
def parse_by_spec(path):
    """Minimal LVX v1.1 parser for Tele-15 data type 2, following the published layout."""
    data = open(path, "rb").read()
    sig = data[0:16]
    version = tuple(data[16:20])
    (magic,) = struct.unpack_from("<I", data, 20)
    frame_ms, n_dev = struct.unpack_from("<IB", data, 24)
    pos = 29
    devices = []
    for _ in range(n_dev):
        sn, hub, idx, typ, ext, roll, pitch, yaw, x, y, z = struct.unpack_from("<16s16sBBBffffff", data, pos)
        devices.append(dict(sn=sn, idx=idx, type=typ, ext=ext, pose=(roll, pitch, yaw, x, y, z)))
        pos += 59
    frames = []
    while pos < len(data):
        cur, nxt, fidx = struct.unpack_from("<QQQ", data, pos)
        p = pos + 24
        packages = []
        while p < nxt:
            dev, ver, slot, lid, rsv, status, ts_type, dtype = struct.unpack_from("<BBBBBIBB", data, p)
            (ts,) = struct.unpack_from("<Q", data, p + 11)
            pts = []
            q = p + 19
            for i in range(96):
                xx, yy, zz, refl, tag = struct.unpack_from("<iiiBB", data, q + 14 * i)
                pts.append((xx, yy, zz, refl, tag))
            packages.append(dict(dev=dev, ver=ver, ts_type=ts_type, dtype=dtype, ts=ts, pts=pts, start=p))
            p += 19 + 96 * 14
        frames.append(dict(cur=cur, nxt=nxt, idx=fidx, pos=pos, end=p, packages=packages))
        pos = nxt
    return dict(sig=sig, version=version, magic=magic, frame_ms=frame_ms, devices=devices, frames=frames,
                size=len(data))


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    rec = simulate(n_frames=3, seed=1)
    d = tmp_path_factory.mktemp("rec")
    rec.save(d)
    return rec, d / "recording.lvx"


def test_simulated_lvx_parses_by_spec(small_recording):
    rec, path = small_recording
    f = parse_by_spec(path)
    assert f["sig"] == b"livox_tech" + b"\0" * 6
    assert f["version"] == (1, 1, 0, 0)
    assert f["magic"] == 0xAC0EA767
    assert f["frame_ms"] == 50
    assert len(f["devices"]) == 1
    dev = f["devices"][0]
    assert dev["type"] == 2 and dev["idx"] == 0 and dev["ext"] == 0
    s = rec.config.sensor
    assert np.allclose(dev["pose"], (s.roll, s.pitch, s.yaw, s.x, s.y, s.z))
    # Frames: consecutive, offsets absolute and chained, the last ends the file.
    assert [fr["idx"] for fr in f["frames"]] == list(range(len(f["frames"])))
    assert len(f["frames"]) == 3
    for a, b in zip(f["frames"], f["frames"][1:]):
        assert a["nxt"] == b["cur"] == b["pos"]
    assert f["frames"][0]["cur"] == 24 + 5 + 59
    assert f["frames"][-1]["nxt"] == f["size"]
    for fr in f["frames"]:
        assert fr["end"] == fr["nxt"]  # packages fill the frame exactly
    pk = [p for fr in f["frames"] for p in fr["packages"]]
    assert all(p["dev"] == 0 and p["ver"] == 5 and p["dtype"] == 2 and p["ts_type"] == 0 for p in pk)
    assert len(pk) == rec.n_packages
    # Package timestamps: 96 points * 4,167 ns apart; each frame holds the packages whose
    # timestamps fall into its 50 ms.
    ts = np.array([p["ts"] for p in pk], dtype=np.int64)
    assert np.all(np.diff(ts) == 96 * 4167)
    for fr in f["frames"]:
        k = (np.array([p["ts"] for p in fr["packages"]]) - ts[0]) // 50_000_000
        assert np.all(k == fr["idx"])
    assert sum(len(fr["packages"]) for fr in f["frames"]) == (3 * 50_000_000) // (96 * 4167)
    # Points: the returns are exactly the recording's points (mm), the rest are (0, 0, 0).
    xyz = np.array([pt[:3] for p in pk for pt in p["pts"]], dtype=np.int64)
    assert len(xyz) == 96 * len(pk)
    nz = np.flatnonzero(np.any(xyz != 0, axis=1))
    assert np.array_equal(nz, rec.stream_index)
    assert np.array_equal(xyz[nz], np.round(rec.points * 1000).astype(np.int64))
    refl = np.array([pt[3] for p in pk for pt in p["pts"]])
    assert np.array_equal(refl[nz], rec.reflectivity)
    # Per-point time by the 4,167 ns rule matches the recording's times.
    t_pt = (ts[:, None] + 4167 * np.arange(96)[None, :]).ravel()
    assert np.allclose((t_pt[nz] - ts[0]) * 1e-9, rec.times, atol=1e-12)


def _same_as_oracle(got, lf):
    """The package reader's recording holds the oracle's points, times and bytes exactly."""
    np.testing.assert_array_equal(got.points, lf.points)
    np.testing.assert_array_equal(got.time_ns, lf.point_time_ns)
    np.testing.assert_array_equal(got.reflectivity, lf.reflectivity)
    np.testing.assert_array_equal(got.tag, lf.tag)
    assert got.metadata["n_packages"] == len(lf.package_timestamp_ns)


def test_reader_roundtrip(small_recording):
    rec, path = small_recording
    lf = strict_read_lvx(path)
    assert lf.version == (1, 1, 0, 0) and lf.frame_duration_ms == 50 and lf.n_frames == 3
    assert lf.devices[0].device_type == 2
    valid = lf.valid()
    assert np.array_equal(np.flatnonzero(valid), rec.stream_index)
    assert np.array_equal(lf.points[valid], rec.points)
    assert np.all(np.diff(lf.point_time_ns) == 4167)  # one uniform stream across packages
    got = read_lvx(path)
    assert got.metadata["version"] == "1.1.0.0" and got.metadata["frame_duration_ms"] == 50
    assert len(got.metadata["lvx_frames"]) == 3 and got.device["type_code"] == 2
    valid = np.any(got.points != 0.0, axis=1)
    assert np.array_equal(np.flatnonzero(valid), rec.stream_index)
    assert np.array_equal(got.points[valid], rec.points)
    assert np.all(np.diff(got.time_ns) == 4167)
    _same_as_oracle(got, lf)


def _tiny_file(tmp_path, n_packages=3):
    rng = np.random.default_rng(0)
    pts = rng.integers(-20000, 20000, size=(96 * n_packages, 3))
    refl = rng.integers(0, 150, size=96 * n_packages)
    tag = np.zeros(96 * n_packages, dtype=np.uint8)
    ts = 1_000_000 + np.arange(n_packages) * 96 * 4167
    path = tmp_path / "tiny.lvx"
    write_lvx(path, pts, refl, tag, ts)
    return path, pts


def test_writer_never_overwrites(tmp_path):
    path, _ = _tiny_file(tmp_path)
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        write_lvx(path, np.zeros((96, 3), int), np.zeros(96, int), np.zeros(96, int), [0])
    assert path.read_bytes() == before
    write_lvx(path, np.zeros((96, 3), int), np.zeros(96, int), np.zeros(96, int), [0], overwrite=True)
    assert len(path.read_bytes()) == 24 + 5 + 59 + 24 + 1363
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".tmp-")]


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        write_lvx(tmp_path / "a.lvx", np.zeros((95, 3), int), np.zeros(95, int), np.zeros(95, int), [0])
    with pytest.raises(ValueError, match="integer"):
        write_lvx(tmp_path / "a.lvx", np.zeros((96, 3)), np.zeros(96, int), np.zeros(96, int), [0])
    with pytest.raises(ValueError, match="non-decreasing"):
        write_lvx(tmp_path / "a.lvx", np.zeros((192, 3), int), np.zeros(192, int), np.zeros(192, int), [5, 1])
    with pytest.raises(ValueError, match="Tele-15"):
        write_lvx(tmp_path / "a.lvx", np.zeros((96, 3), int), np.zeros(96, int), np.zeros(96, int), [0],
                  device=DeviceInfo(device_type=1))
    assert not (tmp_path / "a.lvx").exists()


def test_reader_decodes_tiny_file(tmp_path):
    path, pts = _tiny_file(tmp_path)
    lf = strict_read_lvx(path)
    assert np.allclose(lf.points, pts * 1e-3)
    assert np.array_equal(lf.point_time_ns[:3], 1_000_000 + np.array([0, 4167, 8334]))
    got = read_lvx(path)
    assert np.allclose(got.points, pts * 1e-3)
    _same_as_oracle(got, lf)


def _corrupt(tmp_path, mutate, name="bad.lvx"):
    path, _ = _tiny_file(tmp_path)
    b = bytearray(path.read_bytes())
    b = mutate(b)
    bad = tmp_path / name
    bad.write_bytes(bytes(b))
    return bad


@pytest.mark.parametrize("mutate, message", [
    (lambda b: b[:10], "truncated"),
    (lambda b: b"livox_tecX" + b[10:], "signature"),
    (lambda b: b[:20] + struct.pack("<I", 0x12345678) + b[24:], "magic"),
    (lambda b: b[:17] + b"\x00" + b[18:], "version"),
    (lambda b: b[:-100], "past the end"),
    (lambda b: b[:88] + struct.pack("<Q", 12345) + b[96:], "current_offset"),
    (lambda b: b[:96] + struct.pack("<Q", 10 ** 9) + b[104:], "past the end"),
    (lambda b: b[:112 + 10] + b"\x09" + b[112 + 11:], "unknown data type"),
    (lambda b: b[:112] + b"\x05" + b[113:], "device index"),
    (lambda b: b[:24] + struct.pack("<IB", 50, 3) + b[29:], "truncated device info|device index|frame"),
])
def test_reader_refuses_malformed(tmp_path, mutate, message):
    bad = _corrupt(tmp_path, mutate)
    with pytest.raises(ValueError, match=message):
        strict_read_lvx(bad)
    # The package reader refuses the same files, in its own words, naming the file.
    with pytest.raises(ValueError) as e:
        read_lvx(bad)
    assert str(bad) in str(e.value)


def test_reader_refuses_package_overrunning_frame(tmp_path):
    # Shrink the first frame's next_offset by one byte: its last package no longer fits.
    def mutate(b):
        cur, nxt, idx = struct.unpack_from("<QQQ", b, 88)
        b[96:104] = struct.pack("<Q", nxt - 1)
        return b
    bad = _corrupt(tmp_path, mutate)
    for reader in (strict_read_lvx, read_lvx):
        with pytest.raises(ValueError, match="run past the frame end|truncated package"):
            reader(bad)


def _hand_built(tmp_path, packages, device_type=1):
    """An LVX v1.1 file assembled with struct from (data_type, ts_type, ts_bytes, point bytes)."""
    head = struct.pack("<16s4BI", b"livox_tech", 1, 1, 0, 0, 0xAC0EA767) + struct.pack("<IB", 50, 1)
    head += struct.pack("<16s16sBBB6f", b"SN", b"", 0, device_type, 0, 0, 0, 0, 0, 0, 0)
    body = b"".join(struct.pack("<BBBBBIBB", 0, 5, 1, 1, 0, 0, tst, dt) + tsb + pts for dt, tst, tsb, pts in packages)
    start = len(head)
    data = head + struct.pack("<QQQ", start, start + 24 + len(body), 0) + body
    path = tmp_path / "hand.lvx"
    path.write_bytes(data)
    return path


def test_reader_other_data_types_and_timestamps(tmp_path):
    ts = struct.pack("<Q", 5_000_000)
    type0 = b"".join(struct.pack("<iiiB", 1000 + i, -2000, 300, 7) for i in range(100))
    # Spherical: depth 10 m, zenith 90 deg, azimuth 0 -> (10, 0, 0).
    type1 = b"".join(struct.pack("<IHHB", 10_000, 9000, 0, 9) for _ in range(100))
    imu = struct.pack("<6f", 0.1, 0.2, 0.3, 0.0, 0.0, 1.0)
    # PPS + GPS: UTC 2021-03-04 05:00 plus 1,500 us into the hour.
    utc = bytes([21, 3, 4, 5]) + struct.pack("<I", 1500)
    path = _hand_built(tmp_path, [(0, 0, ts, type0), (1, 3, utc, type1), (6, 0, ts, imu)])
    lf = strict_read_lvx(path)
    assert len(lf.points) == 200 and lf.imu is not None and len(lf.imu) == 1
    assert np.allclose(lf.points[0], [1.0, -2.0, 0.3]) and np.allclose(lf.points[99], [1.099, -2.0, 0.3])
    assert np.allclose(lf.points[100:], [10.0, 0.0, 0.0], atol=1e-9)
    # Mid-40 (device type 1): 10,000 ns between points.
    assert lf.point_time_ns[1] - lf.point_time_ns[0] == 10_000
    import datetime as dt
    epoch = int(dt.datetime(2021, 3, 4, 5, tzinfo=dt.timezone.utc).timestamp()) * 10 ** 9 + 1_500_000
    assert lf.point_time_ns[100] == epoch
    assert lf.imu["gyro_z"][0] == pytest.approx(0.3)
    got = read_lvx(path)
    _same_as_oracle(got, lf)
    np.testing.assert_array_equal(got.metadata["imu"], lf.imu)
    bad = _hand_built(tmp_path, [(0, 7, ts, type0)])
    for reader in (strict_read_lvx, read_lvx):
        with pytest.raises(ValueError, match="timestamp type"):
            reader(bad)


def _rss_file_kb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssFile:"))


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads /proc (Linux)")
def test_reading_a_long_file_in_chunks_does_not_hold_the_file_in_memory(tmp_path):
    """The memory map's pages are let go as the chunks are decoded: a long file read piece by
    piece costs a chunk, not the file (its touched pages would count as this process's)."""
    from sprintblur.io import lvx as project_lvx
    from sprintblur.io.read import iter_chunks, read

    rng = np.random.default_rng(5)
    p = 2_500 * 20                       # 20 s of Tele-15 packages, about 70 MB
    ts = 1_000_000_000 + np.arange(p, dtype=np.int64) * 400_000
    pts = rng.integers(-100_000, 100_000, (p * 96, 3)).astype(np.int32)
    path = tmp_path / "long.lvx"
    project_lvx.write_lvx(path, pts, np.zeros(p * 96, np.uint8), np.zeros(p * 96, np.uint8), ts)
    del pts
    size_kb = os.path.getsize(path) // 1024
    base = _rss_file_kb()
    peak, n, first = 0, 0, None
    for chunk in iter_chunks(path, chunk_points=500_000):
        peak = max(peak, _rss_file_kb() - base)
        n += len(chunk)
        first = chunk if first is None else first
    assert n == p * 96
    assert peak < size_kb / 4, (peak, size_kb)
    # What was let go reads again the same.
    whole = read(path)
    np.testing.assert_array_equal(whole.points[:len(first)], first.points)
