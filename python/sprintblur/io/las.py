"""LAS and LAZ point clouds through laspy: reading (whole or in chunks) and writing.

Coordinates are the scaled x, y, z; the time is GPS time (seconds, as stored). Intensity
becomes the reflectivity when it fits a byte (Livox Viewer's LAS export stores the
reflectivity there), ``return_number - 1`` the return index. Extra-bytes dimensions named
tag, line and frame (as the writer here stores them) are read back. LAZ needs the lazrs
backend (``pip install lazrs``); once that backend has panicked on a damaged file in a process, the
process decodes later LAZ files in a worker process (see "after a panic" below).
"""
from __future__ import annotations

import contextlib
import json
import os
import struct
import threading

import numpy as np

from . import options
from .limits import Limits, resolve
from .recording import OPTIONAL_FIELDS, PointRecording

MAX_POINTS = 1 << 36
MAX_CHUNK_POINTS = 1 << 22


def _errors(laspy):
    """What laspy and its LAZ backend raise on a damaged file (header values it trusts, a broken
    LAZ stream); translated into ValueError at this module's boundary."""
    errs = [laspy.errors.LaspyException, OverflowError, ZeroDivisionError, MemoryError, struct.error, EOFError,
            OSError, IndexError, KeyError, UnicodeDecodeError, TypeError]
    try:
        import lazrs
        errs.append(lazrs.LazrsError)
    except ImportError:  # pragma: no cover - LAZ support is optional
        pass
    return tuple(errs)


def _is_backend_panic(e: BaseException) -> bool:
    """A Rust panic inside the LAZ backend (lazrs) on damaged data: pyo3 raises it as
    ``pyo3_runtime.PanicException``, a BaseException that no public module exports."""
    t = type(e)
    return t.__name__ == "PanicException" and t.__module__ == "pyo3_runtime"


def _laspy():
    try:
        import laspy
    except ImportError:  # pragma: no cover - laspy is a dependency
        raise ValueError("reading LAS needs laspy: pip install laspy") from None
    return laspy


def _is_laz(path, header=None):
    if header is not None:
        return bool(header.are_points_compressed)
    return os.fspath(path).lower().endswith(".laz")


def _laz_backend(laspy, path):
    """The single-threaded LAZ backend: the parallel one sizes its buffers from damaged chunk data
    (2 GB for a 1.7 KB file) where the sequential one reads the same file in 50 MB; and the chain
    brings its own threads."""
    if laspy.LazBackend.Lazrs.is_available():
        return laspy.LazBackend.Lazrs
    return None


def _check_laz(laspy, path):
    if not laspy.LazBackend.detect_available():
        raise ValueError(f"{path}: LAZ (compressed LAS) needs a LAZ backend: pip install lazrs")


def _to_recording(path, pts, header, extra_meta) -> PointRecording:
    dims = set(pts.point_format.dimension_names)
    n = len(pts)
    points = np.empty((n, 3), np.float64)
    points[:, 0], points[:, 1], points[:, 2] = pts.x, pts.y, pts.z
    meta = {"format": "laz" if header.are_points_compressed else "las", "las_version": str(header.version),
            "point_format": int(pts.point_format.id), "scales": header.scales.tolist(),
            "offsets": header.offsets.tolist(), **extra_meta}
    if "gps_time" in dims:
        times = np.asarray(pts.gps_time, dtype=np.float64)
        meta["time_source"] = "gps_time (s)"
    else:
        times = np.zeros(n)
        meta["time_source"] = None
    opt = {}
    inten = np.asarray(pts.intensity)
    if n and inten.max() > 255:
        meta["intensity"] = inten        # 16-bit intensity: kept whole, reflectivity left out
    else:
        opt["reflectivity"] = inten
    if "return_number" in dims and "number_of_returns" in dims and n and np.asarray(pts.number_of_returns).max() > 1:
        opt["return_index"] = np.asarray(pts.return_number).astype(np.int64) - 1
    for name in ("tag", "line"):
        if name in dims:
            opt[name] = np.asarray(pts[name])
    if "frame" in dims:
        meta["frame"] = np.asarray(pts["frame"]).astype(np.int64)
    return PointRecording(points, times, metadata=meta, **opt)


