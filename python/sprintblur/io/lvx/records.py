"""The byte layouts of Livox LVX files, stated once for the reader, the writer and LVX2.

All little-endian and packed. LVX v1.1 (what Livox Viewer records):

* public header, 24 bytes: signature "livox_tech" padded with zeros to 16, version {1,1,0,0},
  u32 magic 0xAC0EA767;
* private header, 5 bytes: u32 frame duration in ms, u8 device count;
* device info, 59 bytes each: lidar and hub serial (16 bytes each), device index, device type,
  extrinsic_enable, roll, pitch, yaw (degrees), x, y, z (metres) as f32;
* frames: a 24-byte header (u64 current_offset, u64 next_offset, u64 frame_index; absolute file
  positions) followed by packages up to next_offset;
* a package: a 19-byte header (device index, version, slot, lidar id, reserved, u32 status,
  timestamp type, data type, 8 timestamp bytes) and the records of its data type
  (``livox_points.record_layout``). Record i of a package was measured at
  ``timestamp + i * spacing`` (4,167 ns Tele-15 / Horizon / Avia, 10,000 ns Mid-40 / Mid-70).

The older v0 layout (version {1,0,...}) has only the u8 device count as private header, device
info without extrinsic_enable (58 bytes), a 32-byte frame header (a u64 package count added) and
f32 coordinates in metres.

LVX2 v2.0 (Livox Viewer 2: Mid-360, HAP) shares the public header (version {2,0,0,0}), the private
header and the frame header; its device info is 63 bytes and a package is a 27-byte header
(version, u32 lidar_id, lidar_type, timestamp_type, u64 timestamp ns, u16 udp_counter, data_type,
u32 length of the points in bytes, frame_counter, 4 reserved) and ``length`` bytes of points.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .. import livox_points as lp

SIGNATURE = b"livox_tech"
MAGIC = 0xAC0EA767
PUBLIC_HEADER = struct.Struct("<16s4BI")          # 24 bytes, every version
PRIVATE_HEADER = struct.Struct("<IB")             # 5 bytes, v1.1 and LVX2 (v0: the u8 count alone)
DEVICE_INFO = struct.Struct("<16s16sBBB6f")       # 59 bytes, v1.1
DEVICE_INFO_V0 = struct.Struct("<16s16sBB6f")     # 58 bytes, no extrinsic_enable
FRAME_HEADER = struct.Struct("<QQQ")              # 24 bytes, v1.1 and LVX2
FRAME_HEADER_V0 = struct.Struct("<QQQQ")          # 32 bytes, a package count added
PACKAGE_HEADER = lp.PACKAGE_HEADER                 # 19 bytes, lp.PACKAGE_HEADER_DTYPE as a struct
assert PACKAGE_HEADER.size == lp.PACKAGE_HEADER_DTYPE.itemsize

MAX_DEVICES = 64          # a hub serves at most 32 lidars; more is a corrupt count

# What the writer produces: Tele-15 data type 2 (Cartesian mm, reflectivity, tag), 96 records a package.
TELE15_RECORD = lp.record_layout(2)[0]
TELE15_PACKAGE_BYTES = PACKAGE_HEADER.size + 96 * TELE15_RECORD.itemsize  # 1,363
TELE15_PACKAGE_DTYPE = np.dtype([("device_index", "u1"), ("version", "u1"), ("slot_id", "u1"), ("lidar_id", "u1"),
                                 ("reserved", "u1"), ("status_code", "<u4"), ("timestamp_type", "u1"),
                                 ("data_type", "u1"), ("timestamp", "<u8"), ("points", TELE15_RECORD, (96,))])
assert TELE15_PACKAGE_DTYPE.itemsize == TELE15_PACKAGE_BYTES


@dataclass
class DeviceInfo:
    """One v1.1 device info record, as the writer stores it."""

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


def header_bytes(device: DeviceInfo, frame_duration_ms: int) -> bytes:
    """Public header, private header and one device info record of a v1.1 file."""
    return (PUBLIC_HEADER.pack(SIGNATURE, 1, 1, 0, 0, MAGIC) + PRIVATE_HEADER.pack(int(frame_duration_ms), 1)
            + device.pack())


# --------------------------------------------------------------------------------------- LVX2
LVX2_DEVICE_INFO = struct.Struct("<16s16sIBBB6f")      # 63 bytes
LVX2_PACKAGE_HEADER_DTYPE = np.dtype([("version", "u1"), ("lidar_id", "<u4"), ("lidar_type", "u1"),
                                      ("timestamp_type", "u1"), ("timestamp", "<u8"), ("udp_counter", "<u2"),
                                      ("data_type", "u1"), ("length", "<u4"), ("frame_counter", "u1"),
                                      ("reserved", "u1", (4,))])
assert LVX2_DEVICE_INFO.size == 63 and LVX2_PACKAGE_HEADER_DTYPE.itemsize == 27
# LVX2 point records by data type: (layout, metres per unit). 1: i32 mm, 2: i16 cm.
LVX2_POINT_DTYPES = {
    1: (np.dtype([("x", "<i4"), ("y", "<i4"), ("z", "<i4"), ("reflectivity", "u1"), ("tag", "u1")]), 0.001),
    2: (np.dtype([("x", "<i2"), ("y", "<i2"), ("z", "<i2"), ("reflectivity", "u1"), ("tag", "u1")]), 0.01),
}
LVX2_DEVICE_TYPES = {9: "mid-360", 10: "hap"}
# From the point rate: Mid-360 200,000 pts/s, HAP 452,000 pts/s.
LVX2_POINT_INTERVAL_NS = {9: 5_000, 10: 2_212}
LVX2_MAX_PACKAGE_POINTS = 100_000   # a UDP packet holds well under 1,500 bytes of points
