"""Livox LVX v1.1 files (what Livox Viewer records): a strict reader and a writer.

Layout (little-endian, packed): public header (24 bytes: signature "livox_tech" padded to 16,
version {1,1,0,0}, magic 0xAC0EA767), private header (5 bytes: u32 frame duration in ms,
u8 device count), device info (59 bytes each), then frames: a 24-byte frame header
(u64 current_offset, u64 next_offset, u64 frame_index; absolute file positions) followed
by packages up to next_offset. A package is a 19-byte header (device index, version,
slot, lidar id, reserved, u32 status, timestamp type, data type, 8 timestamp bytes) and
the points of its data type. Point i of a package was measured at
``timestamp + i * spacing`` (4,167 ns for Tele-15 / Horizon / Avia, 10,000 ns for
Mid-40 / Mid-70).

The writer produces Tele-15 data type 2 (Cartesian mm, reflectivity, tag; 96 points a
package). The reader decodes every point data type of the specification (0-8; IMU
packages are kept apart) and refuses anything malformed with a ValueError that says what
and where.
"""
from __future__ import annotations

import os
import struct
import tempfile
from dataclasses import dataclass, field

import numpy as np

from . import livox_points as lp

SIGNATURE = b"livox_tech"
MAGIC = 0xAC0EA767
PUBLIC_HEADER = struct.Struct("<16s4BI")        # 24 bytes
PRIVATE_HEADER = struct.Struct("<IB")           # 5 bytes
DEVICE_INFO = struct.Struct("<16s16sBBB6f")     # 59 bytes
FRAME_HEADER = struct.Struct("<QQQ")            # 24 bytes
PACKAGE_HEADER = struct.Struct("<BBBBBIBB8s")   # 19 bytes

# Point layouts, per-point intervals and the decoding of every data type live in
# livox_points, shared with the streaming reader.
TELE15_RECORD = lp.record_layout(2)[0]
TELE15_PACKAGE_BYTES = PACKAGE_HEADER.size + 96 * TELE15_RECORD.itemsize  # 1,363


@dataclass
class DeviceInfo:
    lidar_sn: str = "0TFDH5R00600001"
    hub_sn: str = ""
    device_index: int = 0
    device_type: int = 2
    extrinsic_enable: int = 0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def pack(self) -> bytes:
        for name in ("lidar_sn", "hub_sn"):
            b = getattr(self, name).encode("ascii")
            if len(b) > 16:
                raise ValueError(f"DeviceInfo.{name} longer than 16 bytes")
        return DEVICE_INFO.pack(self.lidar_sn.encode("ascii"), self.hub_sn.encode("ascii"),
                                self.device_index, self.device_type, self.extrinsic_enable,
                                self.roll, self.pitch, self.yaw, self.x, self.y, self.z)


@dataclass
class LvxFile:
    """A parsed LVX v1.1 file. Point arrays cover all point packages in file order;
    dual/triple returns are flattened (one row per return, sharing the time)."""

    path: str
    version: tuple
    frame_duration_ms: int
    devices: list
    frame_index: np.ndarray            # (F,)
    frame_offsets: np.ndarray          # (F, 2) current and next offset
    frame_packages: np.ndarray         # (F,) packages per frame
    package_header: np.ndarray         # structured (P,): device_index, version, slot_id, ...
    package_timestamp_ns: np.ndarray   # (P,) int64 (UTC ns since the epoch for type 3)
    points: np.ndarray                 # (N, 3) float64 metres, sensor frame
    reflectivity: np.ndarray           # (N,) uint8
    tag: np.ndarray                    # (N,) uint8 (0 where the type has none)
    point_time_ns: np.ndarray          # (N,) int64
    point_package: np.ndarray          # (N,) int64 index into packages
    point_frame: np.ndarray            # (N,) int64 index into frames
    imu: np.ndarray = field(default=None)  # structured IMU samples with a 'time_ns' field

    @property
    def n_frames(self):
        return len(self.frame_index)

    def times_s(self, origin_ns=None):
        """Per-point time in seconds from ``origin_ns`` (default: the first package)."""
        o = self.package_timestamp_ns[0] if origin_ns is None else origin_ns
        return (self.point_time_ns - o) * 1e-9

    def valid(self):
        """Mask of real returns (Livox writes (0, 0, 0) where a beam got no return)."""
        return np.any(self.points != 0.0, axis=1)


