"""Livox SDK v1 protocol: CRCs against bit-by-bit definitions and catalogue check values, frame
byte layouts written out by hand, data packets, and hostile input refused with ValueError."""
import struct

import numpy as np
import pytest

from sprintblur.io import livox_points as lp
from sprintblur.livox_sdk import protocol as P


def crc16_bitwise(data, init):
    """CRC-16 poly 0x1021, reflected in and out, no final xor, one bit at a time."""
    c = init
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
    return c


def crc32_bitwise(data, init, xorout=0xFFFFFFFF):
    c = init
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
    return c ^ xorout


def test_crc_algorithms_match_catalogue_check_values():
    # CRC-16/MCRF4XX (init 0xFFFF) and CRC-32 (init 0xFFFFFFFF) of "123456789": the catalogue values.
    assert P.crc16(b"123456789", seed=0xFFFF) == 0x6F91
    assert crc16_bitwise(b"123456789", 0xFFFF) == 0x6F91
    assert P.crc32(b"123456789", seed=0xFFFFFFFF) == 0xCBF43926
    assert crc32_bitwise(b"123456789", 0xFFFFFFFF) == 0xCBF43926


@pytest.mark.parametrize("data", [b"", b"\xaa", b"123456789", bytes(range(256)), b"\xaa\x01\x0f\x00\x00\x00\x00"])
def test_livox_seeds_bitwise(data):
    assert P.crc16(data) == crc16_bitwise(data, 0x4C49)
    assert P.crc32(data) == crc32_bitwise(data, 0x564F580A)


def test_handshake_frame_layout_by_hand():
    f = P.handshake_request(7, "192.168.1.50", 56001, 56000, 0)
    assert len(f) == 9 + 2 + 10 + 4 == 25
    head = bytes([0xAA, 0x01, 25, 0x00, 0x00, 0x07, 0x00])    # sof, version, length, cmd, seq 7
    assert f[:7] == head
    assert f[7:9] == struct.pack("<H", crc16_bitwise(head, 0x4C49))
    assert f[9:11] == b"\x00\x01"                            # command set 0, id 1
    assert f[11:15] == bytes([192, 168, 1, 50])              # host IP in address order
    assert f[15:21] == struct.pack("<HHH", 56001, 56000, 0)
    assert f[21:] == struct.pack("<I", crc32_bitwise(f[:21], 0x564F580A))
    cmd = P.parse_frame(f)
    assert (cmd.packet_type, cmd.seq, cmd.cmd_set, cmd.cmd_id) == (P.CMD, 7, 0, 1)
    assert P.parse_handshake(cmd.payload) == {"host_ip": "192.168.1.50", "data_port": 56001, "cmd_port": 56000,
                                              "imu_port": 0}


def test_heartbeat_sampling_broadcast_layouts():
    hb = P.heartbeat_request(0x1234)
    assert len(hb) == 15 and hb[2:4] == b"\x0f\x00" and hb[5:7] == b"\x34\x12" and hb[9:11] == b"\x00\x03"
    ack = P.parse_frame(P.heartbeat_ack(0x1234, work_state=1))
    assert ack.packet_type == P.ACK and ack.payload == b"\x00\x01\x00" + b"\x00" * 4
    for start, byte in ((True, 1), (False, 0)):
        s = P.sampling_request(3, start)
        assert len(s) == 16 and s[9:12] == bytes((0, 4, byte))
    b = P.broadcast_message(1, "0TFDH5R00600001", 2)
    assert len(b) == 9 + 2 + 19 + 4 and b[4] == P.MSG
    assert b[11:27] == b"0TFDH5R00600001\x00" and b[27] == 2 and b[28:30] == b"\x00\x00"
    assert P.parse_broadcast(P.parse_frame(b)) == {"broadcast_code": "0TFDH5R00600001", "device_type": 2}


@pytest.mark.parametrize("mutate, what", [
    (lambda f: f[:10], "shorter"),
    (lambda f: b"\xab" + f[1:], "0xAA"),
    (lambda f: f[:1] + b"\x02" + f[2:], "version"),
    (lambda f: f[:2] + b"\x30\x00" + f[4:], "says"),
    (lambda f: f[:5] + b"\x08" + f[6:], "CRC16"),
    (lambda f: f[:12] + bytes([f[12] ^ 1]) + f[13:], "CRC32"),
    (lambda f: f + b"\x00", "says"),
])
def test_bad_frames_refused(mutate, what):
    f = P.handshake_request(7, "10.0.0.2", 1, 2, 3)
    with pytest.raises(ValueError, match=what):
        P.parse_frame(mutate(f))


def test_random_bytes_never_crash():
    rng = np.random.default_rng(0)
    for n in [0, 1, 8, 15, 18, 1362, 1400]:
        for _ in range(50):
            data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
            for parse in (P.parse_frame, P.parse_data_packet):
                try:
                    parse(data)
                except ValueError:
                    pass


def test_data_packet_type2_layout_and_shared_decoder():
    rec_dt, n = lp.record_layout(2)
    rec = np.zeros(n, rec_dt)
    rec["x"] = np.arange(n) * 10 + 1000
    rec["y"] = -np.arange(n)
    rec["z"] = 5
    rec["reflectivity"] = 7
    raw = P.build_data_packet(2, 1_000_000_123, rec.tobytes())
    assert len(raw) == 18 + 96 * 14 == 1362
    # 18-byte header: version 5, slot 1, id 1, reserved, status u32, timestamp type, data type, u64 ns.
    assert raw[:18] == bytes([5, 1, 1, 0, 0, 0, 0, 0, 0, 2]) + struct.pack("<Q", 1_000_000_123)
    pk = P.parse_data_packet(raw)
    assert (pk.data_type, pk.timestamp_ns) == (2, 1_000_000_123)
    dec = pk.decode(4167)
    assert np.allclose(dec["points"][:, 0], rec["x"] * 1e-3) and np.allclose(dec["points"][:, 2], 0.005)
    assert np.array_equal(dec["time_ns"], 1_000_000_123 + 4167 * np.arange(n))
    assert P.packet_period_ns(2, 4167) == 400_032


@pytest.mark.parametrize("dtype", [0, 1, 3, 4, 5, 7, 8])
def test_every_point_type_decodes_like_lvx(dtype):
    rec_dt, n = lp.record_layout(dtype)
    rng = np.random.default_rng(dtype)
    raw_rec = rng.integers(0, 256, n * rec_dt.itemsize, dtype=np.uint8).tobytes()
    pk = P.parse_data_packet(P.build_data_packet(dtype, 5_000, raw_rec))
    want = lp.decode_records(np.frombuffer(raw_rec, rec_dt).reshape(1, n), dtype)
    got = pk.decode(10_000)
    assert np.array_equal(got["points"], want["points"]) and len(got["time_ns"]) == n * lp.RETURNS[dtype]


def test_bad_data_packets():
    rec_dt, n = lp.record_layout(2)
    good = P.build_data_packet(2, 0, bytes(n * rec_dt.itemsize))
    with pytest.raises(ValueError, match="1362"):
        P.parse_data_packet(good[:-1])
    with pytest.raises(ValueError, match="unknown data type"):
        P.parse_data_packet(good[:9] + b"\x09" + good[10:])
    with pytest.raises(ValueError, match="beyond 2\\^62"):
        P.parse_data_packet(good[:10] + b"\xff" * 8 + good[18:])
    with pytest.raises(ValueError, match="timestamp type"):
        P.parse_data_packet(good[:8] + b"\x07" + good[9:])