def check_header(path):
    """Refuse a LAS header whose sizes and counts cannot fit the file, before laspy trusts them
    (a damaged VLR count would otherwise make it loop for billions of records)."""
    import struct

    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(375)
    if len(head) < 227 or not head.startswith(b"LASF"):
        raise ValueError(f"{path}: not a LAS file or header truncated ({size} bytes)")
    major, minor = head[24], head[25]
    header_size, point_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    if major != 1 or minor > 4:
        raise ValueError(f"{path}: unsupported LAS version {major}.{minor}")
    if header_size < 227 or header_size > size or point_offset > size or point_offset < header_size:
        raise ValueError(f"{path}: LAS header size {header_size} / point offset {point_offset} do not fit "
                         f"the file ({size} bytes)")
    if n_vlrs * 54 > point_offset - header_size:
        raise ValueError(f"{path}: absurd LAS VLR count {n_vlrs} for {point_offset - header_size} bytes of VLRs")
    if minor >= 4 and len(head) >= 247:
        evlr_start, n_evlrs = struct.unpack_from("<QI", head, 235)
        if n_evlrs and (evlr_start > size or n_evlrs * 60 > size - evlr_start):
            raise ValueError(f"{path}: absurd LAS EVLR count {n_evlrs} at byte {evlr_start} ({size} bytes)")
        # Each EVLR announces its length (u64); laspy reads that many bytes at once.
        pos = evlr_start
        with open(path, "rb") as f:
            for i in range(n_evlrs if evlr_start else 0):
                f.seek(pos + 2 + 16 + 2)
                word = f.read(8)
                if len(word) < 8:
                    raise ValueError(f"{path}: LAS EVLR {i} header truncated at byte {pos}")
                length = struct.unpack("<Q", word)[0]
                if pos + 60 + length > size:
                    raise ValueError(f"{path}: LAS EVLR {i} at byte {pos} announces {length} bytes, past the end "
                                     f"of the file ({size} bytes)")
                pos += 60 + length
    # The VLRs' lengths (u16 each) must fit between the header and the points.
    pos, laszip = header_size, None
    with open(path, "rb") as f:
        for i in range(n_vlrs):
            f.seek(pos)
            vh = f.read(54)
            if len(vh) < 54:
                raise ValueError(f"{path}: LAS VLR {i} header truncated at byte {pos}")
            user, record_id, length = vh[2:18].split(b"\0", 1)[0], *struct.unpack_from("<HH", vh, 18)
            if user == b"laszip encoded" and record_id == 22204:
                laszip = f.read(length)
            pos += 54 + length
            if pos > point_offset:
                raise ValueError(f"{path}: LAS VLR {i} runs past the point data offset {point_offset}")
    if head[104] & 0xC0:
        table = _check_chunk_table(path, size, head, point_offset)
        if laszip is not None:
            _check_layered_chunks(path, head, point_offset, table, laszip)


def _check_count(path, h, n_read, limits):
    """Refuse a declared point count the file cannot hold (uncompressed) or the budget does not allow."""
    n = int(h.point_count)
    if n > MAX_POINTS:
        raise ValueError(f"{path}: absurd LAS point count {n}")
    size = os.path.getsize(path)
    rec = int(h.point_format.size)
    if not h.are_points_compressed:
        need = h.offset_to_point_data + n * rec
        if need > size:
            raise ValueError(f"{path}: LAS header announces {n} points ({need} bytes), the file has "
                             f"{size} bytes (truncated, or an absurd count)")
    kind = "LAZ" if h.are_points_compressed else "LAS"
    limits.check_points(path, f"the {kind} file (header: {n:,} points)", n_read)
    if h.are_points_compressed:
        limits.check_bytes(path, f"decompressing {n_read:,} LAZ points of {rec} bytes", n_read * rec)


