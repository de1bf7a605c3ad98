"""Text point lists: Livox Viewer's CSV export and plain XYZ / CSV / TXT with a time column.

Livox Viewer writes one row a point with the package's header fields and timestamp (ns);
points of one package share it, so the time of a point is rebuilt as
``timestamp + i * interval`` with i the record's position in its package (a run of rows
with the same LiDAR index and timestamp; for dual and triple return data types the
returns of a record are consecutive rows and share its time). The interval is 10,000 ns
for data types 0/1 (Mid-40/Mid-70) and 4,167 ns otherwise, unless ``point_interval_ns``.

Plain text: delimiter (comma, semicolon, tab or spaces) and a header line are detected;
columns are found by name (x, y, z, t/time/timestamp/...) or given by name or index.
Parsed with NumPy's C reader, in chunks of rows when iterated.
"""
from __future__ import annotations

import itertools
import os

import numpy as np

from . import options
from .limits import resolve
from .recording import TIME_NAMES, TIME_UNITS, PointRecording, add_ns, recording_from_fields, seconds_since

LIVOX_HEADER = ("Version", "Slot ID", "LiDAR Index", "Rsvd", "Error Code", "Timestamp Type", "Data Type",
                "Timestamp", "X", "Y", "Z", "Reflectivity", "Tag")
RETURNS = {4: 2, 5: 2, 7: 3, 8: 3}


def _first_line(path):
    with open(path, "rb") as f:
        line = f.readline(1 << 16)
    return line.decode("utf-8", errors="replace").strip().lstrip("\ufeff")


def is_livox_csv(path) -> bool:
    cols = [c.strip() for c in _first_line(path).split(",")]
    return tuple(cols[:len(LIVOX_HEADER)]) == LIVOX_HEADER


