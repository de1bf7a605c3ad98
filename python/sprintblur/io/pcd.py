"""PCD v0.7 point clouds (PCL's format): reading and writing, ASCII, binary and binary_compressed.

The header is text lines up to ``DATA <encoding>``: FIELDS, SIZE, TYPE (I signed, U
unsigned, F float), COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS. ``binary`` data is the
points' records one after another (read through a memory map, not copied);
``binary_compressed`` is u32 compressed size, u32 raw size and LZF data of the fields
stored one after another (all x, then all y, ...).
"""
from __future__ import annotations

import mmap
import os

import numpy as np

from . import lzf_codec
from .limits import resolve
from .recording import PointRecording, recording_from_fields

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
          ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}
MAX_HEADER = 1 << 16
MAX_ELEMENTS = 1 << 16    # values a point (a VFH descriptor has 308)
LZF_MAX_RATIO = 88        # an LZF back-reference of 3 bytes yields at most 264


def _header(path, head: bytes):
    lines, pos, keys = [], 0, {}
    while True:
        end = head.find(b"\n", pos)
        if end < 0:
            raise ValueError(f"{path}: PCD header has no DATA line within {len(head)} bytes")
        line = head[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        keys[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for k in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "DATA"):
        if k not in keys:
            raise ValueError(f"{path}: PCD header lacks {k}")
        if not keys[k]:
            raise ValueError(f"{path}: PCD header line {k} has no value")
    fields = keys["FIELDS"]
    count = keys.get("COUNT", ["1"] * len(fields))
    if not (len(keys["SIZE"]) == len(keys["TYPE"]) == len(count) == len(fields)):
        raise ValueError(f"{path}: PCD header FIELDS, SIZE, TYPE and COUNT have different lengths")
    try:
        width, height = int(keys["WIDTH"][0]), int(keys["HEIGHT"][0])
        npts = int(keys["POINTS"][0]) if "POINTS" in keys else width * height
        sizes, counts = [int(s) for s in keys["SIZE"]], [int(c) for c in count]
    except (ValueError, IndexError):
        raise ValueError(f"{path}: PCD header has a non-integer WIDTH, HEIGHT, POINTS, SIZE or COUNT") from None
    if npts < 0 or width < 0 or height < 0 or npts != width * height:
        raise ValueError(f"{path}: PCD POINTS {npts} does not match WIDTH x HEIGHT {width} x {height}")
    desc = []
    for name, t, s, c in zip(fields, keys["TYPE"], sizes, counts):
        if (t.upper(), s) not in _TYPES or c < 1:
            raise ValueError(f"{path}: PCD field {name} has an unsupported type {t}{s} x {c}")
        desc.append((name, _TYPES[(t.upper(), s)], c))
    if sum(c for _, _, c in desc) > MAX_ELEMENTS:
        raise ValueError(f"{path}: PCD point of {sum(c for _, _, c in desc)} values (COUNT), more than {MAX_ELEMENTS}")
    # Padding fields are named "_"; give them unique names for NumPy.
    names = [n if n != "_" else f"_pad{i}" for i, (n, _, _) in enumerate(desc)]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: PCD FIELDS names a field twice ({' '.join(fields)})")
    dtype = np.dtype([(nm, t) if c == 1 else (nm, t, (c,)) for nm, (_, t, c) in zip(names, desc)])
    try:
        viewpoint = [float(v) for v in keys.get("VIEWPOINT", [])]
    except ValueError:
        raise ValueError(f"{path}: PCD VIEWPOINT is not numbers ({' '.join(keys['VIEWPOINT'])[:80]})") from None
    return dtype, npts, keys["DATA"][0].lower(), pos, keys, viewpoint


def _fields(rec):
    out = {}
    for name in rec.dtype.names:
        if name.startswith("_pad"):
            continue
        v = rec[name]
        if v.ndim == 2:      # COUNT > 1: keep the first element under the name, all in metadata
            v = v[:, 0]
        out[name] = v
    return out


def read_pcd(path, *, time_field=None, time_unit=None, require_time=False, limits=None) -> PointRecording:
    """Read a PCD file (any of the three encodings) into a PointRecording.

    limits: the reading budget (``sprintblur.io.limits``): points, and the raw size of
    ``binary_compressed`` data.
    """
    path = os.fspath(path)
    limits = resolve(limits)
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(min(size, MAX_HEADER))
        dtype, n, enc, start, keys, viewpoint = _header(path, head)
        meta = {"pcd_encoding": enc, "pcd_version": (keys.get("VERSION") or ["?"])[0], "viewpoint": viewpoint}
        if enc not in ("ascii", "binary", "binary_compressed"):
            raise ValueError(f"{path}: unknown PCD DATA encoding {enc!r}")
        if enc == "ascii":
            f.seek(start)
            text = f.read()
            rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith(b"#")]
            if len(rows) != n:
                raise ValueError(f"{path}: PCD announces {n} points but its ascii data has {len(rows)} rows")
            limits.check_points(path, "the PCD file", n)
            cols = []   # one text column per element: (field, element or None, dtype)
            for nm in dtype.names:
                sub = dtype[nm]
                if sub.shape:
                    cols += [(nm, j, sub.base) for j in range(sub.shape[0])]
                else:
                    cols.append((nm, None, sub))
            flat = np.dtype([(f"c{i}", t) for i, (_, _, t) in enumerate(cols)])
            try:
                raw = np.loadtxt([r.decode("ascii") for r in rows], dtype=flat, ndmin=1) if n else np.zeros(0, flat)
            except (ValueError, UnicodeDecodeError) as e:
                raise ValueError(f"{path}: bad PCD ascii data ({e})") from None
            rec = np.zeros(n, dtype)
            for i, (nm, j, _) in enumerate(cols):
                if j is None:
                    rec[nm] = raw[f"c{i}"]
                else:
                    rec[nm][:, j] = raw[f"c{i}"]
        elif enc == "binary":
            need = n * dtype.itemsize
            if start + need > size:
                raise ValueError(f"{path}: PCD binary data truncated: {n} points need {need} bytes, "
                                 f"{size - start} present")
            limits.check_points(path, "the PCD file", n)
            if n == 0:
                rec = np.zeros(0, dtype)
            else:
                mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                rec = np.frombuffer(mm, dtype=dtype, count=n, offset=start)
        elif enc == "binary_compressed":
            f.seek(start)
            sizes = f.read(8)
            if len(sizes) < 8:
                raise ValueError(f"{path}: PCD binary_compressed data truncated (no size words)")
            csize, usize = (int(v) for v in np.frombuffer(sizes, "<u4"))
            if usize != n * dtype.itemsize:
                raise ValueError(f"{path}: PCD binary_compressed raw size {usize} does not match "
                                 f"{n} points x {dtype.itemsize} bytes")
            left = size - start - 8
            if csize > left:
                raise ValueError(f"{path}: PCD binary_compressed data truncated: compressed size {csize} bytes, "
                                 f"{left} present")
            if usize > LZF_MAX_RATIO * csize:
                raise ValueError(f"{path}: PCD binary_compressed raw size {usize} cannot come from {csize} bytes "
                                 f"of LZF data (at most {LZF_MAX_RATIO}x): a damaged size word")
            limits.check_bytes(path, "the PCD binary_compressed data", usize)
            limits.check_points(path, "the PCD file", n)
            comp = f.read(csize)
            if len(comp) < csize:
                raise ValueError(f"{path}: PCD binary_compressed data truncated ({len(comp)} of {csize} bytes)")
            try:
                raw = lzf_codec.decompress(comp, usize)
            except ValueError as e:
                raise ValueError(f"{path}: {e}") from None
            # Column after column: each field is a view of the decompressed bytes, not copied again.
            fields, pos = {}, 0
            for nm in dtype.names:
                sub = dtype[nm]
                v = np.frombuffer(raw, dtype=sub.base, count=n * max(1, int(np.prod(sub.shape))), offset=pos)
                pos += n * sub.itemsize
                if not nm.startswith("_pad"):
                    fields[nm] = v.reshape((n,) + sub.shape)[:, 0] if sub.shape else v
    if enc != "binary_compressed":
        fields = _fields(rec)
    return recording_from_fields(fields, source=path, fmt="pcd", time_field=time_field, time_unit=time_unit,
                                 require_time=require_time, metadata=meta)