def _check_chunk_table(path, size, head, point_offset):
    """A LAZ chunk table whose chunk count the file cannot hold is refused: the LAZ backend
    allocates the table from that count and aborts the process when it cannot."""
    n_points = struct.unpack_from("<I", head, 107)[0]
    if head[25] >= 4 and len(head) >= 255:
        n_points = max(n_points, struct.unpack_from("<Q", head, 247)[0])
    with open(path, "rb") as f:
        f.seek(point_offset)
        word = f.read(8)
        if len(word) < 8:
            raise ValueError(f"{path}: LAZ point data truncated (no chunk table offset at byte {point_offset})")
        table = struct.unpack("<q", word)[0]
        if table == -1:   # written at the end of the file instead
            f.seek(max(size - 8, 0))
            table = struct.unpack("<q", f.read(8))[0]
        if not point_offset + 8 <= table <= size - 8:
            raise ValueError(f"{path}: LAZ chunk table offset {table} outside the point data "
                             f"({point_offset + 8}-{size - 8})")
        f.seek(table)
        _version, n_chunks = struct.unpack("<II", f.read(8))
    if n_chunks > max(n_points, 1) or n_chunks > table - point_offset:
        raise ValueError(f"{path}: LAZ chunk table announces {n_chunks} chunks for {n_points} points in "
                         f"{table - point_offset} bytes of point data")
    return table


# Layers a LAZ 1.4 item is stored in (laszip's layered compression): POINT14, RGB14, RGBNIR14,
# WAVEPACKET14; BYTE14 has one layer a byte.
_LAYERS = {10: 9, 11: 1, 12: 2, 13: 1}


def _check_layered_chunks(path, head, point_offset, table, laszip: bytes):
    """Walk the chunks of a layered LAZ (point formats 6-10): each announces its point count and the
    byte size of every layer, which the LAZ backend allocates before decoding. Sizes the point
    data cannot hold are refused here."""
    if len(laszip) < 34:
        raise ValueError(f"{path}: LAZ description (laszip VLR) truncated ({len(laszip)} bytes)")
    compressor, chunk_size = struct.unpack_from("<H", laszip, 0)[0], struct.unpack_from("<I", laszip, 12)[0]
    n_items = struct.unpack_from("<H", laszip, 32)[0]
    # The backend allocates a chunk's points at once (and aborts the process on a capacity
    # overflow); writers use 50,000.
    if compressor in (2, 3) and chunk_size != 0xFFFFFFFF and not 1 <= chunk_size <= MAX_CHUNK_POINTS:
        raise ValueError(f"{path}: LAZ chunk size {chunk_size} points outside 1-{MAX_CHUNK_POINTS}")
    if compressor != 3 or len(laszip) < 34 + 6 * n_items:
        return   # point-wise compression: no per-chunk sizes to check
    layers, raw_size = 0, 0
    for k in range(n_items):
        kind, isize, _ = struct.unpack_from("<HHH", laszip, 34 + 6 * k)
        raw_size += isize
        if kind == 14:
            layers += isize
        elif kind in _LAYERS:
            layers += _LAYERS[kind]
        else:
            return   # an item this check does not know: left to the backend
    n_points = struct.unpack_from("<I", head, 107)[0]
    if head[25] >= 4 and len(head) >= 255:
        n_points = max(n_points, struct.unpack_from("<Q", head, 247)[0])
    pos, left, i = point_offset + 8, n_points, 0
    with open(path, "rb") as f:
        while left > 0 and pos < table:
            f.seek(pos + raw_size)
            words = f.read(4 + 4 * layers)
            if len(words) < 4 + 4 * layers:
                raise ValueError(f"{path}: LAZ chunk {i} header truncated at byte {pos}")
            count, *sizes = struct.unpack(f"<I{layers}I", words)
            end = pos + raw_size + len(words) + sum(sizes)
            if count < 1 or count > left or (chunk_size != 0xFFFFFFFF and count > chunk_size) or end > table:
                raise ValueError(f"{path}: LAZ chunk {i} at byte {pos} announces {count} points and "
                                 f"{sum(sizes):,} bytes of layers, which the point data (to byte {table}) "
                                 f"cannot hold")
            pos, left, i = end, left - count, i + 1


