"""Hostile and real-world inputs for every reader: each is built here and gives a result or a
ValueError that names the file and the problem; the memory bombs are read in a child process
whose peak memory is measured."""
import io
import json
import os
import struct
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from sprintblur.io import rosbag as rb
from sprintblur.io.limits import DEFAULT_MAX_BYTES, DEFAULT_MAX_POINTS, Limits, resolve
from sprintblur.io.livox_csv import read_text
from sprintblur.io.read import iter_chunks, read

from test_io_lvx import _records, _u64, build_lvx, build_lvx2

GIB = 1 << 30


def _refused(path, match, **kw):
    with pytest.raises(ValueError, match=match) as e:
        read(path, **kw)
    assert str(path) in str(e.value)
    return str(e.value)


def _peak_rss_mb(code: str, env=None) -> tuple[float, str]:
    """Run ``code`` in a fresh interpreter; its peak resident memory (MB) and what it printed."""
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over an exec from the parent (pytest's own peak).
    prog = code + ("\nhwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]"
                   "\nprint('PEAK', int(hwm.split()[1]) / 1024)\n")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=300,
                         env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stderr[-2000:]
    peak = float(out.stdout.strip().splitlines()[-1].split()[1])
    return peak, out.stdout


def _read_in_child(path, fn="read"):
    return (f"from sprintblur.io.read import read, iter_chunks\n"
            f"try:\n"
            f"    r = {fn}({str(path)!r})\n"
            f"    r = list(r) if not hasattr(r, 'points') else r\n"
            f"    print('READ')\n"
            f"except ValueError as e:\n"
            f"    print('REFUSED', e)\n")


# ----------------------------------------------------------------------------- limits
def test_limits_defaults_environment_and_keywords(monkeypatch):
    monkeypatch.delenv("SPRINTBLUR_MAX_BYTES", raising=False)
    monkeypatch.delenv("SPRINTBLUR_MAX_POINTS", raising=False)
    assert resolve() == Limits(DEFAULT_MAX_BYTES, DEFAULT_MAX_POINTS)
    monkeypatch.setenv("SPRINTBLUR_MAX_BYTES", "2G")
    monkeypatch.setenv("SPRINTBLUR_MAX_POINTS", "50M")
    assert resolve() == Limits(2 * GIB, 50_000_000)
    assert resolve({"max_points": 7}) == Limits(2 * GIB, 7)          # keyword over the environment
    assert resolve(Limits(max_bytes=10), max_bytes=20).max_bytes == 20
    for bad in ("lots", "-5", "0", "1.5G"):
        monkeypatch.setenv("SPRINTBLUR_MAX_BYTES", bad)
        with pytest.raises(ValueError, match="SPRINTBLUR_MAX_BYTES"):
            resolve()
    monkeypatch.delenv("SPRINTBLUR_MAX_BYTES")
    with pytest.raises(ValueError, match="unknown field max_pointz"):
        resolve({"max_pointz": 3})
    with pytest.raises(ValueError, match="positive integer"):
        Limits(max_points=0)
    with pytest.raises(ValueError, match="limits must be"):
        resolve(12)


def test_budget_refusal_names_the_limit_and_how_to_raise_it(tmp_path):
    p = tmp_path / "a.npy"
    np.save(p, np.zeros((50, 3)))
    msg = _refused(p, "max_points=10", limits={"max_points": 10})
    assert "SPRINTBLUR_MAX_POINTS" in msg and "iter_chunks" in msg
    assert len(read(p, limits={"max_points": 50})) == 50


def test_unknown_and_text_options_are_value_errors(tmp_path):
    p = tmp_path / "a.npy"
    np.save(p, np.zeros((5, 3)))
    _refused(p, "takes no option frobnicate", frobnicate=1)
    _refused(p, "takes no columns option", columns="x,y,z")
    _refused(p, "takes no time_column", time_column=3)
    lvx = tmp_path / "a.lvx"
    lvx.write_bytes(bytes(build_lvx([[(0, 2, 0, _u64(10), _records(np.random.default_rng(0), 2, 96))]])))
    with pytest.raises(ValueError, match="takes no time_unit"):
        list(iter_chunks(lvx, time_unit="ms"))
    with pytest.raises(ValueError, match="point_interval_ns must be an integer"):
        read(lvx, point_interval_ns="4167")
    with pytest.raises(ValueError, match="chunk_points must be an integer >= 1"):
        list(iter_chunks(lvx, chunk_points=0))


# ----------------------------------------------------------------------------- NPY / NPZ
def _npy_with_header(header: bytes, body=b"\0" * 24) -> bytes:
    h = header + b" " * ((64 - (10 + len(header) + 1) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + body


@pytest.mark.parametrize("header, why", [
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': (1, 3), ", "unterminated dict (TokenError)"),
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': (1, 3)} ]]", "SyntaxError"),
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999999999999999999, 3)}", "OverflowError"),
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': '1, 3'}", "shape of a string (TypeError)"),
    (b"{'descr': 17, 'fortran_order': False, 'shape': (1, 3)}", "descr not a dtype"),
    (b"{'descr': '<f8', 'shape': (1, 3)}", "missing key"),
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': (1, -3)}", "negative dimension"),
    (b"\xff\xfe garbage", "not text"),
    (b"{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3)}", "shape beyond the file"),
])
def test_npy_garbage_headers(tmp_path, header, why):
    p = tmp_path / "bad.npy"
    p.write_bytes(_npy_with_header(header))
    _refused(p, "npy")


def test_npz_member_that_is_no_array(tmp_path):
    p = tmp_path / "a.npz"
    buf = io.BytesIO()
    np.save(buf, np.zeros((3, 3)))
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("points.npy", buf.getvalue())
        z.writestr("README.txt", b"not an array")
    _refused(p, "member 'README.txt' is not a .npy array")


def test_npz_member_header_lies_about_its_shape(tmp_path):
    p = tmp_path / "a.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("points.npy", _npy_with_header(b"{'descr': '<f8', 'fortran_order': False, "
                                                  b"'shape': (1000, 3)}"))
    _refused(p, "needs 24000 bytes, the member holds 24")
    with zipfile.ZipFile(p, "w") as z:   # a count beyond the budget: refused from the header alone
        z.writestr("points.npy", _npy_with_header(b"{'descr': '<f8', 'fortran_order': False, "
                                                  b"'shape': (1000000000, 3)}"))
    _refused(p, "1,000,000,000 points, beyond the reading limit max_points")


