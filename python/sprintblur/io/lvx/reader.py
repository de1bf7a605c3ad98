"""The LVX v1.1 reader (and the older v0 layout), into a PointRecording.

The file is memory-mapped, never read whole. A first pass walks the frame headers and finds
every package (a frame whose packages all have one data type is checked with one strided
look at the map instead of a loop); a second pass decodes the packages of each data type
in blocks straight from the map into preallocated output arrays, so the file's points exist
once, in their decoded form. ``iter_lvx`` yields the recording a few frames at a time. The
layouts are those of ``records``.

Everything malformed is refused with a ValueError naming the file, the problem and the byte
offset: bad signature or magic, unknown version, truncated headers, frames whose offsets do
not chain or point past the end, packages crossing their frame, unknown data or timestamp
types, packages of a device the file does not list, point times past int64.
"""
from __future__ import annotations

import mmap
import os
from dataclasses import dataclass

import numpy as np

from .. import livox_points as lp
from .. import options
from ..limits import resolve
from ..recording import PointRecording
from .records import (DEVICE_INFO, DEVICE_INFO_V0, FRAME_HEADER, FRAME_HEADER_V0, MAGIC, MAX_DEVICES,
                      PRIVATE_HEADER, PUBLIC_HEADER, SIGNATURE)

# Layouts by generation: 1 for v1.1, 0 for v0.
_DEVICE_INFO = {1: DEVICE_INFO, 0: DEVICE_INFO_V0}
_FRAME_HEADER = {1: FRAME_HEADER, 0: FRAME_HEADER_V0}
DECODE_BLOCK = 4096       # packages decoded at once (bounds temporary memory to tens of MB)


def _cstr(b: bytes) -> str:
    return b.split(b"\0", 1)[0].decode("ascii", errors="replace")


@dataclass
class LvxIndex:
    """What the first pass found: headers, devices and one row a package."""

    path: str
    version: tuple
    generation: int                  # 1 for v1.1, 0 for the v0 layout
    frame_duration_ms: int
    devices: list                    # dicts
    frame_index: np.ndarray          # (F,) as stored
    frame_offset: np.ndarray         # (F,) file position of each frame header
    frame_first_package: np.ndarray  # (F + 1,) package ranges of the frames
    package_offset: np.ndarray       # (P,) file position of each package header
    package_header: np.ndarray       # (P,) structured, lp.PACKAGE_HEADER_DTYPE
    package_ns: np.ndarray           # (P,) int64 package timestamps
    truncated: bool = False          # the last frame was cut short and only its whole packages kept

    @property
    def data_type(self):
        return self.package_header["data_type"]