@contextlib.contextmanager
def _refused_as_value_error(laspy, path):
    """Every failure of laspy or its LAZ backend on this file as one ValueError naming it."""
    try:
        yield
    except ValueError as e:
        if str(e).startswith(path):
            raise
        raise ValueError(f"{path}: cannot read LAS/LAZ ({e})") from None
    except _errors(laspy) as e:
        # A damaged header or LAZ stream makes laspy fail anywhere (struct errors, bad sizes, ...).
        raise ValueError(f"{path}: cannot read LAS/LAZ ({type(e).__name__}: {e})") from None
    except BaseException as e:
        if not _is_backend_panic(e):
            raise
        global _PANICKED
        _PANICKED = True
        raise ValueError(f"{path}: cannot read LAZ (the LAZ backend failed: {e})") from None


def read_las(path, *, max_points=None, limits=None) -> PointRecording:
    """Read a LAS/LAZ file (all points, or the first ``max_points``); limits: the reading budget
    (``sprintblur.io.limits``), checked against the header's point count before reading."""
    laspy = _laspy()
    path = os.fsdecode(path)   # a bytes path is a path (laspy would take bytes as the file's contents)
    limits = resolve(limits)
    max_points = options.count("max_points", max_points)
    check_header(path)
    if _PANICKED and _compressed(path):
        return _Worker.read(path, max_points, limits)
    return _read_las_here(laspy, path, max_points, limits)


def _read_las_here(laspy, path, max_points, limits) -> PointRecording:
    with _refused_as_value_error(laspy, path), laspy.open(path, laz_backend=_laz_backend(laspy, path)) as reader:
        h = reader.header
        if h.are_points_compressed:
            _check_laz(laspy, path)
        n = int(h.point_count)
        take = n if max_points is None else min(n, max_points)
        _check_count(path, h, take, limits)
        pts = reader.read_points(take)
        if len(pts) != take:
            raise ValueError(f"{path}: LAS header announces {n} points but only {len(pts)} could be read (truncated?)")
        meta = {"limited_to_max_points": int(max_points)} if max_points is not None and take < n else {}
        return _to_recording(path, pts, h, meta)


def iter_las(path, *, chunk_points: int = 1_000_000, limits=None):
    """Yield the file ``chunk_points`` points at a time (laspy's chunk iterator); the budget applies
    to a chunk."""
    laspy = _laspy()
    path = os.fsdecode(path)   # a bytes path is a path (laspy would take bytes as the file's contents)
    limits = resolve(limits)
    chunk_points = options.count("chunk_points", chunk_points, allow_none=False, minimum=1)
    check_header(path)
    if _PANICKED and _compressed(path):
        yield from _Worker.chunks(path, chunk_points, limits)
    else:
        yield from _iter_las_here(laspy, path, chunk_points, limits)


def _iter_las_here(laspy, path, chunk_points, limits):
    with _refused_as_value_error(laspy, path), laspy.open(path, laz_backend=_laz_backend(laspy, path)) as reader:
        h = reader.header
        if h.are_points_compressed:
            _check_laz(laspy, path)
        _check_count(path, h, min(int(h.point_count), chunk_points), limits)
        total = 0
        for pts in reader.chunk_iterator(chunk_points):
            total += len(pts)
            if total > h.point_count:
                raise ValueError(f"{path}: LAS data holds more points than the header's {h.point_count}")
            yield _to_recording(path, pts, h, {})
        if total != h.point_count:
            raise ValueError(f"{path}: LAS header announces {h.point_count} points, {total} read")


