"""LVX v1.1: files written by the simulator parse by the specification, and the reader
refuses malformed input. The parser here is written from the specification with
``struct`` alone, independent of sprintblur.io."""
import os
import struct

import numpy as np
import pytest

from sprintblur.io import DeviceInfo, read_lvx, write_lvx
from sprintblur.sim import simulate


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


def test_reader_roundtrip(small_recording):
    rec, path = small_recording
    lf = read_lvx(path)
    assert lf.version == (1, 1, 0, 0) and lf.frame_duration_ms == 50 and lf.n_frames == 3
    assert lf.devices[0].device_type == 2
    valid = lf.valid()
    assert np.array_equal(np.flatnonzero(valid), rec.stream_index)
    assert np.array_equal(lf.points[valid], rec.points)
    assert np.all(np.diff(lf.point_time_ns) == 4167)  # one uniform stream across packages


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
    lf = read_lvx(path)
    assert np.allclose(lf.points, pts * 1e-3)
    assert np.array_equal(lf.point_time_ns[:3], 1_000_000 + np.array([0, 4167, 8334]))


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
        read_lvx(bad)


def test_reader_refuses_package_overrunning_frame(tmp_path):
    # Shrink the first frame's next_offset by one byte: its last package no longer fits.
    def mutate(b):
        cur, nxt, idx = struct.unpack_from("<QQQ", b, 88)
        b[96:104] = struct.pack("<Q", nxt - 1)
        return b
    bad = _corrupt(tmp_path, mutate)
    with pytest.raises(ValueError, match="run past the frame end|truncated package"):
        read_lvx(bad)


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
    lf = read_lvx(path)
    assert len(lf.points) == 200 and lf.imu is not None and len(lf.imu) == 1
    assert np.allclose(lf.points[0], [1.0, -2.0, 0.3]) and np.allclose(lf.points[99], [1.099, -2.0, 0.3])
    assert np.allclose(lf.points[100:], [10.0, 0.0, 0.0], atol=1e-9)
    # Mid-40 (device type 1): 10,000 ns between points.
    assert lf.point_time_ns[1] - lf.point_time_ns[0] == 10_000
    import datetime as dt
    epoch = int(dt.datetime(2021, 3, 4, 5, tzinfo=dt.timezone.utc).timestamp()) * 10 ** 9 + 1_500_000
    assert lf.point_time_ns[100] == epoch
    assert lf.imu["gyro_z"][0] == pytest.approx(0.3)
    bad = _hand_built(tmp_path, [(0, 7, ts, type0)])
    with pytest.raises(ValueError, match="timestamp type"):
        read_lvx(bad)
