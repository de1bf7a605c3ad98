"""Livox SDK v1 wire protocol: command frames, the general commands, data packets.

Command frame (little-endian, packed)::

    0      u8   sof          0xAA
    1      u8   version      1
    2      u16  length       whole frame, CRC32 included
    4      u8   packet type  0 command, 1 ack, 2 message
    5      u16  sequence
    7      u16  CRC16 of bytes 0-6 (poly 0x1021 reflected, init 0x4C49, no final xor)
    9      u8   command set  (0: general)
    10     u8   command id
    11     ...  payload
    len-4  u32  CRC32 of bytes 0 .. len-5 (poly 0x04C11DB7 reflected, init 0x564F580A, xor out 0xFFFFFFFF)

General commands (set 0): 0 broadcast message (sensor -> UDP 55000: broadcast code char[16],
device type u8, reserved u16), 1 handshake (host IP as 4 bytes in address order, data port, command
port, IMU port: u16 each; ack: return code u8), 3 heartbeat (no payload; ack: return code,
work state, feature, u32 status), 4 start / stop sampling (u8 1 / 0; ack: return code),
6 disconnect.

Data packet (what the sensor sends to the host's data port): 18-byte header (version u8, slot u8,
LiDAR id u8, reserved u8, status code u32, timestamp type u8, data type u8, timestamp 8 bytes)
followed by the records of the data type, the same records as an LVX v1.1 package (whose 19 bytes
of header are a device index followed by these 18).
"""
from __future__ import annotations

import ipaddress
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from ..io import livox_points as lp

BROADCAST_PORT = 55000
SENSOR_COMMAND_PORT = 65000
SOF = 0xAA
PROTOCOL_VERSION = 1
CMD, ACK, MSG = 0, 1, 2
GENERAL = 0
ID_BROADCAST, ID_HANDSHAKE, ID_QUERY, ID_HEARTBEAT, ID_SAMPLING, ID_DISCONNECT = 0, 1, 2, 3, 4, 6

HEADER = struct.Struct("<BBHBHH")       # 9 bytes: sof, version, length, type, seq, crc16
MIN_FRAME = HEADER.size + 2 + 4         # header, set and id, CRC32
MAX_FRAME = 1400                        # the SDK's largest command frame fits one Ethernet datagram
DATA_HEADER = lp.DATA_HEADER                 # 18 bytes
assert HEADER.size == 9 and DATA_HEADER.size == 18

_TIMESTAMP_LIMIT = 2 ** 62
_CRC16_SEED = 0x4C49
_CRC32_SEED = 0x564F580A


def _crc16_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_T16 = _crc16_table()


def crc16(data: bytes, seed: int = _CRC16_SEED) -> int:
    """CRC16 of the frame header: poly 0x1021 reflected (0x8408), register starts at ``seed``."""
    c = seed
    for b in bytes(data):
        c = (c >> 8) ^ _T16[(c ^ b) & 0xFF]
    return c


def crc32(data: bytes, seed: int = _CRC32_SEED) -> int:
    """CRC32 of the frame: the Ethernet CRC (reflected 0x04C11DB7, xor out 0xFFFFFFFF) with the
    register starting at ``seed``. zlib's running value is the register xor 0xFFFFFFFF."""
    return zlib.crc32(bytes(data), seed ^ 0xFFFFFFFF) & 0xFFFFFFFF


@dataclass(frozen=True)
class Command:
    """One parsed command frame."""

    packet_type: int
    seq: int
    cmd_set: int
    cmd_id: int
    payload: bytes

    @property
    def key(self):
        return (self.cmd_set, self.cmd_id)


def build_frame(packet_type: int, seq: int, cmd_set: int, cmd_id: int, payload: bytes = b"") -> bytes:
    if packet_type not in (CMD, ACK, MSG):
        raise ValueError(f"packet type must be 0 (command), 1 (ack) or 2 (message), got {packet_type}")
    if not (0 <= seq <= 0xFFFF and 0 <= cmd_set <= 0xFF and 0 <= cmd_id <= 0xFF):
        raise ValueError("sequence is a u16, command set and id are bytes")
    length = MIN_FRAME + len(payload)
    if length > MAX_FRAME:
        raise ValueError(f"command frame of {length} bytes is longer than {MAX_FRAME}")
    head = struct.pack("<BBHBH", SOF, PROTOCOL_VERSION, length, packet_type, seq)
    body = head + struct.pack("<H", crc16(head)) + bytes((cmd_set, cmd_id)) + bytes(payload)
    return body + struct.pack("<I", crc32(body))