# ----------------------------------------------------------------------------- after a panic
# A Rust panic inside the LAZ backend unwinds through code that makes no promise about the state it
# leaves (pyo3 turns it into PanicException so that the process survives the moment, not so that it
# may go on using the backend). Damaged files make the backend panic often; a process that went on
# decoding after hundreds of panics was seen to die of a segmentation fault, with no Python error to
# report. So once the backend has panicked in this process, LAZ files are decoded in a worker
# process instead, and a worker whose backend panicked is retired after answering: no process decodes
# LAZ after a panic of its own backend, and a worker that dies anyway (a signal) is a ValueError
# naming the file here.

_PANICKED = False


def _compressed(path) -> bool:
    """Whether the LAS header (already checked by check_header) marks the points as LAZ."""
    with open(path, "rb") as f:
        f.seek(104)
        return bool(f.read(1)[0] & 0xC0)


# The messages between this process and a worker are frames: a 4-byte little-endian length, a
# JSON header of that length, then the raw bytes of the arrays the header lists (C order, in the
# order listed). JSON and raw numbers cannot run code when read, so a worker that a damaged file
# took over can at worst send a malformed frame, which is a ValueError naming the file here; every
# size in a reply is checked against what was asked for before anything is allocated.

_HEADER_MAX = 1 << 20              # bytes of JSON in one frame (a reply's metadata is a few hundred)
_MESSAGE_MAX = 1 << 16             # characters of an error message sent back
_ARRAYS_MAX = 32
# Little-endian (or byte-sized) numbers only: no object, string or structured dtypes.
_DTYPES = frozenset({"|b1", "|i1", "|u1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8", "<f4", "<f8"})
_COLUMNS = ("points", "times", *OPTIONAL_FIELDS)
_REPLY_KINDS = frozenset({"ok", "chunk", "end", "dropped", "error"})
# Exceptions a worker's error reply may name, rebuilt here from their message alone.
_EXCEPTIONS = {e.__name__: e for e in (ValueError, TypeError, RuntimeError, NotImplementedError, AttributeError,
                                       OSError, MemoryError, IndexError, LookupError, ArithmeticError)}


def _write_frame(f, header: dict, arrays=()):
    data = json.dumps(header, separators=(",", ":")).encode("utf-8")
    if len(data) > _HEADER_MAX:
        raise ValueError(f"a LAZ worker message header of {len(data)} bytes is beyond {_HEADER_MAX}")
    f.write(struct.pack("<I", len(data)))
    f.write(data)
    for a in arrays:
        f.write(a.reshape(-1).view(np.uint8))
    f.flush()


def _read_exact(f, n: int, what: str, *, first=False) -> bytes:
    data = f.read(n)
    if len(data) < n:
        if first and not data:
            raise EOFError
        raise _Truncated(f"the {what} ends after {len(data)} of {n} bytes")
    return data


class _Malformed(Exception):
    """A frame that does not follow the framing; turned into a ValueError naming the file."""


class _Truncated(_Malformed):
    """A frame cut short: a worker killed while writing, or one that stopped in the middle."""


def _read_header(f) -> dict:
    """The JSON header of the next frame; EOFError when the stream ends before it."""
    (n,) = struct.unpack("<I", _read_exact(f, 4, "frame length", first=True))
    if n > _HEADER_MAX:
        raise _Malformed(f"a header of {n:,} bytes, beyond {_HEADER_MAX:,}")
    try:
        header = json.loads(_read_exact(f, n, "header").decode("utf-8"))
    except (ValueError, RecursionError) as e:   # JSONDecodeError, UnicodeDecodeError, nesting
        raise _Malformed(f"the header is not JSON ({type(e).__name__})") from None
    if not isinstance(header, dict):
        raise _Malformed(f"the header is a JSON {type(header).__name__}, not an object")
    return header


def _count(value, what: str) -> int:
    if type(value) is not int or value < 0:
        raise _Malformed(f"{what} is {_shown(value)}, not a count")
    return value


def _shown(value) -> str:
    s = repr(value)
    return s if len(s) <= 80 else s[:77] + "..."


