"""Reading Livox LVX2 v2.0 files (Livox Viewer 2: Mid-360, HAP) into a PointRecording.

The layouts are those of ``records`` (``LVX2_*``, and the public, private and frame
headers shared with v1.1).

LVX2 stores no per-point time either; point i of a package is put at
``timestamp + i * interval`` with the interval from the device's point rate (Mid-360
200,000 pts/s -> 5,000 ns; HAP 452,000 pts/s -> 2,212 ns), or ``point_interval_ns`` if given.
Memory-mapped and decoded in blocks like the v1.1 reader (``reader``), with its file and error helpers.
"""
from __future__ import annotations

import numpy as np

from .. import options
from ..limits import resolve
from ..recording import PointRecording
from .reader import _cut, _err, _File, walk_frames
from .records import (FRAME_HEADER, LVX2_DEVICE_INFO as DEVICE_INFO, LVX2_DEVICE_TYPES as DEVICE_TYPES,
                      LVX2_MAX_PACKAGE_POINTS as MAX_PACKAGE_POINTS, LVX2_PACKAGE_HEADER_DTYPE as PACKAGE_HEADER_DTYPE,
                      LVX2_POINT_DTYPES as POINT_DTYPES, LVX2_POINT_INTERVAL_NS as POINT_INTERVAL_NS, MAGIC,
                      MAX_DEVICES, PRIVATE_HEADER, PUBLIC_HEADER, SIGNATURE)

_DT_OFF = PACKAGE_HEADER_DTYPE.fields["data_type"][1]
_LEN_OFF = PACKAGE_HEADER_DTYPE.fields["length"][1]
DECODE_BLOCK = 4096


def _u32(buf, pos):
    return int(buf[pos:pos + 4].view("<u4")[0])