class _File:
    """A read-only memory map (an empty file gets an empty buffer)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.size = os.path.getsize(self.path)
        self._f = open(self.path, "rb")
        self.mm = mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ) if self.size else b""
        self.buf = np.frombuffer(self.mm, dtype=np.uint8) if self.size else np.zeros(0, np.uint8)

    def rows(self, offsets, width: int) -> np.ndarray:
        """Copy ``width`` bytes at each of ``offsets`` into a (len(offsets), width) array.

        A sliding-window view of the map picks the rows, so no index array of every byte is built.
        """
        offsets = np.asarray(offsets, dtype=np.int64)
        if len(offsets) == 0 or width == 0:
            return np.zeros((len(offsets), width), np.uint8)
        if offsets.min() < 0 or offsets.max() + width > self.size:
            raise ValueError(f"{self.path}: read past the end of the file")
        return np.lib.stride_tricks.sliding_window_view(self.buf, width)[offsets]

    def release(self, upto=None) -> None:
        """Let the pages of the map before byte ``upto`` (default: all) go: a map's touched pages
        count as this process's memory, so reading a long file piece by piece would otherwise
        hold the whole file. The file is unchanged and later reads page it in again."""
        advise = getattr(self.mm, "madvise", None)
        dontneed = getattr(mmap, "MADV_DONTNEED", None)
        if not self.size or advise is None or dontneed is None:
            return
        end = self.size if upto is None else min(int(upto), self.size)
        end -= end % mmap.PAGESIZE if end < self.size else 0
        if end > 0:
            advise(dontneed, 0, end)

    def close(self):
        self.buf = None
        if self.size:
            try:
                self.mm.close()
            except BufferError:     # decoded arrays are copies, but a caller may hold a view
                pass
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _err(path, msg):
    return ValueError(f"{path}: {msg}")


def _devices(f, gen, count, pos):
    st = _DEVICE_INFO[gen]
    devices = []
    for i in range(count):
        if pos + st.size > f.size:
            raise _err(f.path, f"truncated device info {i} at byte {pos} (file has {f.size} bytes)")
        v = st.unpack_from(f.mm, pos)
        if gen == 1:
            sn, hub, idx, dtype, ext, *pose = v
        else:
            (sn, hub, idx, dtype, *pose), ext = v, None
        devices.append({"device_index": idx, "type_code": dtype, "type": lp.DEVICE_TYPES.get(dtype, f"unknown ({dtype})"),
                        "serial": _cstr(sn), "hub_serial": _cstr(hub),
                        "extrinsics": {"enabled": None if ext is None else bool(ext),
                                       **dict(zip(("roll", "pitch", "yaw", "x", "y", "z"), map(float, pose)))}})
        pos += st.size
    return devices, pos


def _frame_packages(f, gen, start, end, allow_truncated):
    """Package offsets in [start, end); returns (offsets, cut) where cut means a partial package at the end."""
    if start == end:
        return np.zeros(0, np.int64), False
    if start + lp.PACKAGE_HEADER_DTYPE.itemsize > end:
        if allow_truncated:
            return np.zeros(0, np.int64), True
        raise _err(f.path, f"truncated package header at byte {start}")
    d0 = int(f.buf[start + lp.DATA_TYPE_OFFSET])
    if d0 in lp.RECORD_LAYOUTS[gen]:
        s = lp.package_size(d0, gen)
        if (end - start) % s == 0 and (f.buf[start + lp.DATA_TYPE_OFFSET:end:s] == d0).all():
            return start + s * np.arange((end - start) // s, dtype=np.int64), False
    offsets, pos = [], start
    while pos < end:
        if pos + lp.PACKAGE_HEADER_DTYPE.itemsize > end:
            if allow_truncated:
                return np.array(offsets, np.int64), True
            raise _err(f.path, f"truncated package header at byte {pos}")
        d = int(f.buf[pos + lp.DATA_TYPE_OFFSET])
        if d not in lp.RECORD_LAYOUTS[gen]:
            raise _err(f.path, f"unknown point data type {d} in the package at byte {pos}")
        s = lp.package_size(d, gen)
        if pos + s > end:
            if allow_truncated:
                return np.array(offsets, np.int64), True
            raise _err(f.path, f"truncated package at byte {pos}: data type {d} needs {s} bytes, "
                               f"{end - pos} left in its frame")
        offsets.append(pos)
        pos += s
    return np.array(offsets, np.int64), False


def walk_frames(f, pos, frame_header, packages, allow_truncated):
    """The frames of an LVX v1.1, v0 or LVX2 file from byte ``pos`` on: each frame header is checked
    against where it stands and where the next one starts, and ``packages(start, end, cut_ok)``
    splits its body into package offsets (and whether the last one was cut). Returns the frame
    indices, frame offsets, the first package of every frame (and the total), the package offsets
    a frame and whether the file ends inside a frame (only with ``allow_truncated``)."""
    path = f.path
    fh = frame_header
    frame_index, frame_offset, first, offsets = [], [], [0], []
    truncated = False
    while pos < f.size:
        if pos + fh.size > f.size:
            if allow_truncated:
                truncated = True
                break
            raise _err(path, f"truncated frame header at byte {pos}")
        cur, nxt, idx, *cnt = fh.unpack_from(f.mm, pos)
        if cur != pos:
            raise _err(path, f"frame header at byte {pos} gives current_offset {cur}")
        if nxt == 0:                     # some writers mark the last frame with 0
            nxt = f.size
        if nxt < pos + fh.size:
            raise _err(path, f"frame at byte {pos}: next_offset {nxt} does not move forward")
        cut = False
        if nxt > f.size:
            if not allow_truncated:
                raise _err(path, f"frame at byte {pos}: next_offset {nxt} is past the end of the file "
                                 f"({f.size} bytes; truncated file?)")
            nxt, cut = f.size, True
        off, partial = packages(pos + fh.size, nxt, allow_truncated)
        if cnt and not (cut or partial) and cnt[0] != len(off):    # v0 frame headers count their packages
            raise _err(path, f"frame at byte {pos} announces {cnt[0]} packages but holds {len(off)}")
        frame_index.append(idx)
        frame_offset.append(pos)
        offsets.append(off)
        first.append(first[-1] + len(off))
        if cut or partial:
            truncated = True
            break
        pos = nxt
    return frame_index, frame_offset, first, offsets, truncated


def _index(f, allow_truncated=False) -> LvxIndex:
    path = f.path
    if f.size < PUBLIC_HEADER.size:
        raise _err(path, f"too short for an LVX file ({f.size} bytes, the header alone is 24)")
    sig, v0, v1, v2, v3, magic = PUBLIC_HEADER.unpack_from(f.mm, 0)
    if not sig.startswith(SIGNATURE) or sig[len(SIGNATURE):].strip(b"\0"):
        raise _err(path, f"not an LVX file (signature {sig!r})")
    if magic != MAGIC:
        raise _err(path, f"bad LVX magic 0x{magic:08X} (expected 0x{MAGIC:08X})")
    if v0 == 2:
        raise _err(path, "LVX2 file; read it with sprintblur.io.lvx.read_lvx2")
    if (v0, v1) == (1, 1):
        gen = 1
    elif (v0, v1) == (1, 0):
        gen = 0
    else:
        raise _err(path, f"unsupported LVX version {v0}.{v1}.{v2}.{v3}")
    pos = PUBLIC_HEADER.size
    if gen == 1:
        if pos + PRIVATE_HEADER.size > f.size:
            raise _err(path, "truncated private header")
        frame_ms, count = PRIVATE_HEADER.unpack_from(f.mm, pos)
        pos += PRIVATE_HEADER.size
        if frame_ms == 0:
            raise _err(path, "frame duration 0 ms in the private header")
    else:
        if pos + 1 > f.size:
            raise _err(path, "truncated private header")
        frame_ms, count = 50, f.mm[pos]
        pos += 1
    if count > MAX_DEVICES:
        raise _err(path, f"absurd device count {count}")
    devices, pos = _devices(f, gen, count, pos)
    frame_index, frame_offset, first, offsets, truncated = walk_frames(
        f, pos, _FRAME_HEADER[gen], lambda a, b, cut_ok: _frame_packages(f, gen, a, b, cut_ok), allow_truncated)
    package_offset = np.concatenate(offsets) if offsets else np.zeros(0, np.int64)
    hsize = lp.PACKAGE_HEADER_DTYPE.itemsize
    raw = f.rows(package_offset, hsize)
    hdr = np.ascontiguousarray(raw).view(lp.PACKAGE_HEADER_DTYPE).reshape(-1)
    known = np.array([d["device_index"] for d in devices], dtype=np.int64)
    bad = ~np.isin(hdr["device_index"], known)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _err(path, f"package at byte {int(package_offset[i])} is from device {int(hdr['device_index'][i])}, "
                         f"which the file does not list")
    try:
        ns = lp.decode_timestamps(hdr["timestamp_type"], hdr["timestamp"])
    except ValueError as e:
        raise _err(path, str(e)) from None
    return LvxIndex(path, (v0, v1, v2, v3), gen, int(frame_ms), devices, np.array(frame_index, np.uint64),
                    np.array(frame_offset, np.int64), np.array(first, np.int64), package_offset, hdr, ns, truncated)


def index_lvx(path, allow_truncated: bool = False) -> LvxIndex:
    """Headers, devices and the package table of an LVX file, without decoding points."""
    with _File(path) as f:
        return _index(f, allow_truncated)


def _intervals(index: LvxIndex, sel, override):
    """Record spacing (ns) of each selected package, by its device's type."""
    if override is not None:
        return np.full(len(sel), int(override), np.int64)
    by_index = {d["device_index"]: d["type_code"] for d in index.devices}
    dev = index.package_header["device_index"][sel]
    out = np.empty(len(sel), np.int64)
    for di in np.unique(dev):
        try:
            out[dev == di] = lp.point_interval_ns(by_index[int(di)])
        except ValueError as e:
            raise _err(index.path, str(e)) from None
    return out


