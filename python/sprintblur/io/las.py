"""LAS and LAZ point clouds through laspy: reading (whole or in chunks) and writing.

Coordinates are the scaled x, y, z; the time is GPS time (seconds, as stored). Intensity
becomes the reflectivity when it fits a byte (Livox Viewer's LAS export stores the
reflectivity there), ``return_number - 1`` the return index. Extra-bytes dimensions named
tag, line and frame (as the writer here stores them) are read back. LAZ needs the lazrs
backend (``pip install lazrs``) and is decoded in a worker process (``laz_worker``), so that no LAZ
file can take the calling process down; the header, the LAZ description and the chunk table are
checked here first, before any decoder trusts them.
"""
from __future__ import annotations

import contextlib
import os
import struct

import numpy as np

from . import laz_worker, options
from .limits import resolve
from .recording import PointRecording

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
        table, n_chunks = _check_chunk_table(path, size, head, point_offset)
        if laszip is not None:
            desc = _laszip_description(path, laszip)
            _check_laszip_items(path, head, desc)
            _check_chunked_count(path, head, desc, n_chunks)
            _check_layered_chunks(path, head, point_offset, table, desc)


def _announced_points(head: bytes) -> int:
    """The header's point count: the legacy 32-bit one, or LAS 1.4's 64-bit one where larger."""
    n_points = struct.unpack_from("<I", head, 107)[0]
    if head[25] >= 4 and len(head) >= 255:
        n_points = max(n_points, struct.unpack_from("<Q", head, 247)[0])
    return n_points


# Bytes a point holds of each LAZ item type (laszip's item kinds: POINT10, GPSTIME11, RGB12,
# WAVEPACKET13, POINT14, RGB14, RGBNIR14, WAVEPACKET14); BYTE (0) and BYTE14 (14) carry the extra
# bytes, any number of them.
_ITEM_BYTES = {6: 20, 7: 8, 8: 6, 9: 29, 10: 30, 11: 6, 12: 8, 13: 29}
_EXTRA_BYTE_ITEMS = (0, 14)


def _laszip_description(path, laszip: bytes):
    """(compressor, chunk size, [(item type, bytes a point)]) of the laszip VLR's payload."""
    if len(laszip) < 34:
        raise ValueError(f"{path}: LAZ description (laszip VLR) truncated ({len(laszip)} bytes)")
    compressor, chunk_size = struct.unpack_from("<H", laszip, 0)[0], struct.unpack_from("<I", laszip, 12)[0]
    n_items = struct.unpack_from("<H", laszip, 32)[0]
    if len(laszip) < 34 + 6 * n_items:
        raise ValueError(f"{path}: LAZ description announces {n_items} items in {len(laszip)} bytes")
    items = [struct.unpack_from("<HH", laszip, 34 + 6 * k) for k in range(n_items)]
    return compressor, chunk_size, items


def _check_laszip_items(path, head, desc):
    """The LAZ description's items must make up the header's point record. The backend sizes its
    buffers as chunk points times the items' bytes: a crafted item size (63,251 bytes for a 20-byte
    POINT10) made a 766-byte file allocate 3.1 GB in the chunked reader."""
    record, total = struct.unpack_from("<H", head, 105)[0], 0
    for k, (kind, isize) in enumerate(desc[2]):
        want = _ITEM_BYTES.get(kind)
        if want is None and kind not in _EXTRA_BYTE_ITEMS:
            raise ValueError(f"{path}: LAZ item {k} has an unknown type {kind}")
        if want is not None and isize != want:
            raise ValueError(f"{path}: LAZ item {k} (type {kind}) announces {isize} bytes a point; that "
                             f"item has {want}")
        total += isize
    if total != record:
        raise ValueError(f"{path}: the LAZ items hold {total} bytes a point, the header's point records "
                         f"{record}")


def _check_chunked_count(path, head, desc, n_chunks: int):
    """Chunks of a fixed size hold at most chunk size x chunk count points: a header announcing more
    is refused before a reader allocates by it."""
    compressor, chunk_size, _ = desc
    if compressor not in (2, 3) or chunk_size == 0xFFFFFFFF:
        return   # point-wise, or chunks of their own sizes (walked below for the layered ones)
    n_points = _announced_points(head)
    if n_points > n_chunks * chunk_size:
        raise ValueError(f"{path}: LAZ header announces {n_points:,} points; its {n_chunks:,} chunks of "
                         f"{chunk_size:,} points hold at most {n_chunks * chunk_size:,}")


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
    n_points = _announced_points(head)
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
    return table, n_chunks


# Layers a LAZ 1.4 item is stored in (laszip's layered compression): POINT14, RGB14, RGBNIR14,
# WAVEPACKET14; BYTE14 has one layer a byte.
_LAYERS = {10: 9, 11: 1, 12: 2, 13: 1}


def _check_layered_chunks(path, head, point_offset, table, desc):
    """Walk the chunks of a layered LAZ (point formats 6-10): each announces its point count and the
    byte size of every layer, which the LAZ backend allocates before decoding. Sizes the point
    data cannot hold are refused here."""
    compressor, chunk_size, items = desc
    # The backend allocates a chunk's points at once (and aborts the process on a capacity
    # overflow); writers use 50,000.
    if compressor in (2, 3) and chunk_size != 0xFFFFFFFF and not 1 <= chunk_size <= MAX_CHUNK_POINTS:
        raise ValueError(f"{path}: LAZ chunk size {chunk_size} points outside 1-{MAX_CHUNK_POINTS}")
    if compressor != 3:
        return   # point-wise compression: no per-chunk sizes to check
    layers, raw_size = 0, 0
    for kind, isize in items:
        raw_size += isize
        if kind == 14:
            layers += isize
        elif kind in _LAYERS:
            layers += _LAYERS[kind]
        else:
            return   # an item this check does not know: left to the backend
    n_points = _announced_points(head)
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
    if left > 0:
        raise ValueError(f"{path}: LAZ header announces {n_points:,} points; its {i:,} chunks hold "
                         f"{n_points - left:,}")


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
        raise ValueError(f"{path}: cannot read LAZ (the LAZ backend failed: {e})") from None


def _compressed(path) -> bool:
    """Whether the LAS header (already checked by check_header) marks the points as LAZ."""
    with open(path, "rb") as f:
        f.seek(104)
        return bool(f.read(1)[0] & 0xC0)


def read_las(path, *, max_points=None, limits=None) -> PointRecording:
    """Read a LAS/LAZ file (all points, or the first ``max_points``); limits: the reading budget
    (``sprintblur.io.limits``), checked against the header's point count before reading."""
    laspy = _laspy()
    path = os.fsdecode(path)   # a bytes path is a path (laspy would take bytes as the file's contents)
    limits = resolve(limits)
    max_points = options.count("max_points", max_points)
    check_header(path)
    if _compressed(path):
        return laz_worker.Worker.read(path, max_points, limits)
    return read_here(laspy, path, max_points, limits)


def read_here(laspy, path, max_points, limits) -> PointRecording:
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
    if _compressed(path):
        yield from laz_worker.Worker.chunks(path, chunk_points, limits)
    else:
        yield from iter_here(laspy, path, chunk_points, limits)


def iter_here(laspy, path, chunk_points, limits):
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