def _frame_packages(f, start, end, allow_truncated):
    h = PACKAGE_HEADER_DTYPE.itemsize
    if start == end:
        return np.zeros(0, np.int64), False
    if start + h <= end:
        length = _u32(f.buf, start + _LEN_OFF)
        s = h + length
        if length and (end - start) % s == 0:
            off = start + s * np.arange((end - start) // s, dtype=np.int64)
            same_type = (f.buf[start + _DT_OFF:end:s] == f.buf[start + _DT_OFF]).all()
            lens = np.ascontiguousarray(f.rows(off + _LEN_OFF, 4)).view("<u4").reshape(-1)
            if same_type and (lens == length).all():
                return off, False
    offsets, pos = [], start
    while pos < end:
        if pos + h > end:
            if allow_truncated:
                return np.array(offsets, np.int64), True
            raise _err(f.path, f"truncated package header at byte {pos}")
        length = _u32(f.buf, pos + _LEN_OFF)
        if pos + h + length > end:
            if allow_truncated:
                return np.array(offsets, np.int64), True
            raise _err(f.path, f"truncated package at byte {pos}: length {length} runs past its frame "
                               f"({end - pos - h} bytes left)")
        offsets.append(pos)
        pos += h + length
    return np.array(offsets, np.int64), False


def _index(f, allow_truncated):
    path = f.path
    if f.size < PUBLIC_HEADER.size + PRIVATE_HEADER.size:
        raise _err(path, f"too short for an LVX2 file ({f.size} bytes)")
    sig, v0, v1, v2, v3, magic = PUBLIC_HEADER.unpack_from(f.mm, 0)
    if not sig.startswith(SIGNATURE) or sig[len(SIGNATURE):].strip(b"\0"):
        raise _err(path, f"not an LVX2 file (signature {sig!r})")
    if magic != MAGIC:
        raise _err(path, f"bad LVX2 magic 0x{magic:08X} (expected 0x{MAGIC:08X})")
    if v0 != 2:
        raise _err(path, f"LVX version {v0}.{v1}.{v2}.{v3} is not LVX2")
    frame_ms, count = PRIVATE_HEADER.unpack_from(f.mm, PUBLIC_HEADER.size)
    if count > MAX_DEVICES:
        raise _err(path, f"absurd device count {count}")
    pos = PUBLIC_HEADER.size + PRIVATE_HEADER.size
    devices = []
    for i in range(count):
        if pos + DEVICE_INFO.size > f.size:
            raise _err(path, f"truncated device info {i} at byte {pos}")
        sn, hub, lidar_id, lidar_type, dtype, ext, *pose = DEVICE_INFO.unpack_from(f.mm, pos)
        devices.append({"lidar_id": lidar_id, "lidar_type": lidar_type, "type_code": dtype,
                        "type": DEVICE_TYPES.get(dtype, f"unknown ({dtype})"),
                        "serial": sn.split(b"\0", 1)[0].decode("ascii", "replace"),
                        "hub_serial": hub.split(b"\0", 1)[0].decode("ascii", "replace"),
                        "extrinsics": {"enabled": bool(ext),
                                       **dict(zip(("roll", "pitch", "yaw", "x", "y", "z"), map(float, pose)))}})
        pos += DEVICE_INFO.size
    frames, _, first, offsets, truncated = walk_frames(
        f, pos, FRAME_HEADER, lambda a, b, cut_ok: _frame_packages(f, a, b, cut_ok), allow_truncated)
    off = np.concatenate(offsets) if offsets else np.zeros(0, np.int64)
    h = PACKAGE_HEADER_DTYPE.itemsize
    hdr = np.ascontiguousarray(f.rows(off, h)).view(PACKAGE_HEADER_DTYPE).reshape(-1)
    for name, test, what in (("data_type", lambda v: ~np.isin(v, list(POINT_DTYPES)), "unknown point data type"),):
        bad = test(hdr[name])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise _err(path, f"{what} {int(hdr[name][i])} in the package at byte {int(off[i])}")
    sizes = np.array([0, POINT_DTYPES[1][0].itemsize, POINT_DTYPES[2][0].itemsize])[hdr["data_type"]]
    bad = (hdr["length"] % np.maximum(sizes, 1) != 0) | (hdr["length"] // np.maximum(sizes, 1) > MAX_PACKAGE_POINTS)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _err(path, f"package at byte {int(off[i])}: length {int(hdr['length'][i])} is no whole number of "
                         f"type-{int(hdr['data_type'][i])} points of {int(sizes[i])} bytes, or absurd")
    known = np.array([d["lidar_id"] for d in devices], np.int64)
    bad = ~np.isin(hdr["lidar_id"].astype(np.int64), known)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _err(path, f"package at byte {int(off[i])} is from lidar {int(hdr['lidar_id'][i])}, "
                         f"which the file does not list")
    if (hdr["timestamp"] > np.iinfo(np.int64).max).any():
        raise _err(path, "package timestamp does not fit in int64 ns")
    return dict(version=(v0, v1, v2, v3), frame_ms=int(frame_ms), devices=devices, frames=np.array(frames, np.uint64),
                first=np.array(first, np.int64), offset=off, hdr=hdr, truncated=truncated)


_SIZES = np.array([0, POINT_DTYPES[1][0].itemsize, POINT_DTYPES[2][0].itemsize])


def _decode(f, ix, sel, origin, point_interval_ns, limits) -> PointRecording:
    """Decode the packages ``sel`` (indices in file order) into one recording."""
    path = f.path
    hdr, off = ix["hdr"], ix["offset"]
    ns = hdr["timestamp"].astype(np.int64)
    counts = (hdr["length"][sel] // _SIZES[hdr["data_type"][sel]]).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    n = int(starts[-1])
    # No point budget: every point is a record the file holds (see reader._decode).
    points = np.empty((n, 3), np.float64)
    time_ns = np.empty(n, np.int64)
    refl = np.empty(n, np.uint8)
    tag = np.empty(n, np.uint8)
    by_id = {d["lidar_id"]: d["type_code"] for d in ix["devices"]}
    h = PACKAGE_HEADER_DTYPE.itemsize
    # Packages of one data type and length decode together, in blocks.
    keys = hdr["data_type"][sel].astype(np.int64) * (1 << 33) + hdr["length"][sel].astype(np.int64)
    for key in np.unique(keys):
        group = np.flatnonzero(keys == key)
        d, length = int(key >> 33), int(key & ((1 << 33) - 1))
        dt, scale = POINT_DTYPES[d]
        m = length // dt.itemsize
        for b in range(0, len(group), DECODE_BLOCK):
            g = group[b:b + DECODE_BLOCK]
            pk = sel[g]
            recs = np.ascontiguousarray(f.rows(off[pk] + h, length)).view(dt).reshape(len(g), m)
            if g[-1] - g[0] + 1 == len(g):   # consecutive packages: one slice of the output
                dst = slice(int(starts[g[0]]), int(starts[g[-1]]) + m)
            else:
                dst = (starts[g][:, None] + np.arange(m)).reshape(-1)
            points[dst] = np.stack([recs[a].astype(np.float64) * scale for a in "xyz"], axis=-1).reshape(-1, 3)
            refl[dst] = recs["reflectivity"].reshape(-1)
            tag[dst] = recs["tag"].reshape(-1)
            if point_interval_ns is not None:
                step = np.full(len(g), int(point_interval_ns), np.int64)
            else:
                types = [by_id[int(i)] for i in hdr["lidar_id"][pk]]
                missing = [t for t in set(types) if t not in POINT_INTERVAL_NS]
                if missing:
                    raise _err(path, f"no known point interval for device type {missing[0]}; pass point_interval_ns")
                step = np.array([POINT_INTERVAL_NS[t] for t in types], np.int64)
            # Checked before adding: the last point's time must still be an int64.
            last = int(ns[pk].max()) + (m - 1) * int(step.max()) if m else 0
            if last > np.iinfo(np.int64).max:
                raise _err(path, f"package timestamp {int(ns[pk].max())} ns plus {m - 1} point intervals of "
                                 f"{int(step.max())} ns passes 2**63 ns (int64); a damaged timestamp?")
            time_ns[dst] = (ns[pk][:, None] + np.arange(m) * step[:, None]).reshape(-1)
    devices = ix["devices"]
    return PointRecording(points, (time_ns - origin) * 1e-9, time_ns=time_ns, reflectivity=refl, tag=tag,
                          device=dict(devices[0]) if len(devices) == 1 else {"type": "multiple", "devices": devices},
                          metadata={"format": "lvx2", "version": ".".join(map(str, ix["version"])),
                                    "frame_duration_ms": ix["frame_ms"], "time_origin_ns": origin,
                                    "time_source": "package timestamp + index x point interval of the device",
                                    "devices": devices, "n_packages": int(len(sel)), "truncated": ix["truncated"]})


def read_lvx2(path, *, point_interval_ns=None, time_window=None, max_points=None,
              allow_truncated=False, limits=None) -> PointRecording:
    """Read an LVX2 file; options as ``read_lvx``."""
    limits = resolve(limits)
    point_interval_ns = options.interval_ns(point_interval_ns)
    time_window = options.time_window(time_window)
    max_points = options.count("max_points", max_points)
    with _File(path) as f:
        ix = _index(f, allow_truncated)
        hdr = ix["hdr"]
        ns = hdr["timestamp"].astype(np.int64)
        origin = int(ns.min()) if len(ns) else 0
        sel = np.arange(len(ix["offset"]))
        if time_window is not None:
            rel = (ns - origin) * 1e-9
            sel = sel[(rel <= time_window[1]) & (rel >= time_window[0] - 0.01)]
        if max_points is not None:
            counts = (hdr["length"][sel] // _SIZES[hdr["data_type"][sel]]).astype(np.int64)
            sel = sel[:np.searchsorted(np.cumsum(counts), int(max_points)) + 1]
        rec = _decode(f, ix, sel, origin, point_interval_ns, limits)
    return _cut(rec, time_window, max_points)


def iter_lvx2(path, *, chunk_frames: int = 20, point_interval_ns=None, allow_truncated=False, limits=None):
    """Yield the recording ``chunk_frames`` LVX2 frames at a time (times share one origin)."""
    chunk_frames = options.count("chunk_frames", chunk_frames, allow_none=False, minimum=1)
    point_interval_ns = options.interval_ns(point_interval_ns)
    limits = resolve(limits)
    with _File(path) as f:
        ix = _index(f, allow_truncated)
        f.release()   # see iter_lvx: the pages read so far go, the file's memory stays bounded
        ns = ix["hdr"]["timestamp"].astype(np.int64)
        origin = int(ns.min()) if len(ns) else 0
        first = ix["first"]
        for a in range(0, len(first) - 1, chunk_frames):
            b = min(a + chunk_frames, len(first) - 1)
            chunk = _decode(f, ix, np.arange(first[a], first[b]), origin, point_interval_ns, limits)
            f.release()
            yield chunk