def _points_per_package(gen):
    return np.array([0 if d == lp.IMU_DATA_TYPE else lp.record_layout(d, gen)[1] * lp.RETURNS[d]
                     for d in range(9)], np.int64)


def _decode(f, index: LvxIndex, packages, origin_ns, point_interval_ns, imu=True, limits=None) -> PointRecording:
    """Decode the given packages (indices into the index, in file order)."""
    gen = index.generation
    hdr = index.package_header[packages]
    types = hdr["data_type"].astype(np.int64)
    counts = _points_per_package(gen)[types]
    starts = np.concatenate([[0], np.cumsum(counts)])
    n = int(starts[-1])
    # No point budget here: every point is a record the file holds (14 bytes or more each), so
    # the result grows with the file itself, and a long recording is read whole as the user asked.
    points = np.empty((n, 3), np.float64)
    time_ns = np.empty(n, np.int64)
    refl = np.empty(n, np.uint8)
    tag = np.empty(n, np.uint8)
    ret = np.empty(n, np.uint8)
    dev = np.empty(n, np.uint8)
    imu_parts = []
    hsize = lp.PACKAGE_HEADER_DTYPE.itemsize
    for d in np.unique(types):
        d = int(d)
        dt, r = lp.record_layout(d, gen)
        sel_all = np.flatnonzero(types == d)
        for b in range(0, len(sel_all), DECODE_BLOCK):
            sel = sel_all[b:b + DECODE_BLOCK]
            pk = packages[sel]
            raw = f.rows(index.package_offset[pk] + hsize, r * dt.itemsize)
            recs = np.ascontiguousarray(raw).view(dt).reshape(len(sel), r)
            if d == lp.IMU_DATA_TYPE:
                if imu:
                    imu_parts.append(lp.decode_imu(recs, index.package_ns[pk]))
                continue
            out = lp.decode_records(recs, d, gen)
            k = lp.RETURNS[d]
            if sel[-1] - sel[0] + 1 == len(sel):   # consecutive packages: one slice of the output
                dst = slice(int(starts[sel[0]]), int(starts[sel[-1]]) + r * k)
            else:
                dst = (starts[sel][:, None] + np.arange(r * k)).reshape(-1)
            points[dst] = out["points"]
            refl[dst] = out["reflectivity"]
            tag[dst] = out["tag"]
            ret[dst] = out["return_index"]
            try:
                time_ns[dst] = lp.point_times_ns(index.package_ns[pk], r, k, _intervals(index, pk, point_interval_ns))
            except ValueError as e:
                raise _err(index.path, str(e)) from None
            dev[dst] = np.repeat(index.package_header["device_index"][pk], r * k)
    times = (time_ns - origin_ns) * 1e-9
    frames_of = np.searchsorted(index.frame_first_package, packages, side="right") - 1
    meta = {"format": "lvx", "version": ".".join(map(str, index.version)),
            "layout": "v1.1" if gen == 1 else "v0", "frame_duration_ms": index.frame_duration_ms,
            "time_origin_ns": int(origin_ns), "time_source": "package timestamp + record index x point interval",
            "devices": index.devices, "n_packages": int(len(packages)),
            "data_types": sorted({int(t) for t in np.unique(types)}),
            "lvx_frames": np.unique(index.frame_index[frames_of]) if len(packages) else np.zeros(0, np.uint64),
            "truncated": index.truncated}
    if len({d["device_index"] for d in index.devices}) > 1:
        meta["device_index"] = dev
    if imu:
        meta["imu"] = np.concatenate(imu_parts) if imu_parts else None
    device = dict(index.devices[0]) if index.devices else {}
    if len(index.devices) > 1:
        device = {"type": "multiple", "devices": index.devices}
    multi = bool(ret.any())
    return PointRecording(points, times, time_ns=time_ns, reflectivity=refl, tag=tag,
                          return_index=ret if multi else None, device=device, metadata=meta)