# ---------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------
def _chmod_default(path):
    """Give a temporary file the permissions a plain open() would have (mkstemp uses 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def write_lvx(path, points_mm, reflectivity, tag, package_timestamp_ns, *, device: DeviceInfo | None = None,
              frame_duration_ms: int = 50, timestamp_type: int = 0, overwrite: bool = False):
    """Write a Tele-15 (data type 2) LVX v1.1 file atomically.

    points_mm: (P * 96, 3) integer millimetres in the sensor frame, (0, 0, 0) for no return;
    reflectivity, tag: (P * 96,) bytes; package_timestamp_ns: (P,) increasing.
    Packages go into frames by their timestamp: frame k holds the packages with
    ``timestamp - timestamp[0]`` in ``[k, k + 1) * frame_duration``.
    """
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    pts = np.asarray(points_mm)
    ts = np.asarray(package_timestamp_ns, dtype=np.int64)
    if ts.ndim != 1 or len(ts) == 0:
        raise ValueError("package_timestamp_ns must be a non-empty 1-D array")
    n = len(ts) * 96
    if pts.shape != (n, 3):
        raise ValueError(f"points_mm must have shape ({n}, 3) for {len(ts)} packages of 96 points, got {pts.shape}")
    if not np.issubdtype(pts.dtype, np.integer):
        raise ValueError("points_mm must be integer millimetres")
    if np.abs(pts).max(initial=0) > np.iinfo(np.int32).max:
        raise ValueError("points_mm out of int32 range")
    refl = np.asarray(reflectivity)
    tg = np.asarray(tag)
    if refl.shape != (n,) or tg.shape != (n,):
        raise ValueError(f"reflectivity and tag must have shape ({n},)")
    if refl.min(initial=0) < 0 or refl.max(initial=0) > 255 or tg.min(initial=0) < 0 or tg.max(initial=0) > 255:
        raise ValueError("reflectivity and tag must be bytes (0..255)")
    if np.any(np.diff(ts) < 0) or ts[0] < 0:
        raise ValueError("package timestamps must be non-negative and non-decreasing")
    if not (0 < int(frame_duration_ms) < 2 ** 32):
        raise ValueError("frame_duration_ms must be a positive u32")
    if timestamp_type not in (0, 1, 4):
        raise ValueError("the writer stores nanosecond timestamps (timestamp types 0, 1 or 4)")
    device = device if device is not None else DeviceInfo()
    if device.device_type != 2:
        raise ValueError("the writer writes Tele-15 data (device_type 2)")

    head = PUBLIC_HEADER.pack(SIGNATURE, 1, 1, 0, 0, MAGIC) + PRIVATE_HEADER.pack(int(frame_duration_ms), 1) + device.pack()

    pkg_dtype = np.dtype([("device_index", "u1"), ("version", "u1"), ("slot_id", "u1"), ("lidar_id", "u1"),
                          ("reserved", "u1"), ("status_code", "<u4"), ("timestamp_type", "u1"),
                          ("data_type", "u1"), ("timestamp", "<u8"), ("points", TELE15_RECORD, (96,))])
    assert pkg_dtype.itemsize == TELE15_PACKAGE_BYTES
    pk = np.zeros(len(ts), dtype=pkg_dtype)
    pk["device_index"] = device.device_index
    pk["version"] = 5
    pk["slot_id"] = 1
    pk["lidar_id"] = 1
    pk["timestamp_type"] = timestamp_type
    pk["data_type"] = 2
    pk["timestamp"] = ts.astype(np.uint64)
    p = pk["points"]
    p["x"] = pts[:, 0].reshape(-1, 96)
    p["y"] = pts[:, 1].reshape(-1, 96)
    p["z"] = pts[:, 2].reshape(-1, 96)
    p["reflectivity"] = refl.reshape(-1, 96)
    p["tag"] = tg.reshape(-1, 96)
    raw = pk.tobytes()

    frame_ns = int(frame_duration_ms) * 1_000_000
    fidx = (ts - ts[0]) // frame_ns
    starts = np.flatnonzero(np.r_[True, fidx[1:] != fidx[:-1]])
    ends = np.r_[starts[1:], len(ts)]

    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".lvx", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(head)
            offset = len(head)
            for k, (a, b) in enumerate(zip(starts, ends)):
                body = raw[a * TELE15_PACKAGE_BYTES:b * TELE15_PACKAGE_BYTES]
                nxt = offset + FRAME_HEADER.size + len(body)
                f.write(FRAME_HEADER.pack(offset, nxt, k))
                f.write(body)
                offset = nxt
            f.flush()
            os.fsync(f.fileno())
        _chmod_default(tmp)
        if os.path.exists(path) and not overwrite:
            raise FileExistsError(f"{path} appeared while writing; not replaced")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ---------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------
def read_lvx(path) -> LvxFile:
    """Parse an LVX v1.1 file strictly (ValueError on anything malformed)."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    size = len(data)
    if size < PUBLIC_HEADER.size:
        raise ValueError(f"{path}: truncated: {size} bytes, shorter than the 24-byte public header")
    sig, v0, v1, v2, v3, magic = PUBLIC_HEADER.unpack_from(data, 0)
    if sig.rstrip(b"\0") != SIGNATURE:
        raise ValueError(f"{path}: bad signature {sig!r}: not an LVX file")
    if magic != MAGIC:
        raise ValueError(f"{path}: bad magic 0x{magic:08X} (expected 0x{MAGIC:08X})")
    if (v0, v1) != (1, 1):
        raise ValueError(f"{path}: LVX version {v0}.{v1}.{v2}.{v3} is not supported (only v1.1)")
    pos = PUBLIC_HEADER.size
    if size < pos + PRIVATE_HEADER.size:
        raise ValueError(f"{path}: truncated private header")
    frame_ms, n_dev = PRIVATE_HEADER.unpack_from(data, pos)
    pos += PRIVATE_HEADER.size
    if size < pos + n_dev * DEVICE_INFO.size:
        raise ValueError(f"{path}: truncated device info ({n_dev} devices announced)")
    devices = []
    for i in range(n_dev):
        sn, hub, idx, typ, ext, *vals = DEVICE_INFO.unpack_from(data, pos)
        pos += DEVICE_INFO.size
        devices.append(DeviceInfo(sn.rstrip(b"\0").decode("ascii", "replace"), hub.rstrip(b"\0").decode("ascii", "replace"),
                                  idx, typ, ext, *vals))
    dev_type = {d.device_index: d.device_type for d in devices}

    frames, frame_pk = [], []
    pkg_rows = []
    blocks = {}      # data type -> list of (package row, bytes)
    while pos < size:
        if size - pos < FRAME_HEADER.size:
            raise ValueError(f"{path}: truncated frame header at byte {pos}")
        cur, nxt, fidx = FRAME_HEADER.unpack_from(data, pos)
        if cur != pos:
            raise ValueError(f"{path}: frame {len(frames)} at byte {pos} says current_offset {cur}")
        if nxt > size:
            raise ValueError(f"{path}: frame {len(frames)} next_offset {nxt} is past the end of the file ({size} bytes)")
        if nxt < pos + FRAME_HEADER.size:
            raise ValueError(f"{path}: frame {len(frames)} next_offset {nxt} precedes its own header end")
        frames.append((fidx, cur, nxt))
        p = pos + FRAME_HEADER.size
        n_pk = 0
        while p < nxt:
            if nxt - p < PACKAGE_HEADER.size:
                raise ValueError(f"{path}: truncated package header at byte {p} (frame {len(frames) - 1})")
            di, ver, slot, lid, rsv, status, tst, dt, tsraw = PACKAGE_HEADER.unpack_from(data, p)
            where = f"{path}: package at byte {p}"
            if dt not in lp.RECORD_LAYOUTS[1]:
                raise ValueError(f"{where}: unknown data type {dt}")
            if di not in dev_type:
                raise ValueError(f"{where}: device index {di} not among the {n_dev} devices")
            pdt, npts = lp.record_layout(dt)
            end = p + PACKAGE_HEADER.size + pdt.itemsize * npts
            if end > nxt:
                raise ValueError(f"{where}: {pdt.itemsize * npts} bytes of type-{dt} points run past the frame end {nxt}")
            try:
                ts = int(lp.decode_timestamps(np.array([tst]), np.frombuffer(tsraw, np.uint8))[0])
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
            row = len(pkg_rows)
            pkg_rows.append((di, ver, slot, lid, rsv, status, tst, dt, ts, len(frames) - 1))
            blocks.setdefault(dt, []).append((row, data[p + PACKAGE_HEADER.size:end]))
            p = end
            n_pk += 1
        frame_pk.append(n_pk)
        pos = nxt

    hdr_dtype = np.dtype([("device_index", "u1"), ("version", "u1"), ("slot_id", "u1"), ("lidar_id", "u1"),
                          ("reserved", "u1"), ("status_code", "<u4"), ("timestamp_type", "u1"),
                          ("data_type", "u1"), ("timestamp_ns", "<i8"), ("frame", "<i8")])
    hdr = np.array(pkg_rows, dtype=hdr_dtype) if pkg_rows else np.zeros(0, hdr_dtype)

    parts = []
    imu = None
    for dt, items in blocks.items():
        pdt, npts = lp.record_layout(dt)
        rows = np.array([r for r, _ in items], dtype=np.int64)
        arr = np.frombuffer(b"".join(b for _, b in items), dtype=pdt).reshape(len(rows), npts)
        if dt == lp.IMU_DATA_TYPE:
            imu = lp.decode_imu(arr, hdr["timestamp_ns"][rows])
            continue
        dec = lp.decode_records(arr, dt)
        k = lp.RETURNS[dt]
        spacing = np.array([lp.POINT_INTERVAL_NS.get(dev_type[d], 0) for d in hdr["device_index"][rows]],
                           dtype=np.int64)
        try:
            t = lp.point_times_ns(hdr["timestamp_ns"][rows], npts, k, spacing)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        parts.append((np.repeat(rows, npts * k), dec["points"], dec["reflectivity"], dec["tag"], t))
    if parts:
        pkg = np.concatenate([q[0] for q in parts])
        order = np.argsort(pkg, kind="stable")
        pkg = pkg[order]
        pts = np.concatenate([q[1] for q in parts])[order]
        refl = np.concatenate([q[2] for q in parts])[order].astype(np.uint8)
        tag = np.concatenate([q[3] for q in parts])[order].astype(np.uint8)
        t = np.concatenate([q[4] for q in parts])[order].astype(np.int64)
    else:
        pkg = np.zeros(0, np.int64)
        pts = np.zeros((0, 3))
        refl = tag = np.zeros(0, np.uint8)
        t = np.zeros(0, np.int64)
    fr = np.array(frames, dtype=np.int64).reshape(-1, 3)
    return LvxFile(path=path, version=(v0, v1, v2, v3), frame_duration_ms=frame_ms, devices=devices,
                   frame_index=fr[:, 0], frame_offsets=fr[:, 1:], frame_packages=np.array(frame_pk, dtype=np.int64),
                   package_header=hdr, package_timestamp_ns=hdr["timestamp_ns"].astype(np.int64),
                   points=pts, reflectivity=refl, tag=tag, point_time_ns=t, point_package=pkg,
                   point_frame=hdr["frame"][pkg] if len(pkg) else np.zeros(0, np.int64), imu=imu)