def parse_frame(data: bytes) -> Command:
    """A command frame from one datagram; ValueError saying what is wrong otherwise."""
    data = bytes(data)
    if len(data) < MIN_FRAME:
        raise ValueError(f"command frame of {len(data)} bytes is shorter than {MIN_FRAME}")
    sof, ver, length, ptype, seq, c16 = HEADER.unpack_from(data, 0)
    if sof != SOF:
        raise ValueError(f"command frame starts with 0x{sof:02X}, not 0xAA")
    if ver != PROTOCOL_VERSION:
        raise ValueError(f"command frame version {ver}, expected {PROTOCOL_VERSION}")
    if length != len(data):
        raise ValueError(f"command frame says {length} bytes, datagram holds {len(data)}")
    if crc16(data[:7]) != c16:
        raise ValueError(f"header CRC16 0x{c16:04X} does not match 0x{crc16(data[:7]):04X}")
    (c32,) = struct.unpack_from("<I", data, length - 4)
    if crc32(data[:-4]) != c32:
        raise ValueError(f"frame CRC32 0x{c32:08X} does not match 0x{crc32(data[:-4]):08X}")
    if ptype not in (CMD, ACK, MSG):
        raise ValueError(f"unknown packet type {ptype}")
    return Command(ptype, seq, data[9], data[10], data[11:-4])


def handshake_payload(host_ip: str, data_port: int, cmd_port: int, imu_port: int) -> bytes:
    try:
        ip = ipaddress.IPv4Address(host_ip).packed
    except ValueError:
        raise ValueError(f"host IP must be an IPv4 address, got {host_ip!r}") from None
    for name, p in (("data", data_port), ("command", cmd_port), ("IMU", imu_port)):
        if not 0 <= int(p) <= 0xFFFF:
            raise ValueError(f"{name} port {p} is not a u16")
    return ip + struct.pack("<HHH", data_port, cmd_port, imu_port)


def parse_handshake(payload: bytes) -> dict:
    if len(payload) != 10:
        raise ValueError(f"handshake payload of {len(payload)} bytes, expected 10")
    dp, cp, ip_ = struct.unpack_from("<HHH", payload, 4)
    return {"host_ip": str(ipaddress.IPv4Address(bytes(payload[:4]))), "data_port": dp, "cmd_port": cp,
            "imu_port": ip_}


def handshake_request(seq: int, host_ip: str, data_port: int, cmd_port: int, imu_port: int = 0) -> bytes:
    return build_frame(CMD, seq, GENERAL, ID_HANDSHAKE, handshake_payload(host_ip, data_port, cmd_port, imu_port))


def heartbeat_request(seq: int) -> bytes:
    return build_frame(CMD, seq, GENERAL, ID_HEARTBEAT)


def heartbeat_ack(seq: int, work_state: int = 1, feature: int = 0, status: int = 0) -> bytes:
    return build_frame(ACK, seq, GENERAL, ID_HEARTBEAT, struct.pack("<BBBI", 0, work_state, feature, status))


def sampling_request(seq: int, start: bool) -> bytes:
    return build_frame(CMD, seq, GENERAL, ID_SAMPLING, bytes((1 if start else 0,)))


def broadcast_message(seq: int, broadcast_code: str, device_type: int = 2) -> bytes:
    code = broadcast_code.encode("ascii")
    if len(code) > 15:
        raise ValueError("a broadcast code has at most 15 characters")
    return build_frame(MSG, seq, GENERAL, ID_BROADCAST, code.ljust(16, b"\0") + struct.pack("<BH", device_type, 0))


def parse_broadcast(cmd: Command) -> dict:
    if cmd.key != (GENERAL, ID_BROADCAST) or cmd.packet_type != MSG:
        raise ValueError("not a broadcast message")
    if len(cmd.payload) != 19:
        raise ValueError(f"broadcast payload of {len(cmd.payload)} bytes, expected 19")
    return {"broadcast_code": cmd.payload[:16].split(b"\0")[0].decode("ascii", "replace"),
            "device_type": cmd.payload[16]}