def _npz_bomb(path, inflated: int):
    """An .npz whose 'points' member is ``inflated`` bytes of zeros, deflated (about 1/1000)."""
    n = inflated // 24
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (n, 3)})
    block = bytes(8 << 20)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("points.npy", "w", force_zip64=True) as f:
            f.write(buf.getvalue())
            left = n * 24
            while left:
                f.write(block[:min(left, len(block))])
                left -= min(left, len(block))


@pytest.mark.slow
def test_npz_bomb_is_refused_before_inflating(tmp_path):
    p = tmp_path / "bomb.npz"
    _npz_bomb(p, int(3.5e9))
    assert os.path.getsize(p) < 20e6
    peak, out = _peak_rss_mb(_read_in_child(p))
    assert "REFUSED" in out and "max_bytes" in out and "inflated" in out
    assert peak < 1024, f"peak {peak:.0f} MB"


@pytest.mark.slow
def test_largest_npz_the_defaults_accept_stays_under_1_gb(tmp_path):
    # Just under the default budget of inflated bytes, as many points as it allows, and a member
    # that is no per-point data: all of it held while the recording is built.
    n = 5_000_000
    p = tmp_path / "big.npz"
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, dtype, shape in (("points", "<f4", (n, 3)), ("times", "<f8", (n,)), ("time_ns", "<i8", (n,)),
                                   ("junk", "<f8", (DEFAULT_MAX_BYTES // 8 - n * 4 - 200,))):
            with z.open(name + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array_header_1_0(f, {"descr": dtype, "fortran_order": False, "shape": shape})
                left = int(np.prod(shape)) * np.dtype(dtype).itemsize
                while left:
                    f.write(bytes(min(left, 8 << 20)))
                    left -= min(left, 8 << 20)
    assert os.path.getsize(p) < 10e6
    peak, out = _peak_rss_mb(_read_in_child(p))
    assert "READ" in out and peak < 1024, (peak, out)


# ----------------------------------------------------------------------------- LAS / LAZ
def _laz_declaring(tmp_path, n_declared):
    from sprintblur.io.writers import write_recording

    src = tmp_path / "small.laz"
    write_recording(src, np.random.default_rng(0).normal(size=(200, 3)))
    b = bytearray(src.read_bytes())
    assert b[104] & 0xC0   # compressed
    struct.pack_into("<I", b, 107, min(n_declared, 2**32 - 1))
    if b[25] >= 4:
        struct.pack_into("<Q", b, 247, n_declared)
    p = tmp_path / "declares.laz"
    p.write_bytes(bytes(b))
    return p


def test_laz_declaring_6e7_points(tmp_path):
    p = _laz_declaring(tmp_path, 60_000_000)
    assert os.path.getsize(p) < 20_000
    # What its one chunk can hold is checked before the reading budget.
    msg = _refused(p, "its 1 chunks of 50,000 points hold at most 50,000")
    assert "60,000,000" in msg
    with pytest.raises(ValueError, match=str(p)):   # streamed: refused the same way
        for _ in iter_chunks(p):
            pass
    peak, out = _peak_rss_mb(_read_in_child(p) + _read_in_child(p, "iter_chunks"))
    assert out.count("REFUSED") == 2 and peak < 1024, (peak, out)


def test_las_damaged_chunk_table_and_fuzz_findings():
    data = os.path.join(os.path.dirname(__file__), "data", "fuzz")
    for name in ("laz_chunk_table_count.laz", "cli_laz_chunk_table.laz"):
        p = os.path.join(data, name)
        for fn in (read, lambda q: list(iter_chunks(q))):
            try:
                fn(p)
            except ValueError as e:
                assert p in str(e)


# ----------------------------------------------------------------------------- LVX / LVX2
@pytest.mark.parametrize("ts, match", [(2**63 - 1000, "passes 2\\*\\*63"), (2**63 + 5, "does not fit in int64"),
                                       (2**64 - 1, "does not fit in int64")])
def test_lvx_timestamp_near_2_63(tmp_path, ts, match):
    rng = np.random.default_rng(3)
    p = tmp_path / "late.lvx"
    p.write_bytes(bytes(build_lvx([[(0, 2, 0, _u64(ts), _records(rng, 2, 96))]])))
    _refused(p, match)
    with pytest.raises(ValueError, match=match):
        list(iter_chunks(p))
    from lvx_oracle import read_lvx as strict
    with pytest.raises(ValueError, match=match):
        strict(p)


def test_lvx_timestamp_just_below_the_limit_reads(tmp_path):
    rng = np.random.default_rng(3)
    top = 2**63 - 1 - 95 * 4167
    p = tmp_path / "edge.lvx"
    p.write_bytes(bytes(build_lvx([[(0, 2, 0, _u64(top), _records(rng, 2, 96))]])))
    r = read(p)
    assert r.time_ns.max() == 2**63 - 1 and (r.time_ns > 0).all() and (np.diff(r.time_ns) == 4167).all()


def test_lvx2_timestamp_near_2_63(tmp_path):
    p = tmp_path / "late.lvx2"
    p.write_bytes(bytes(build_lvx2([(7, 1, 2**63 - 10, [(1, 2, 3, 4, 5)] * 20)])))
    _refused(p, "passes 2\\*\\*63")
    with pytest.raises(ValueError, match="point_interval_ns must be at most"):
        read(p, point_interval_ns=10**15)


# ----------------------------------------------------------------------------- PCD
def test_pcd_data_line_without_value(tmp_path):
    p = tmp_path / "a.pcd"
    p.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA\n" + bytes(12))
    _refused(p, "DATA has no value")
    p.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH\nHEIGHT 1\nDATA binary\n")
    _refused(p, "WIDTH has no value")
    p.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nVIEWPOINT a b\nDATA binary\n" + bytes(12))
    _refused(p, "VIEWPOINT is not numbers")
    p.write_bytes(b"VERSION 0.7\nFIELDS x x z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nDATA binary\n" + bytes(12))
    _refused(p, "names a field twice")


def test_pcd_compressed_size_words_that_lie(tmp_path):
    head = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH %d\nHEIGHT 1\nDATA binary_compressed\n"
    p = tmp_path / "a.pcd"
    # A raw size of 3.6 GB from 10 bytes of LZF data: impossible (LZF expands at most 88-fold).
    n = 300_000_000
    p.write_bytes(head % n + struct.pack("<II", 10, n * 12) + bytes(10))
    _refused(p, "cannot come from 10 bytes")
    # A compressed size past the end of the file.
    p.write_bytes(head % 2 + struct.pack("<II", 4_000_000_000, 24) + bytes(10))
    _refused(p, "compressed size 4000000000 bytes, 10 present")
    # Plausible sizes beyond the budget.
    p.write_bytes(head % 1000 + struct.pack("<II", 200, 12000) + bytes(200))
    _refused(p, "max_bytes=1,000", limits={"max_bytes": 1000})
    peak, out = _peak_rss_mb(_read_in_child(p))
    assert "REFUSED" in out and peak < 1024


@pytest.mark.slow
def test_largest_compressed_pcd_the_defaults_accept_stays_under_1_gb(tmp_path):
    from sprintblur.io import lzf_codec

    n = 10_000_000                       # the default point budget, 200 MB of raw data
    raw = bytes(n * 20)
    comp = lzf_codec.compress(raw)
    p = tmp_path / "big.pcd"
    p.write_bytes(b"VERSION 0.7\nFIELDS x y z t\nSIZE 4 4 4 8\nTYPE F F F F\nWIDTH %d\nHEIGHT 1\n"
                  b"DATA binary_compressed\n" % n + struct.pack("<II", len(comp), len(raw)) + comp)
    del raw
    assert os.path.getsize(p) < 10e6
    peak, out = _peak_rss_mb(_read_in_child(p))
    assert "READ" in out and peak < 1024, (peak, out)


# ----------------------------------------------------------------------------- text
def test_livox_frame_with_a_trailing_comma(tmp_path):
    # As livox_detection's test data: x,y,z,intensity with a comma ending every row.
    p = tmp_path / "frame.csv"
    rows = [f"{1 + i * 0.01:.3f},{-0.5 + i * 0.02:.3f},{0.1 * (i % 7):.3f},{(i * 37) % 164}," for i in range(50)]
    p.write_text("x,y,z,intensity,\n" + "\n".join(rows) + "\n")
    r = read(p)
    assert len(r) == 50 and r.points[1].tolist() == [1.01, -0.48, 0.1]
    assert not r.has_time and (r.times == 0).all() and r.metadata["time_source"] is None
    assert r.reflectivity.tolist()[:3] == [0, 37, 74]     # intensity is the reflectivity, never the time
    # Without the header: x, y, z and an unnamed 4th column, which is still not a time.
    q = tmp_path / "bare.csv"
    q.write_text("\n".join(rows) + "\n")
    r = read(q)
    assert len(r) == 50 and not r.has_time and "c3" in r.metadata["fields"]
    r = read(q, columns="x,y,z,intensity")
    assert not r.has_time and r.reflectivity[1] == 37


def test_numbered_and_named_columns(tmp_path):
    p = tmp_path / "cols.txt"
    p.write_text("7 1.0 2.0 3.0 0.25 99\n8 4.0 5.0 6.0 0.50 98\n")
    r = read(p, columns={"x": 1, "y": 2, "z": 3, "time": 4})
    assert r.points.tolist() == [[1, 2, 3], [4, 5, 6]] and r.has_time and r.times.tolist() == [0.25, 0.5]
    r = read(p, columns=["id", "x", "y", "z", "", "intensity"])     # '' ignores a column
    assert not r.has_time and r.reflectivity.tolist() == [99, 98] and "id" in r.metadata["fields"]
    r = read(p, columns="id,x,y,z,stamp", time_column="stamp", time_unit="ms")
    assert r.times.tolist() == [0.25e-3, 0.5e-3]
    r = read(p, columns={"x": 1, "y": 2, "z": 3}, time_column=4)
    assert r.times.tolist() == [0.25, 0.5]
    _refused(p, "index 9 of 'z' out of range", columns={"x": 1, "y": 2, "z": 9})
    _refused(p, "columns names 7 columns, the file has 6", columns=list("abcdefg"))
    _refused(p, "cannot find x, y, z", columns="a,b,c")
    _refused(p, "no column 'q'", columns="id,x,y,z", time_column="q")
    with pytest.raises(ValueError, match="columns must be"):
        read(p, columns=5)
    with pytest.raises(ValueError, match="given twice"):
        read(p, columns="x,x,y,z")
    # A header names the columns; columns= overrides it.
    h = tmp_path / "head.csv"
    h.write_text("a,b,c,intensity\n1,2,3,4\n")
    r = read(h, columns="x,y,z,time")
    assert r.points.tolist() == [[1, 2, 3]] and r.times.tolist() == [4.0]


def test_text_times_that_do_not_fit(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("x,y,z,t\n1,2,3,1e400\n")
    _refused(p, "NaN or inf")
    p.write_text("x,y,z,time_ns\n1,2,3,99999999999999999999\n")
    _refused(p, "time column time_ns is not integer nanoseconds")
    # Both ends of int64: the span from the first time does not fit.
    p.write_text("x,y,z,time_ns\n1,2,3,-9000000000000000000\n1,2,3,9000000000000000000\n")
    _refused(p, "more than 2\\*\\*63 ns")


def test_livox_csv_timestamp_overflow(tmp_path):
    from test_io_formats import _livox_rows

    head = ("Version,Slot ID,LiDAR Index,Rsvd,Error Code,Timestamp Type,Data Type,Timestamp,X,Y,Z,"
            "Reflectivity,Tag,Ori_x,Ori_y,Ori_z,Ori_radius,Ori_theta,Ori_phi\n")
    p = tmp_path / "v.csv"
    p.write_text(head + "".join(_livox_rows(2**63 - 10, 5)))
    _refused(p, "passes the int64 nanosecond range")


# ----------------------------------------------------------------------------- bags
def _bag_writer(path, mode=None):
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    w = Writer2(path, version=9)
    if mode is not None:
        w.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    return w


def _write_bag(path, msgs, mode=None, topic="/c", msgtype="sensor_msgs/msg/PointCloud2"):
    store = rb.typestore(True)
    with _bag_writer(path, mode) as w:
        c = w.add_connection(topic, msgtype, typestore=store)
        for i, m in enumerate(msgs):
            w.write(c, 1000 + i, store.serialize_cdr(m, msgtype))


def _cloud(n, times, dtype="<f8", code=8):
    store = rb.typestore(True)
    from test_io_rosbag import _header

    T = store.types
    PF = T["sensor_msgs/msg/PointField"]
    dt = np.dtype({"names": ["x", "y", "z", "t"], "formats": ["<f4", "<f4", "<f4", dtype],
                   "offsets": [0, 4, 8, 16], "itemsize": 24})
    rec = np.zeros(n, dt)
    rec["x"] = np.arange(n)
    rec["t"] = times
    fields = [PF(name=nm, offset=dt.fields[nm][1], datatype=c, count=1) for nm, c in zip(dt.names, [7, 7, 7, code])]
    return T["sensor_msgs/msg/PointCloud2"](header=_header(store, 1_600_000_000_000_000_000, "l"), height=1, width=n,
                                            fields=fields, is_bigendian=False, point_step=24, row_step=24 * n,
                                            data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e300])
def test_pointcloud2_float_times_that_are_no_times(tmp_path, bad):
    p = tmp_path / "bag"
    _write_bag(p, [_cloud(3, [0.0, bad, 0.01])])
    msg = _refused(p, "time field t")
    assert "NaN or inf" in msg or "beyond int64" in msg


def test_pointcloud2_integer_times_beyond_int64(tmp_path):
    p = tmp_path / "bag"
    _write_bag(p, [_cloud(2, np.array([0, 2**64 - 1], np.uint64), "<u8", 8)])
    # datatype 8 is float64 in ROS; an unsigned field is refused or read, never wrapped.
    try:
        r = read(p)
    except ValueError as e:
        assert str(p) in str(e)
    else:
        assert (r.time_ns >= 0).all()


def test_custom_msg_timebase_near_2_64(tmp_path):
    from test_io_rosbag import _custom

    store = rb.typestore(True)
    msg = _custom(store, 0, 4, np.random.default_rng(0))[0]
    msg.timebase = 2**64 - 10
    p = tmp_path / "bag"
    _write_bag(p, [msg], topic="/l", msgtype="livox_ros_driver/msg/CustomMsg")
    _refused(p, "timebase")


def test_zstd_bags_inflate_within_the_budget(tmp_path):
    msgs = [_cloud(5000, np.linspace(0, 0.01, 5000)) for _ in range(3)]
    for mode in ("FILE", "MESSAGE"):
        p = tmp_path / f"bag_{mode}"
        _write_bag(p, msgs, mode)
        assert len(read(p)) == 15000
        _refused(p, "max_bytes=50,000", limits={"max_bytes": 50_000})
        with pytest.raises(ValueError, match="max_bytes=50,000"):
            list(iter_chunks(p, max_bytes=50_000))
    # The bound is lifted after the read: the same bag reads again with the defaults.
    assert len(read(tmp_path / "bag_MESSAGE")) == 15000


def test_zstd_file_bag_announcing_3_gb_writes_nothing(tmp_path):
    from backports import zstd

    p = tmp_path / "bag"
    _write_bag(p, [_cloud(10, np.zeros(10))], "FILE")
    f = next(p.glob("*.zstd"))
    raw = zstd.decompress(f.read_bytes())
    # A frame announcing 3.2 GB (single segment, 8-byte content size) followed by garbage.
    frame = struct.pack("<IB", 0xFD2FB528, 0xE0) + struct.pack("<Q", 3_200_000_000) + bytes(64)
    f.write_bytes(frame)
    before = _tmp_usage()
    msg = _refused(p, "max_bytes")
    assert "3,200,000,000" in msg and _tmp_usage() - before < 10e6 and len(raw) > 0


def _tmp_usage():
    import shutil
    import tempfile

    return shutil.disk_usage(tempfile.gettempdir()).used


# ----------------------------------------------------------------------------- metadata of a time-less file
def test_files_without_time_say_so(tmp_path):
    p = tmp_path / "a.npy"
    np.save(p, np.ones((4, 3)))
    r = read(p)
    assert not r.has_time and r.metadata["time_source"] is None and (r.times == 0).all()
    q = tmp_path / "b.npy"
    np.save(q, np.ones((4, 4)))
    assert read(q).has_time
    assert json.dumps({"has_time": read(p).has_time}) == '{"has_time": false}'