def _read_array(f, entry, rows: int, part: str, name: str) -> np.ndarray:
    dtype = entry.get("dtype")
    if not isinstance(dtype, str) or dtype not in _DTYPES:
        raise _Malformed(f"{part} {name!r} has dtype {_shown(dtype)}, not one of {', '.join(sorted(_DTYPES))}")
    shape = entry.get("shape")
    want = [rows, 3] if (part, name) == ("column", "points") else [rows]
    if not isinstance(shape, list) or [_count(s, f"a dimension of {part} {name!r}") for s in shape] != want:
        raise _Malformed(f"{part} {name!r} has shape {_shown(shape)}, expected {want}")
    a = np.empty(want, np.dtype(dtype))
    view, got = memoryview(a.reshape(-1).view(np.uint8)), 0
    while got < len(view):
        k = f.readinto(view[got:])
        if not k:
            raise _Truncated(f"the data of {part} {name!r} ends after {got} of {len(view)} bytes")
        got += k
    return a


def _read_reply(f, max_rows: int):
    """(kind, value, panicked) from the worker: value a PointRecording ("ok", "chunk"), an exception
    to raise ("error") or None. Raises EOFError when the worker closed the stream before a reply,
    _Malformed when a reply breaks the framing or holds more than ``max_rows`` points."""
    header = _read_header(f)
    kind, panicked = header.get("kind"), header.get("panicked")
    if not isinstance(kind, str) or kind not in _REPLY_KINDS:
        raise _Malformed(f"unknown reply kind {_shown(kind)}")
    if type(panicked) is not bool:
        raise _Malformed(f"'panicked' is {_shown(panicked)}, not true or false")
    arrays = header.get("arrays", [])
    if kind not in ("ok", "chunk") and arrays:
        raise _Malformed(f"arrays in a reply of kind {kind!r}")
    if kind == "error":
        err = header.get("error")
        if not isinstance(err, dict) or not isinstance(err.get("message"), str) or \
                not isinstance(err.get("type"), str) or err["type"] not in _EXCEPTIONS:
            raise _Malformed(f"an error reply without a known exception type and a message: {_shown(err)}")
        return kind, _EXCEPTIONS[err["type"]](err["message"]), panicked
    if kind not in ("ok", "chunk"):
        return kind, None, panicked
    return kind, _read_recording(f, header, arrays, max_rows), panicked


def _read_recording(f, header, arrays, max_rows) -> PointRecording:
    rows = _count(header.get("rows"), "the point count")
    if rows > max_rows:
        raise _Malformed(f"{rows:,} points, more than the {max_rows:,} asked for")
    meta, device, order = header.get("metadata"), header.get("device"), header.get("metadata_keys")
    if not isinstance(meta, dict) or not isinstance(device, dict):
        raise _Malformed("a recording without metadata and device objects")
    if not isinstance(arrays, list) or len(arrays) > _ARRAYS_MAX:
        raise _Malformed(f"the array list is {_shown(arrays)}")
    columns, meta_arrays = {}, {}
    for entry in arrays:
        if not isinstance(entry, dict) or entry.get("part") not in ("column", "metadata") or \
                not isinstance(entry.get("name"), str):
            raise _Malformed(f"an array entry {_shown(entry)} without a part (column or metadata) and a name")
        part, name = entry["part"], entry["name"]
        into = columns if part == "column" else meta_arrays
        if part == "column" and name not in _COLUMNS:
            raise _Malformed(f"unknown column {name!r}")
        if name in into or (part == "metadata" and name in meta):
            raise _Malformed(f"{part} {name!r} sent twice")
        into[name] = _read_array(f, entry, rows, part, name)
    if "points" not in columns or "times" not in columns:
        raise _Malformed("a recording without points and times")
    if not isinstance(order, list) or not all(isinstance(k, str) for k in order) or \
            len(order) != len(meta) + len(meta_arrays) or set(order) != set(meta) | set(meta_arrays):
        raise _Malformed("the metadata keys do not match the metadata sent")
    metadata = {k: meta_arrays[k] if k in meta_arrays else meta[k] for k in order}
    try:
        return PointRecording(**columns, device=device, metadata=metadata)
    except (ValueError, TypeError) as e:   # pragma: no cover - the shapes and dtypes are checked above
        raise _Malformed(f"not a recording ({e})") from None