def _origin(index: LvxIndex) -> int:
    pts = index.data_type != lp.IMU_DATA_TYPE
    ns = index.package_ns[pts] if pts.any() else index.package_ns
    return int(ns.min()) if len(ns) else 0


def _select(index: LvxIndex, origin, time_window):
    sel = np.arange(len(index.package_offset))
    if time_window is not None:
        t0, t1 = time_window
        # Whole packages whose time span can reach the window; points are cut exactly afterwards.
        rel = (index.package_ns - origin) * 1e-9
        sel = sel[(rel <= t1) & (rel >= t0 - 0.005)]
    return sel


def _cut(rec: PointRecording, time_window, max_points):
    if time_window is not None:
        t0, t1 = time_window
        rec = rec.subset((rec.times >= t0) & (rec.times < t1))
        rec.metadata["time_window"] = (float(t0), float(t1))
    if max_points is not None and len(rec) > max_points:
        rec = rec.subset(slice(0, int(max_points)))
        rec.metadata["limited_to_max_points"] = int(max_points)
    return rec


def read_lvx(path, *, point_interval_ns=None, time_window=None, max_points=None, imu=True,
             allow_truncated=False, limits=None) -> PointRecording:
    """Read an LVX v1.1 (or v0) file.

    point_interval_ns: override the record spacing of the device type (4,167 ns Tele-15 /
    Horizon / Avia, 10,000 ns Mid-40 / Mid-70). time_window: (t0, t1) seconds from the first
    package; only the packages that reach it are decoded. max_points: stop after that many
    points (recorded in metadata). imu: keep IMU samples (type 6) as ``metadata["imu"]``.
    allow_truncated: keep the whole packages of a cut-off last frame instead of refusing;
    ``metadata["truncated"]`` then says so. limits: the reading budget (``sprintblur.io.limits``).
    """
    limits = resolve(limits)
    point_interval_ns = options.interval_ns(point_interval_ns)
    time_window = options.time_window(time_window)
    max_points = options.count("max_points", max_points)
    with _File(path) as f:
        index = _index(f, allow_truncated)
        origin = _origin(index)
        sel = _select(index, origin, time_window)
        if max_points is not None:
            per = _points_per_package(index.generation)
            need = np.searchsorted(np.cumsum(per[index.data_type[sel]]), int(max_points)) + 1
            sel = sel[:need]
        rec = _decode(f, index, sel, origin, point_interval_ns, imu, limits)
    return _cut(rec, time_window, max_points)