def _pcd_type(dt: np.dtype):
    dt = np.dtype(dt)
    kind = {"f": "F", "i": "I", "u": "U", "b": "U"}.get(dt.kind)
    if kind is None:
        raise ValueError(f"PCD cannot store dtype {dt}")
    return kind, dt.itemsize


def encode_pcd(columns: dict, encoding: str = "binary") -> bytes:
    """The bytes of a PCD file holding 1-D ``columns`` (name -> array, equal lengths)."""
    if encoding not in ("ascii", "binary", "binary_compressed"):
        raise ValueError(f"PCD encoding must be ascii, binary or binary_compressed, got {encoding!r}")
    cols = {k: np.asarray(v) for k, v in columns.items()}
    n = len(next(iter(cols.values())))
    dtype = np.dtype([(k, np.dtype(v.dtype).newbyteorder("<") if v.dtype.itemsize > 1 else v.dtype)
                      for k, v in cols.items()])
    types = [_pcd_type(dtype[k]) for k in cols]
    head = ["# .PCD v0.7 - Point Cloud Data file format", "VERSION 0.7",
            "FIELDS " + " ".join(cols), "SIZE " + " ".join(str(s) for _, s in types),
            "TYPE " + " ".join(t for t, _ in types), "COUNT " + " ".join("1" for _ in cols),
            f"WIDTH {n}", "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {n}", f"DATA {encoding}"]
    out = ("\n".join(head) + "\n").encode("ascii")
    if encoding == "ascii":
        lines = []
        fmts = ["%.17g" if dtype[k].kind == "f" else "%d" for k in cols]
        arr = [cols[k] for k in cols]
        for i in range(n):
            lines.append(" ".join(f % a[i] for f, a in zip(fmts, arr)))
        return out + ("\n".join(lines) + ("\n" if lines else "")).encode("ascii")
    if encoding == "binary":
        rec = np.empty(n, dtype)
        for k in cols:
            rec[k] = cols[k]
        return out + rec.tobytes()
    raw = b"".join(np.ascontiguousarray(cols[k], dtype=dtype[k]).tobytes() for k in cols)
    comp = lzf_codec.compress(raw) if raw else b""
    return out + np.array([len(comp), len(raw)], "<u4").tobytes() + comp