def _livox_times(lidar, ts, dtype, interval_ns, carry=None, source="Livox CSV"):
    """Per-row ns from package timestamps by the record-position rule; carry continues a package across chunks."""
    n = len(ts)
    if n == 0:
        return np.zeros(0, np.int64), carry
    new = np.ones(n, bool)
    new[1:] = (ts[1:] != ts[:-1]) | (lidar[1:] != lidar[:-1])
    if carry is not None and carry[0] == (lidar[0], ts[0]):
        new[0] = False
    run_start = np.maximum.accumulate(np.where(new, np.arange(n), 0))
    pos = np.arange(n) - run_start
    if carry is not None and not new[0]:
        first_run = run_start == 0
        pos[first_run] += carry[1]
    k = np.array([RETURNS.get(int(d), 1) for d in range(9)] + [1] * 247)[dtype]
    if interval_ns is None:
        step = np.where(dtype <= 1, 10_000, 4_167)
    else:
        step = np.full(n, int(interval_ns))
    t = add_ns(ts, (pos // k) * step, source=source, what="Livox CSV timestamp")
    last_start = int(run_start[-1])
    count = n - last_start + (carry[1] if (carry is not None and last_start == 0 and not new[0]) else 0)
    return t.astype(np.int64), ((lidar[-1], ts[-1]), count)


_LIVOX_DTYPE = np.dtype([("lidar", "<i8"), ("dtype", "<i8"), ("ts", "<i8"), ("x", "<f8"), ("y", "<f8"),
                         ("z", "<f8"), ("refl", "<i8"), ("tag", "<i8")])


def _livox_chunks(path, chunk_rows):
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        f.readline()
        while True:
            lines = list(itertools.islice(f, chunk_rows)) if chunk_rows else f.readlines()
            lines = [ln for ln in lines if ln.strip()]
            if not lines:
                return
            try:
                rec = np.loadtxt(lines, delimiter=",", dtype=_LIVOX_DTYPE, usecols=(2, 6, 7, 8, 9, 10, 11, 12), ndmin=1)
            except ValueError as e:
                raise ValueError(f"{path}: bad Livox CSV row ({e})") from None
            yield rec
            if not chunk_rows:
                return


def _livox_recording(path, rec, interval_ns, carry, origin):
    for k, hi in (("refl", 255), ("tag", 255), ("dtype", 8)):
        v = rec[k]
        if v.size and (v.min() < 0 or v.max() > hi):
            raise ValueError(f"{path}: Livox CSV {k} column outside 0-{hi}")
    t_ns, carry = _livox_times(rec["lidar"], rec["ts"], rec["dtype"], interval_ns, carry, path)
    if origin is None:
        origin = int(t_ns.min()) if len(t_ns) else 0
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
    r = PointRecording(pts, seconds_since(t_ns, origin, source=path), time_ns=t_ns, reflectivity=rec["refl"], tag=rec["tag"],
                       device={"type": "livox", "lidar_index": sorted({int(v) for v in np.unique(rec["lidar"])})},
                       metadata={"format": "livox_csv", "time_origin_ns": origin,
                                 "time_source": "package timestamp + record position x point interval",
                                 "data_types": sorted({int(v) for v in np.unique(rec["dtype"])})})
    return r, carry, origin


def read_livox_csv(path, *, point_interval_ns=None, limits=None) -> PointRecording:
    path = os.fspath(path)
    limits = resolve(limits)
    point_interval_ns = options.interval_ns(point_interval_ns)
    if not is_livox_csv(path):
        raise ValueError(f"{path}: not a Livox Viewer CSV export (header {_first_line(path)[:80]!r})")
    chunks = _livox_chunks(path, limits.max_points + 1)
    rec = next(chunks, None)
    chunks.close()
    if rec is None:
        rec = np.zeros(0, _LIVOX_DTYPE)
    if len(rec) > limits.max_points:
        limits.check_points(path, "the Livox CSV file (at least)", len(rec))
    return _livox_recording(path, rec, point_interval_ns, None, None)[0]


def iter_livox_csv(path, *, chunk_rows=1_000_000, point_interval_ns=None, limits=None):
    path = os.fspath(path)
    limits = resolve(limits)
    point_interval_ns = options.interval_ns(point_interval_ns)
    chunk_rows = options.count("chunk_rows", chunk_rows, allow_none=False, minimum=1)
    limits.check_points(path, "a chunk of chunk_rows", chunk_rows)
    if not is_livox_csv(path):
        raise ValueError(f"{path}: not a Livox Viewer CSV export")
    carry = origin = None
    for rec in _livox_chunks(path, chunk_rows):
        r, carry, origin = _livox_recording(path, rec, point_interval_ns, carry, origin)
        yield r


# ----------------------------------------------------------------------------- plain text
def _sniff(line):
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None   # whitespace


def _is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def _cells(line, delim):
    cells = [c.strip().strip('"') for c in (line.split(delim) if delim else line.split())]
    # A delimiter at the end of every row (``x,y,z,intensity,``) leaves empty trailing cells.
    while len(cells) > 1 and cells[-1] == "":
        cells.pop()
    return cells


def _column_spec(path, columns, n_cells):
    """The user's ``columns``: a list of names (in order; '' ignores a column), or {name: index}."""
    if isinstance(columns, str):
        columns = [c.strip() for c in columns.split(",")]
        if columns and columns[-1] == "" and len(columns) > 1:
            columns.pop()
    if isinstance(columns, dict):
        out = {}
        for name, idx in columns.items():
            if not isinstance(name, str) or not name:
                raise ValueError(f"columns: names must be non-empty strings, got {name!r}")
            if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)):
                raise ValueError(f"columns: the index of {name!r} must be an integer, got {idx!r}")
            if not 0 <= int(idx) < n_cells:
                raise ValueError(f"{path}: columns: index {int(idx)} of {name!r} out of range "
                                 f"(the file has {n_cells} columns, 0-{n_cells - 1})")
            if int(idx) in out.values():
                raise ValueError(f"columns: index {int(idx)} given twice")
            out[name] = int(idx)
        return out
    if isinstance(columns, (list, tuple)):
        if not all(isinstance(c, str) for c in columns):
            raise ValueError(f"columns: a list of column names (strings), got {columns!r}")
        if len(columns) > n_cells:
            raise ValueError(f"{path}: columns names {len(columns)} columns, the file has {n_cells}")
        named = [c.strip() for c in columns if c.strip()]
        if len(set(named)) != len(named):
            raise ValueError(f"columns: a name given twice ({', '.join(columns)})")
        return {c.strip(): i for i, c in enumerate(columns) if c.strip()}
    raise ValueError(f"columns must be a list or comma string of names, or a dict of name -> index, "
                     f"got {type(columns).__name__}")