def _write_reply(f, kind, value, panicked):
    header = {"kind": kind, "panicked": bool(panicked)}
    arrays = []
    if kind == "error":
        t = next((c for c in type(value).__mro__ if _EXCEPTIONS.get(c.__name__) is c), None)
        message = str(value) if t is not None else f"{type(value).__name__}: {value}"
        header["error"] = {"type": (t or RuntimeError).__name__, "message": message[:_MESSAGE_MAX]}
    elif kind in ("ok", "chunk"):
        entries = []
        parts = [("column", k, v) for k, v in value.columns().items()]
        parts += [("metadata", k, v) for k, v in value.metadata.items() if isinstance(v, np.ndarray)]
        for part, name, a in parts:
            a = np.ascontiguousarray(a)
            if a.dtype.str not in _DTYPES and a.dtype.newbyteorder("<").str in _DTYPES:
                a = a.astype(a.dtype.newbyteorder("<"))
            entries.append({"part": part, "name": name, "dtype": a.dtype.str, "shape": list(a.shape)})
            arrays.append(a)
        header.update(rows=len(value), arrays=entries, device=value.device,
                      metadata={k: v for k, v in value.metadata.items() if not isinstance(v, np.ndarray)},
                      metadata_keys=list(value.metadata))
    _write_frame(f, header, arrays)


class _Worker:
    """A child process decoding LAZ files on request (see above); idle ones are kept for reuse."""

    COMMAND = ("-c", "from sprintblur.io.las import _worker_main; _worker_main()")
    _idle: list = []
    _lock = threading.Lock()

    def __init__(self):
        import subprocess
        import sys

        env = dict(os.environ)
        # The same modules as this process, wherever they were imported from.
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
        self.proc = subprocess.Popen([sys.executable, *self.COMMAND], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env)

    @classmethod
    def _take(cls):
        with cls._lock:
            while cls._idle:
                w = cls._idle.pop()
                if w.proc.poll() is None:
                    return w
        return cls()

    def _give_back(self):
        with self._lock:
            self._idle.append(self)

    def _retire(self):
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        with contextlib.suppress(Exception):
            self.proc.wait(timeout=10)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def _ask(self, path, request, max_rows=0):
        try:
            _write_frame(self.proc.stdin, request)
            reply = _read_reply(self.proc.stdout, max_rows)
        except _Malformed as e:
            self._retire()
            if not (isinstance(e, _Truncated) and self.proc.returncode):   # else it died while writing
                raise ValueError(f"{path}: cannot read LAZ (the LAZ worker sent a malformed reply: {e})") from None
            self._crashed(path)
        except (EOFError, OSError, ValueError):
            self._retire()
            self._crashed(path)
        kind, value, panicked = reply
        if panicked:
            self._retire()
        return kind, value, panicked

    def _crashed(self, path):
        import signal

        code = self.proc.returncode
        how = (f"killed by {signal.Signals(-code).name}" if code is not None and code < 0 and
               -code in signal.valid_signals() else f"exit status {code}")
        raise ValueError(f"{path}: cannot read LAZ (the LAZ backend crashed the process decoding it: "
                         f"{how})") from None

    @staticmethod
    def _limits(limits):
        return {"max_bytes": limits.max_bytes, "max_points": limits.max_points}

    @classmethod
    def read(cls, path, max_points, limits):
        w = cls._take()
        request = {"op": "read", "path": path, "max_points": max_points, "limits": cls._limits(limits)}
        rows = limits.max_points if max_points is None else min(max_points, limits.max_points)
        kind, value, panicked = w._ask(path, request, rows)
        if kind not in ("ok", "error"):
            w._unexpected(path, kind, "a read")
        if not panicked:
            w._give_back()
        if kind == "error":
            raise value
        return value

    def _unexpected(self, path, kind, request):
        self._retire()
        raise ValueError(f"{path}: cannot read LAZ (the LAZ worker sent a malformed reply: a reply of kind "
                         f"{kind!r} to {request})")

    @classmethod
    def chunks(cls, path, chunk_points, limits):
        w = cls._take()
        request = {"op": "iter", "path": path, "chunk_points": chunk_points, "limits": cls._limits(limits)}
        rows, done = min(chunk_points, limits.max_points), False
        try:
            while True:
                kind, value, panicked = w._ask(path, request, rows)
                request = {"op": "next"}
                if kind in ("error", "end"):
                    done = True
                    if not panicked:
                        w._give_back()
                    if kind == "error":
                        raise value
                    return
                if kind != "chunk":
                    done = True
                    w._unexpected(path, kind, "a chunk request")
                yield value
        finally:
            if not done and w.proc.poll() is None:   # the caller stopped early: drop the iteration
                with contextlib.suppress(ValueError):
                    kind, _, panicked = w._ask(path, {"op": "drop"})
                    if not panicked:
                        w._give_back()


