"""PLY point clouds: reading (ascii, binary_little_endian, binary_big_endian) and writing.

Only the ``vertex`` element is read. Elements before it are skipped (in binary files they
must have fixed-size records to be skippable); list properties of the vertex element are
refused. Binary vertex data is read through a memory map.
"""
from __future__ import annotations

import mmap
import os

import numpy as np

from .limits import resolve
from .recording import PointRecording, recording_from_fields

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint",
          "f4": "float", "f8": "double"}
MAX_HEADER = 1 << 16


def _header(path, head: bytes):
    if not head.startswith(b"ply\n") and not head.startswith(b"ply\r\n"):
        raise ValueError(f"{path}: not a PLY file (no 'ply' magic line)")
    end = head.find(b"end_header")
    if end < 0:
        raise ValueError(f"{path}: PLY header has no end_header within {len(head)} bytes")
    stop = head.find(b"\n", end)
    if stop < 0:
        raise ValueError(f"{path}: PLY header ends without a newline")
    fmt, elements, comments = None, [], []
    for raw in head[:end].decode("ascii", errors="replace").splitlines()[1:]:
        w = raw.split()
        if not w:
            continue
        if w[0] == "format":
            if len(w) < 2 or w[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise ValueError(f"{path}: unknown PLY format {' '.join(w[1:])!r}")
            fmt = w[1]
        elif w[0] in ("comment", "obj_info"):
            comments.append(raw.split(None, 1)[1] if len(w) > 1 else "")
        elif w[0] == "element":
            try:
                elements.append([w[1], int(w[2]), []])
            except (IndexError, ValueError):
                raise ValueError(f"{path}: bad PLY element line {raw!r}") from None
            if elements[-1][1] < 0:
                raise ValueError(f"{path}: negative PLY element count in {raw!r}")
        elif w[0] == "property":
            if not elements:
                raise ValueError(f"{path}: PLY property before any element")
            if len(w) >= 5 and w[1] == "list":
                if w[2] not in _TYPES or w[3] not in _TYPES:
                    raise ValueError(f"{path}: unknown PLY list type in {raw!r}")
                elements[-1][2].append((w[4], "list", (_TYPES[w[2]], _TYPES[w[3]])))
            elif len(w) >= 3 and w[1] in _TYPES:
                elements[-1][2].append((w[2], _TYPES[w[1]], None))
            else:
                raise ValueError(f"{path}: unknown PLY property {raw!r}")
        else:
            raise ValueError(f"{path}: unknown PLY header line {raw!r}")
    if fmt is None:
        raise ValueError(f"{path}: PLY header has no format line")
    return fmt, elements, comments, stop + 1


def read_ply(path, *, time_field=None, time_unit=None, require_time=False, limits=None) -> PointRecording:
    """Read the vertex element of a PLY file into a PointRecording (limits: the reading budget,
    ``sprintblur.io.limits``)."""
    path = os.fspath(path)
    limits = resolve(limits)
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(min(size, MAX_HEADER))
        fmt, elements, comments, start = _header(path, head)
        names = [e[0] for e in elements]
        if "vertex" not in names:
            raise ValueError(f"{path}: PLY file has no vertex element")
        vi = names.index("vertex")
        _, n, props = elements[vi]
        if any(t == "list" for _, t, _ in props):
            raise ValueError(f"{path}: PLY vertex element has a list property; only scalar vertex properties are read")
        order = ">" if fmt == "binary_big_endian" else "<"
        names_v = [nm for nm, _, _ in props]
        if not props:
            raise ValueError(f"{path}: PLY vertex element has no properties")
        if len(set(names_v)) != len(names_v):
            raise ValueError(f"{path}: PLY vertex element names a property twice ({' '.join(names_v)[:200]})")
        dtype = np.dtype([(nm, order + t) for nm, t, _ in props])
        meta = {"ply_format": fmt, "comments": comments}
        if fmt == "ascii":
            f.seek(start)
            text = f.read().decode("ascii", errors="replace").splitlines()
            skip = sum(e[1] for e in elements[:vi])
            rows = text[skip:skip + n]
            if len(rows) < n:
                raise ValueError(f"{path}: PLY announces {n} vertices but its ascii data has {max(0, len(text) - skip)} rows")
            limits.check_points(path, "the PLY vertex element", n)
            try:
                rec = np.loadtxt(rows, dtype=dtype, ndmin=1, usecols=range(len(props))) if n else np.zeros(0, dtype)
            except ValueError as e:
                raise ValueError(f"{path}: bad PLY ascii vertex data ({e})") from None
        else:
            pos = start
            for name, count, eprops in elements[:vi]:
                if any(t == "list" for _, t, _ in eprops):
                    raise ValueError(f"{path}: PLY element {name} before the vertices has list properties; cannot skip it")
                pos += count * sum(np.dtype(t).itemsize for _, t, _ in eprops)
            need = n * dtype.itemsize
            if pos + need > size:
                raise ValueError(f"{path}: PLY vertex data truncated: {n} vertices need {need} bytes from byte "
                                 f"{pos}, the file has {size}")
            limits.check_points(path, "the PLY vertex element", n)
            if n == 0:
                rec = np.zeros(0, dtype)
            else:
                mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                rec = np.frombuffer(mm, dtype=dtype, count=n, offset=pos)
    fields = {nm: rec[nm] for nm in dtype.names}
    return recording_from_fields(fields, source=path, fmt="ply", time_field=time_field, time_unit=time_unit,
                                 require_time=require_time, metadata=meta)


def encode_ply(columns: dict, binary: bool = True, comments=()) -> bytes:
    """The bytes of a PLY file whose vertex element holds 1-D ``columns``."""
    cols = {k: np.asarray(v) for k, v in columns.items()}
    n = len(next(iter(cols.values())))
    props = []
    for k, v in cols.items():
        key = v.dtype.kind + str(v.dtype.itemsize)
        if v.dtype.kind == "b":
            key = "u1"
        if key not in _NAMES:
            if v.dtype.kind in "iu" and v.dtype.itemsize == 8:
                raise ValueError(f"PLY has no 64-bit integers (column {k}); store it as double or drop it")
            raise ValueError(f"PLY cannot store column {k} of dtype {v.dtype}")
        props.append((k, key))
    head = ["ply", "format " + ("binary_little_endian 1.0" if binary else "ascii 1.0")]
    head += [f"comment {c}" for c in comments]
    head += [f"element vertex {n}"] + [f"property {_NAMES[t]} {k}" for k, t in props] + ["end_header"]
    out = ("\n".join(head) + "\n").encode("ascii")
    dtype = np.dtype([(k, "<" + t) for k, t in props])
    if binary:
        rec = np.empty(n, dtype)
        for k in cols:
            rec[k] = cols[k]
        return out + rec.tobytes()
    fmts = ["%.17g" if t[0] == "f" else "%d" for _, t in props]
    arr = [cols[k] for k in cols]
    lines = [" ".join(f % a[i] for f, a in zip(fmts, arr)) for i in range(n)]
    return out + ("\n".join(lines) + ("\n" if lines else "")).encode("ascii")