def read_text(path, *, columns=None, x=None, y=None, z=None, time_column=None, time_unit=None,
              delimiter="auto", header="auto", require_time=False, max_points=None, limits=None) -> PointRecording:
    """Read a plain XYZ/CSV/TXT point list.

    columns: the columns' names in order (a list, tuple or comma string; '' ignores a column;
    overrides the header line), or a dict of numbered columns such as ``{"x": 0, "y": 1, "z": 2,
    "time": 3}`` (0-based; the others are ignored). Without either, the header line names the
    columns, and a file without one has x, y, z first. x, y, z, time_column: a column name or
    0-based index each. A column is the time only when ``time_column`` says so or its name is
    a time name (t, time, times, timestamp, offset_time, gps_time); otherwise the recording has
    no per-point time (``has_time`` False, times zero). time_unit: 's' (default for floats),
    'ms', 'us' or 'ns'. A delimiter ending every row is allowed.
    """
    path = os.fspath(path)
    limits = resolve(limits)
    max_points = options.count("max_points", max_points)
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be one of {', '.join(TIME_UNITS)}, got {time_unit!r}")
    first = ""
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.strip() and not line.lstrip().startswith(("#", "//")):
                first = line.strip().lstrip("\ufeff")
                break
    if not first:
        raise ValueError(f"{path}: no data in the text file")
    if delimiter != "auto" and delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ValueError(f"delimiter must be one character, 'auto' or None (whitespace), got {delimiter!r}")
    delim = _sniff(first) if delimiter == "auto" else delimiter
    cells = _cells(first, delim)
    has_header = (not all(_is_number(c) for c in cells)) if header == "auto" else bool(header)
    if columns is not None:
        spec = _column_spec(path, columns, len(cells))
    elif has_header:
        spec = {}
        for i, c in enumerate(cells):
            if c and c not in spec:
                spec[c] = i
    else:
        spec = {"x": 0, "y": 1, "z": 2} if len(cells) >= 3 else {}
        spec.update({f"c{i}": i for i in range(3, len(cells))})
    names = list(spec)
    if len(cells) < 3:
        raise ValueError(f"{path}: {len(cells)} column(s); a point list needs x, y, z")

    def col(spec_, what):
        if spec_ is None:
            return None
        if isinstance(spec_, (int, np.integer)) and not isinstance(spec_, bool):
            i = int(spec_)
            by_index = {v: k for k, v in spec.items()}
            if not 0 <= i < len(cells):
                raise ValueError(f"{path}: {what} index {i} out of range (0-{len(cells) - 1})")
            if i not in by_index:   # an unnamed column the user points at
                spec[f"c{i}"] = i
                names.append(f"c{i}")
                return f"c{i}"
            return by_index[i]
        if not isinstance(spec_, str):
            raise ValueError(f"{what} must be a column name or a 0-based index, got {spec_!r}")
        if spec_ not in spec:
            raise ValueError(f"{path}: no column {spec_!r} (columns: {', '.join(names)})")
        return spec_

    low = {n.lower(): n for n in names}
    sel = {"x": col(x, "x") or low.get("x"), "y": col(y, "y") or low.get("y"), "z": col(z, "z") or low.get("z")}
    if None in sel.values():
        raise ValueError(f"{path}: cannot find x, y, z columns (columns: {', '.join(names)}); "
                         f"name them with columns= (e.g. columns='x,y,z,intensity' or {{'x': 0, 'y': 1, 'z': 2}}) "
                         f"or pass x=, y=, z=")
    tname = col(time_column, "time_column")
    if tname is None:
        tname = next((low[n] for n in TIME_NAMES if n in low), None)
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        lines = (ln for ln in f if ln.strip() and not ln.lstrip().startswith(("#", "//")))
        if has_header:
            next(lines, None)
        cap = limits.max_points + 1 if max_points is None else min(max_points, limits.max_points + 1)
        rows = list(itertools.islice(lines, cap))
    limits.check_points(path, "the text file" + (" (at least)" if len(rows) > limits.max_points else ""), len(rows))
    order = sorted(spec, key=spec.get)
    usecols = [spec[nm] for nm in order]
    if not rows:
        data = {nm: np.zeros(0) for nm in order}
    else:
        try:
            arr = np.loadtxt(rows, delimiter=delim, dtype=np.float64, usecols=usecols, ndmin=2, quotechar='"')
        except ValueError as e:
            raise ValueError(f"{path}: bad row in the text data ({e})") from None
        data = {nm: arr[:, i] for i, nm in enumerate(order)}
        ints = [nm for nm in order if nm.lower() == "time_ns" or (nm == tname and time_unit == "ns")]
        for nm in ints:
            # Nanoseconds as integers; beyond 2**53 a float64 drops digits, so parse the column again.
            col_t = data[nm]
            if not np.isfinite(col_t).all():
                raise ValueError(f"{path}: time column {nm} holds NaN or inf")
            if nm.lower() == "time_ns" or np.abs(col_t).max() >= 2.0 ** 53:
                try:
                    col_t = np.loadtxt(rows, delimiter=delim, dtype=np.int64, usecols=(spec[nm],), ndmin=1,
                                       quotechar='"')
                except ValueError as e:
                    raise ValueError(f"{path}: time column {nm} is not integer nanoseconds in int64 ({e})") from None
            elif (col_t == np.round(col_t)).all():
                col_t = col_t.astype(np.int64)
            data[nm] = col_t
    fields = {"x": data[sel["x"]], "y": data[sel["y"]], "z": data[sel["z"]]}
    for k, v in data.items():
        if k in sel.values() or k.lower() in ("x", "y", "z"):
            continue
        fields[k] = v
    if tname is None:   # a column named like a time but not chosen must not be picked up later
        time_field = None
    else:
        time_field = tname
    rec = recording_from_fields(fields, source=path, fmt="text", time_field=time_field, time_unit=time_unit,
                                require_time=require_time, metadata={"columns": names})
    if max_points is not None:
        rec.metadata["limited_to_max_points"] = int(max_points)
    return rec