def iter_lvx(path, *, chunk_frames: int = 20, point_interval_ns=None, imu=True, allow_truncated=False,
             limits=None):
    """Yield the recording ``chunk_frames`` LVX frames at a time (times share one origin).

    The whole file is indexed first (and so refused before anything is yielded if malformed);
    the point budget of ``limits`` applies to each chunk.
    """
    chunk_frames = options.count("chunk_frames", chunk_frames, allow_none=False, minimum=1)
    point_interval_ns = options.interval_ns(point_interval_ns)
    limits = resolve(limits)
    with _File(path) as f:
        index = _index(f, allow_truncated)
        f.release()   # the index touched every package header: every page
        origin = _origin(index)
        first = index.frame_first_package
        for a in range(0, len(first) - 1, chunk_frames):
            b = min(a + chunk_frames, len(first) - 1)
            chunk = _decode(f, index, np.arange(first[a], first[b]), origin, point_interval_ns, imu, limits)
            f.release(index.package_offset[first[b]] if first[b] < len(index.package_offset) else None)
            yield chunk


def iter_lvx_packets(path):
    """(packet bytes without the device index, timestamp ns, devices) of an LVX v1.1 file in file
    order: the Livox SDK data packets it recorded (a last frame cut short, as a recording that was
    killed leaves it, gives its whole packages)."""
    index = index_lvx(path, allow_truncated=True)
    if index.generation != 1:
        raise ValueError(f"{path}: only LVX v1.1 packages are Livox SDK v1 data packets")
    if len(index.package_offset) == 0:
        return
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        for off, dt, ns in zip(index.package_offset.tolist(), index.package_header["data_type"].tolist(),
                               index.package_ns.tolist()):
            yield mm[off + 1:off + lp.package_size(dt)], ns, index.devices