def _worker_main():
    """The worker's loop: requests on the protocol stream, one reply each; leaves after a panic
    (or a request it cannot read)."""
    # The protocol has stdin and stdout to itself: whatever else writes to fd 1 goes to stderr.
    rfile = os.fdopen(os.dup(0), "rb")
    wfile = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    laspy = _laspy()
    chunks = None
    while True:
        try:
            request = _read_header(rfile)
            op = request["op"]
            if op in ("read", "iter"):
                path, limits = request["path"], Limits(**request["limits"])
        except (EOFError, _Malformed, KeyError, TypeError, ValueError):
            return
        try:
            if op == "read":
                reply = ("ok", _read_las_here(laspy, path, request["max_points"], limits))
            elif op == "iter":
                chunks = _iter_las_here(laspy, path, request["chunk_points"], limits)
                reply = ("chunk", next(chunks))
            elif op == "next":
                reply = ("chunk", next(chunks))
            elif op == "drop":
                chunks, reply = None, ("dropped", None)
            else:
                return
        except StopIteration:
            chunks, reply = None, ("end", None)
        except Exception as e:   # noqa: BLE001 - sent back and raised there
            chunks, reply = None, ("error", e)
        try:
            _write_reply(wfile, *reply, _PANICKED)
        except (TypeError, ValueError) as e:   # something in the reply the framing cannot carry
            _write_reply(wfile, "error", RuntimeError(f"the LAZ worker cannot send its reply: {e}"), _PANICKED)
        if _PANICKED:
            return


def write_las(path, columns: dict, *, scale: float = 1e-4, compress=None):
    """Write columns (points (N, 3) or x, y, z; times -> gps_time; reflectivity -> intensity;
    tag, line, frame as extra-bytes dimensions) to ``path`` (LAZ if it ends in .laz)."""
    laspy = _laspy()
    path = os.fspath(path)
    compress = _is_laz(path) if compress is None else compress
    if compress:
        _check_laz(laspy, path)
    pts = np.asarray(columns["points"], dtype=np.float64)
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([scale] * 3)
    header.offsets = np.floor(pts.min(axis=0)) if len(pts) else np.zeros(3)
    extras = [(k, np.asarray(columns[k])) for k in ("tag", "line", "frame") if columns.get(k) is not None]
    for k, v in extras:
        header.add_extra_dim(laspy.ExtraBytesParams(name=k, type=np.uint8 if k != "frame" else np.int32))
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    if columns.get("times") is not None:
        las.gps_time = np.asarray(columns["times"], dtype=np.float64)
    if columns.get("reflectivity") is not None:
        las.intensity = np.asarray(columns["reflectivity"]).astype(np.uint16)
    for k, v in extras:
        las[k] = v
    las.write(path, do_compress=compress)
