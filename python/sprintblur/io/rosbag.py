"""ROS 1 and ROS 2 bags without a ROS install (through ``rosbags``).

Point-cloud topics: Livox ``livox_ros_driver/CustomMsg`` (and ``livox_ros_driver2``), whose
points carry ``offset_time`` from ``timebase``, and ``sensor_msgs/PointCloud2`` with fields
x, y, z and optional intensity, tag, line/ring and a time field (timestamp, offset_time,
t or time; integer fields are ns, float fields s; values that look like epoch times are
absolute, others offsets from the message's header stamp). The topic is given or found:
the only point-cloud topic, else the only CustomMsg one; several candidates are refused.

CustomMsg points are decoded with NumPy straight from the serialized message (packed 19-byte
records in ROS 1; 20-byte aligned records in ROS 2's CDR) after checking the message's
structure; a message that does not match the check goes through rosbags' deserializer.
"""
from __future__ import annotations

import functools
import os
import sqlite3
import struct
import tempfile
from pathlib import Path

import numpy as np

from . import options
from .limits import resolve
from .recording import PointRecording, add_ns, float_seconds_to_ns, integer_ns, seconds_since
from .rosbag_limits import DecompressionLimit, bounded

CUSTOM_POINT_MSG = """uint32 offset_time
float32 x
float32 y
float32 z
uint8 reflectivity
uint8 tag
uint8 line
"""
CUSTOM_MSG = """std_msgs/Header header
uint64 timebase
uint32 point_num
uint8 lidar_id
uint8[3] rsvd
CustomPoint[] points
"""
LIVOX_PACKAGES = ("livox_ros_driver", "livox_ros_driver2")
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
_PF_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
POINT_TIME_NAMES = ("timestamp", "offset_time", "t", "time")