# ---------------------------------------------------------------------------------------
# Data packets
# ---------------------------------------------------------------------------------------
@dataclass
class DataPacket:
    version: int
    slot: int
    lidar_id: int
    status_code: int
    timestamp_type: int
    data_type: int
    timestamp_ns: int
    raw: bytes            # the whole datagram (18-byte header and records)

    def records(self):
        dt, n = lp.record_layout(self.data_type)
        return np.frombuffer(self.raw, dtype=dt, count=n, offset=DATA_HEADER.size).reshape(1, n)

    def decode(self, interval_ns: int) -> dict:
        """Points of the packet (``livox_points.decode_records``) with their ns times."""
        if self.data_type == lp.IMU_DATA_TYPE:
            raise ValueError("data type 6 holds IMU samples, not points")
        dt, n = lp.record_layout(self.data_type)
        out = lp.decode_records(self.records(), self.data_type)
        out["time_ns"] = lp.point_times_ns(np.array([self.timestamp_ns]), n, lp.RETURNS[self.data_type], interval_ns)
        return out


def parse_data_packet(data: bytes) -> DataPacket:
    """A data packet from one datagram; ValueError for a wrong size, type or timestamp."""
    data = bytes(data)
    if len(data) < DATA_HEADER.size:
        raise ValueError(f"data packet of {len(data)} bytes is shorter than the 18-byte header")
    ver, slot, lid, _rsv, status, tst, dtype, tsraw = DATA_HEADER.unpack_from(data, 0)
    if dtype not in lp.RECORD_LAYOUTS[1]:
        raise ValueError(f"unknown data type {dtype}")
    rdt, n = lp.record_layout(dtype)
    want = DATA_HEADER.size + n * rdt.itemsize
    if len(data) != want:
        raise ValueError(f"data type {dtype} packet must be {want} bytes, got {len(data)}")
    if tst in (0, 1, 4):           # a u64 of ns (checked here: the receiving path stays cheap)
        (ts,) = struct.unpack("<Q", tsraw)
    else:
        ts = int(lp.decode_timestamps(np.array([tst]), np.frombuffer(tsraw, np.uint8))[0])
    # Its points' times must stay inside int64 ns as well: 2^62 ns (146 years since power-on, or
    # the year 2116 as UTC) leaves room for any packet's points.
    if not 0 <= ts <= _TIMESTAMP_LIMIT:
        raise ValueError(f"package timestamp {ts} ns is beyond 2^62 ns (a damaged timestamp)")
    return DataPacket(ver, slot, lid, status, tst, dtype, ts, data)


def build_data_packet(data_type: int, timestamp_ns: int, records: bytes, *, version: int = 5, slot: int = 1,
                      lidar_id: int = 1, status_code: int = 0, timestamp_type: int = 0) -> bytes:
    rdt, n = lp.record_layout(data_type)
    if len(records) != n * rdt.itemsize:
        raise ValueError(f"data type {data_type} takes {n * rdt.itemsize} bytes of records, got {len(records)}")
    return DATA_HEADER.pack(version, slot, lidar_id, 0, status_code, timestamp_type, data_type,
                            struct.pack("<Q", int(timestamp_ns))) + bytes(records)


def packet_period_ns(data_type: int, interval_ns: int) -> int:
    """Time from one packet to the next of a continuous stream."""
    if data_type == lp.IMU_DATA_TYPE:
        raise ValueError("IMU packets have no point period")
    return lp.record_layout(data_type)[1] * int(interval_ns)


def interval_for(data_type: int, device_type=None) -> int:
    """Point interval (ns) from the device type when known, else from the data type: types 0 and 1
    are Mid-40 / Mid-100 (10 us), the others Tele-15 / Horizon / Avia (4.167 us)."""
    if device_type is not None and int(device_type) in lp.POINT_INTERVAL_NS:
        return lp.POINT_INTERVAL_NS[int(device_type)]
    return 10_000 if int(data_type) in (0, 1) else 4_167