_ROS1_POINT = np.dtype([("offset_time", "<u4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                        ("reflectivity", "u1"), ("tag", "u1"), ("line", "u1")])
_CDR_POINT = np.dtype({"names": list(_ROS1_POINT.names), "formats": [_ROS1_POINT[n] for n in _ROS1_POINT.names],
                       "offsets": [0, 4, 8, 12, 16, 17, 18], "itemsize": 20})


def livox_types() -> dict:
    """Message types of the Livox driver, for a rosbags typestore."""
    from rosbags.typesys import get_types_from_msg

    types = {}
    for pkg in LIVOX_PACKAGES:
        types.update(get_types_from_msg(CUSTOM_POINT_MSG, f"{pkg}/msg/CustomPoint"))
        types.update(get_types_from_msg(CUSTOM_MSG, f"{pkg}/msg/CustomMsg"))
    return types


@functools.lru_cache(maxsize=2)
def typestore(ros2: bool):
    """A rosbags typestore with the standard messages and the Livox ones registered (built once:
    it takes tens of milliseconds, more than reading a small bag)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST if ros2 else Stores.ROS1_NOETIC)
    store.register(livox_types())
    return store


_STORES_KEPT = 16          # typestores kept, one a set of message definitions


@functools.lru_cache(maxsize=1)
def _reader_class():
    """rosbags' AnyReader with its typestore built once for each set of message definitions.

    The store AnyReader builds on opening a bag is a function of the bag's connections alone (their
    types, definitions and digests) and of the default store; building it (parsing the definitions,
    registering the types, checking the digests, then generating the deserializers at the first
    message) costs 10-20 ms, more than reading a small bag. Bags of one recorder share their
    definitions, so the store of the last few sets is kept and handed to the next bag with the same."""
    from collections import OrderedDict
    from contextlib import ExitStack

    from rosbags.highlevel import AnyReader

    stores: OrderedDict = OrderedDict()

    class CachedStoreReader(AnyReader):
        def _open(self):
            for reader in self.readers:
                self.stack.enter_context(reader)
            connections = [c for r in self.readers for c in r.connections]
            key = (self.is2, id(self.default_typestore),
                   tuple((c.msgtype, c.msgdef.format, c.msgdef.data, c.digest) for c in connections))
            store = stores.get(key)
            if store is None:
                # Not seen: the base class builds it, from the bag opened afresh (it opens the
                # readers itself); kept only once it passed the base class's checks.
                self.stack.close()
                self.stack = ExitStack()
                super()._open()
                stores[key] = self.typestore
                while len(stores) > _STORES_KEPT:
                    stores.popitem(last=False)
                return
            stores.move_to_end(key)
            self.connections, self.typestore = connections, store

    return CachedStoreReader


def _bag_errors():
    """What rosbags (and the storage, YAML and decompression libraries under it) raise on a damaged
    bag; translated into ValueError around the calls into rosbags only."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    # SyntaxError and NameError: rosbags compiles the bag's own message definitions into Python
    # code, and a damaged constant (``int32 A=1e9999``) makes code that does not compile or run.
    errs = [AnyReaderError, Reader1Error, Reader2Error, SerdeError, sqlite3.Error, struct.error, KeyError,
            IndexError, UnicodeDecodeError, EOFError, OSError, OverflowError, ValueError, TypeError,
            AttributeError, RuntimeError, AssertionError, NotImplementedError, MemoryError, SyntaxError,
            NameError]
    try:
        import apsw   # the SQLite binding rosbags' ROS 2 storage uses
        errs.append(apsw.Error)
    except ImportError:  # pragma: no cover - rosbags on the standard sqlite3
        pass
    try:
        from rosbags.typesys import TypesysError
        errs.append(TypesysError)
    except ImportError:  # pragma: no cover - older rosbags
        pass
    return tuple(errs)


def _check_compressed_files(path, limits):
    """Refuse a ROS 2 bag whose zstd-compressed storage files announce more than the budget,
    before rosbags inflates them into a temporary folder."""
    p = Path(path)
    if not p.is_dir():
        return
    try:
        from backports import zstd
    except ImportError:  # pragma: no cover - Python >= 3.14
        from compression import zstd
    for f in sorted(p.glob("*.zstd")):
        with open(f, "rb") as fh:
            head = fh.read(18)
        try:
            size = zstd.get_frame_info(head).decompressed_size
        except (zstd.ZstdError, ValueError):
            continue   # no readable frame header: rosbags' reading refuses it, bounded
        if size is not None:
            limits.check_bytes(path, f"the zstd-compressed bag file {f.name}", size)


def _is_custom(msgtype: str) -> bool:
    return msgtype.endswith("/msg/CustomMsg") and msgtype.split("/")[0] in LIVOX_PACKAGES


def _u32(b, o):
    return int.from_bytes(b[o:o + 4], "little")


def _custom_fast(raw, ros2: bool):
    """(stamp_ns, timebase, points structured) from a serialized CustomMsg, or None if it does not parse."""
    b = bytes(raw)
    try:
        if ros2:
            if len(b) < 4 or b[1] != 1:       # little-endian CDR only
                return None
            body = b[4:]
            sec, nsec = int.from_bytes(body[0:4], "little", signed=True), _u32(body, 4)
            ln = _u32(body, 8)
            o = 12 + ln
            o = (o + 7) & ~7
            timebase = int.from_bytes(body[o:o + 8], "little")
            o += 8
            num = _u32(body, o)
            o += 4 + 1 + 3
            o = (o + 3) & ~3
            count = _u32(body, o)
            o += 4
            need = 20 * count - 1 if count else 0
            if count != num or len(body) - o not in (need, need + 1) or o > len(body):
                return None
            buf = body[o:] + b"\0" * (20 * count - (len(body) - o))
            pts = np.frombuffer(buf, dtype=_CDR_POINT, count=count)
        else:
            sec, nsec = _u32(b, 4), _u32(b, 8)
            ln = _u32(b, 12)
            o = 16 + ln
            timebase = int.from_bytes(b[o:o + 8], "little")
            num = _u32(b, o + 8)
            o += 8 + 4 + 1 + 3
            count = _u32(b, o)
            o += 4
            if count != num or len(b) - o != 19 * count:
                return None
            pts = np.frombuffer(b, dtype=_ROS1_POINT, count=count, offset=o)
    except (IndexError, ValueError):
        return None
    return sec * 1_000_000_000 + nsec, timebase, pts


def _custom_slow(msg):
    p = msg.points
    pts = np.zeros(len(p), _ROS1_POINT)
    for name in _ROS1_POINT.names:
        pts[name] = [getattr(q, name) for q in p]
    st = msg.header.stamp
    return st.sec * 1_000_000_000 + st.nanosec, int(msg.timebase), pts


def _cloud2(msg, time_field, path):
    """(points (n,3), time_ns (n,), extras dict) of a PointCloud2 message."""
    n = int(msg.width) * int(msg.height)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if f.datatype not in _PF_TYPES:
            raise ValueError(f"{path}: PointCloud2 field {f.name} has unknown datatype {f.datatype}")
        names.append(f.name)
        t = order + _PF_TYPES[f.datatype]
        formats.append(t if f.count <= 1 else (t, (int(f.count),)))
        offsets.append(int(f.offset))
    step = int(msg.point_step)
    if any(o + np.dtype(fm).itemsize > step for o, fm in zip(offsets, formats)):
        raise ValueError(f"{path}: PointCloud2 field runs past point_step {step}")
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    data = np.asarray(msg.data, dtype=np.uint8)
    if int(msg.row_step) * int(msg.height) > data.size or int(msg.row_step) < int(msg.width) * step:
        raise ValueError(f"{path}: PointCloud2 data has {data.size} bytes, row_step x height is "
                         f"{int(msg.row_step) * int(msg.height)} (width {msg.width}, point_step {step})")
    rows = data[:int(msg.row_step) * int(msg.height)].reshape(int(msg.height), int(msg.row_step))
    rec = np.ascontiguousarray(rows[:, :int(msg.width) * step]).reshape(-1).view(dt)
    low = {nm.lower(): nm for nm in names}
    for a in "xyz":
        if a not in low:
            raise ValueError(f"{path}: PointCloud2 has no {a} field (fields: {', '.join(names)})")
    pts = np.stack([rec[low[a]].astype(np.float64) for a in "xyz"], axis=1)
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    tname = time_field if time_field is not None else next((low[t] for t in POINT_TIME_NAMES if t in low), None)
    if time_field is not None and time_field not in names:
        raise ValueError(f"{path}: PointCloud2 has no field {time_field!r}")
    if tname is None:
        t_ns = add_ns(stamp, np.zeros(n, np.int64), source=path, what="PointCloud2 header stamp")
        src = "header stamp"
    else:
        v = rec[tname]
        if v.ndim != 1:
            raise ValueError(f"{path}: PointCloud2 time field {tname} has count > 1")
        what = f"PointCloud2 time field {tname}"
        if np.issubdtype(v.dtype, np.integer):
            t = integer_ns(v, source=path, what=what)
            absolute = n and int(v.max()) > 10 ** 17
        else:
            t = float_seconds_to_ns(v, source=path, what=what)
            absolute = n and float(np.max(v)) > 1e8
        t_ns = t if absolute else add_ns(stamp, t, source=path, what="PointCloud2 header stamp")
        src = f"field {tname} ({'absolute' if absolute else 'offset from header stamp'})"
    extras = {}
    for key, cands in (("reflectivity", ("reflectivity", "intensity")), ("tag", ("tag",)), ("line", ("line", "ring"))):
        nm = next((low[c] for c in cands if c in low), None)
        if nm is not None:
            if rec[nm].ndim != 1:   # one value a point, as the sensor writes it
                raise ValueError(f"{path}: PointCloud2 field {nm} has count > 1 (one {key} value a point expected)")
            extras[key] = np.clip(rec[nm].astype(np.float64).round(), 0, 255).astype(np.uint8)
    return pts, t_ns, extras, src


def _open(path):
    """An AnyReader on the bag (a ROS 1 bag must end in .bag for rosbags: link it if not)."""
    try:
        reader_class = _reader_class()
    except ImportError:
        raise ValueError(f"{path}: reading ROS bags needs rosbags (Python >= 3.10): pip install rosbags") from None

    p = Path(path)
    tmp = None
    with open(p, "rb") if p.is_file() else open(os.devnull, "rb") as f:
        head = f.read(16)
    ros1 = head.startswith(b"#ROSBAG V2.0\n")
    if p.is_file() and not ros1:
        # A ROS 2 storage file (.db3, .mcap): rosbags reads the bag directory with its metadata.yaml.
        if not (p.parent / "metadata.yaml").exists():
            raise ValueError(f"{path}: a ROS 2 bag file without the bag's metadata.yaml beside it; "
                             f"pass the bag directory")
        p = p.parent
    if ros1 and p.suffix != ".bag":
        tmp = tempfile.TemporaryDirectory()
        link = Path(tmp.name) / (p.name + ".bag")
        os.symlink(p.resolve(), link)
        p = link
    reader = reader_class([p], default_typestore=typestore(ros2=not ros1))
    return reader, tmp


def _choose(path, reader, topic):
    conns = [c for c in reader.connections if _is_custom(c.msgtype) or c.msgtype == POINTCLOUD2]
    if topic is not None:
        pick = [c for c in reader.connections if c.topic == topic]
        if not pick:
            raise ValueError(f"{path}: no topic {topic!r} (topics: {', '.join(sorted({c.topic for c in reader.connections}))})")
        if not all(c in conns for c in pick):
            raise ValueError(f"{path}: topic {topic!r} has type {pick[0].msgtype}, not a point cloud")
        return pick
    if not conns:
        have = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
        raise ValueError(f"{path}: bag holds no point clouds (CustomMsg or PointCloud2); topics: {have}")
    topics = sorted({c.topic for c in conns})
    if len(topics) > 1:
        livox = sorted({c.topic for c in conns if _is_custom(c.msgtype)})
        if len(livox) == 1:
            topics = livox
        else:
            raise ValueError(f"{path}: several point-cloud topics ({', '.join(topics)}); pass topic=")
    return [c for c in conns if c.topic == topics[0]]


def iter_bag(path, *, topic=None, time_field=None, max_messages=None, limits=None):
    """Yield (topic, msgtype, points, time_ns, extras, time source) one message at a time.

    limits: the reading budget (``sprintblur.io.limits``): every decompressed part (a zstd
    file or message, an MCAP or ROS 1 chunk) stops at ``max_bytes``.
    """
    path = os.fspath(path)
    limits = resolve(limits)
    max_messages = options.count("max_messages", max_messages)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    errors = _bag_errors()
    _check_compressed_files(path, limits)
    reader = tmp = None
    try:
        reader, tmp = _open(path)
        with bounded(limits.max_bytes):
            reader.open()
    except DecompressionLimit as e:
        _close(reader, tmp, errors)
        raise ValueError(f"{path}: {e}") from None
    except ValueError as e:
        _close(reader, tmp, errors)
        if str(e).startswith(path):
            raise
        raise ValueError(f"{path}: cannot open the bag ({type(e).__name__}: {e})") from None
    except errors as e:
        _close(reader, tmp, errors)
        raise ValueError(f"{path}: cannot open the bag ({type(e).__name__}: {e})") from None
    try:
        conns = _choose(path, reader, topic)
        messages = reader.messages(connections=conns)
        k = -1
        while True:
            k += 1
            if max_messages is not None and k >= max_messages:
                return
            try:
                with bounded(limits.max_bytes):
                    conn, _, raw = next(messages)
            except StopIteration:
                return
            except DecompressionLimit as e:
                raise ValueError(f"{path}: message {k}: {e}") from None
            except errors as e:   # a damaged bag fails inside rosbags' reader (index, chunk, SQL errors)
                raise ValueError(f"{path}: cannot read message {k} ({type(e).__name__}: {e})") from None
            where = f"{path}: message {k} on {conn.topic}"
            if not isinstance(raw, (bytes, bytearray, memoryview)):   # a ROS 2 row whose data is NULL
                raise ValueError(f"{where}: the message holds no data ({type(raw).__name__})")
            if _is_custom(conn.msgtype):
                got = _custom_fast(raw, reader.is2)
                if got is None:
                    got = _custom_slow(_deserialize(reader, raw, conn.msgtype, where, errors))
                _, timebase, p = got
                pts = np.stack([p[a].astype(np.float64) for a in "xyz"], axis=1)
                t_ns = add_ns(int(timebase), p["offset_time"].astype(np.int64), source=where,
                              what="CustomMsg timebase")
                extras = {k2: p[k2].copy() for k2 in ("reflectivity", "tag", "line")}
                yield conn.topic, conn.msgtype, pts, t_ns, extras, "timebase + offset_time"
            else:
                msg = _deserialize(reader, raw, conn.msgtype, where, errors)
                try:
                    pts, t_ns, extras, src = _cloud2(msg, time_field, path)
                except ValueError as e:
                    raise ValueError(f"{where}: {str(e)[len(path) + 2:] if str(e).startswith(path) else e}") from None
                yield conn.topic, conn.msgtype, pts, t_ns, extras, src
    finally:
        _close(reader, tmp, errors)


def _deserialize(reader, raw, msgtype, where, errors):
    try:
        return reader.deserialize(raw, msgtype)
    except errors as e:   # a message rosbags cannot deserialize
        raise ValueError(f"{where} cannot be decoded ({type(e).__name__}: {e})") from None


def _close(reader, tmp, errors):
    if reader is not None:
        try:
            reader.close()
        except errors:   # closing a damaged bag must not hide the error that got us here
            pass
    if tmp is not None:
        tmp.cleanup()


def read_bag(path, *, topic=None, time_field=None, max_messages=None, limits=None) -> PointRecording:
    """All point-cloud messages of one topic as one PointRecording (message order); limits: the
    reading budget (``sprintblur.io.limits``), decompressed sizes and points."""
    path = os.fspath(path)
    limits = resolve(limits)
    parts, total = [], 0
    for part in iter_bag(path, topic=topic, time_field=time_field, max_messages=max_messages, limits=limits):
        total += len(part[2])
        limits.check_points(path, f"the bag's point clouds (up to message {len(parts)})", total)
        parts.append(part)
    if not parts:
        raise ValueError(f"{path}: the point-cloud topic has no messages")
    topic_name, msgtype = parts[0][0], parts[0][1]
    pts = np.concatenate([p[2] for p in parts])
    t_ns = np.concatenate([p[3] for p in parts])
    extras = {}
    for key in ("reflectivity", "tag", "line"):
        if all(key in p[4] for p in parts):
            extras[key] = np.concatenate([p[4][key] for p in parts])
    origin = int(t_ns.min()) if len(t_ns) else 0
    meta = {"format": "rosbag", "topic": topic_name, "msgtype": msgtype, "n_messages": len(parts),
            "message_sizes": np.array([len(p[2]) for p in parts]), "time_origin_ns": origin,
            "time_source": parts[0][5]}
    if max_messages is not None:
        meta["limited_to_max_messages"] = int(max_messages)
    return PointRecording(pts, seconds_since(t_ns, origin, source=path), time_ns=t_ns, device={"type": "livox" if
                          _is_custom(msgtype) else "unknown"}, metadata=meta, **extras)


def iter_bag_recordings(path, *, topic=None, time_field=None, chunk_messages: int = 10, limits=None):
    """Yield PointRecordings of ``chunk_messages`` messages each, one message in memory at a time
    beyond the chunk. Times count from the first message's earliest point."""
    chunk_messages = options.count("chunk_messages", chunk_messages, allow_none=False, minimum=1)
    limits = resolve(limits)
    origin, buf = None, []

    def emit(parts):
        t_ns = np.concatenate([p[3] for p in parts])
        extras = {k: np.concatenate([p[4][k] for p in parts]) for k in ("reflectivity", "tag", "line")
                  if all(k in p[4] for p in parts)}
        return PointRecording(np.concatenate([p[2] for p in parts]), seconds_since(t_ns, origin, source=path), time_ns=t_ns,
                              metadata={"format": "rosbag", "topic": parts[0][0], "msgtype": parts[0][1],
                                        "time_origin_ns": origin, "time_source": parts[0][5]}, **extras)

    for part in iter_bag(path, topic=topic, time_field=time_field, limits=limits):
        if origin is None:
            origin = int(part[3].min()) if len(part[3]) else 0
        buf.append(part)
        if len(buf) == chunk_messages:
            yield emit(buf)
            buf = []
    if buf:
        yield emit(buf)
