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

from .recording import TIME_NAMES, TIME_UNITS, PointRecording, recording_from_fields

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


def _livox_times(lidar, ts, dtype, interval_ns, carry=None):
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
    t = ts + (pos // k) * step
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
    t_ns, carry = _livox_times(rec["lidar"], rec["ts"], rec["dtype"], interval_ns, carry)
    if origin is None:
        origin = int(t_ns.min()) if len(t_ns) else 0
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
    r = PointRecording(pts, (t_ns - origin) * 1e-9, time_ns=t_ns, reflectivity=rec["refl"], tag=rec["tag"],
                       device={"type": "livox", "lidar_index": sorted({int(v) for v in np.unique(rec["lidar"])})},
                       metadata={"format": "livox_csv", "time_origin_ns": origin,
                                 "time_source": "package timestamp + record position x point interval",
                                 "data_types": sorted({int(v) for v in np.unique(rec["dtype"])})})
    return r, carry, origin


def read_livox_csv(path, *, point_interval_ns=None) -> PointRecording:
    path = os.fspath(path)
    if not is_livox_csv(path):
        raise ValueError(f"{path}: not a Livox Viewer CSV export (header {_first_line(path)[:80]!r})")
    recs = list(_livox_chunks(path, None))
    rec = recs[0] if recs else np.zeros(0, _LIVOX_DTYPE)
    return _livox_recording(path, rec, point_interval_ns, None, None)[0]


def iter_livox_csv(path, *, chunk_rows=1_000_000, point_interval_ns=None):
    path = os.fspath(path)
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


def read_text(path, *, columns=None, x=None, y=None, z=None, time_column=None, time_unit=None,
              delimiter="auto", header="auto", require_time=False, max_points=None) -> PointRecording:
    """Read a plain XYZ/CSV/TXT point list.

    columns: names to give the columns when the file has no header. x, y, z, time_column:
    a column name or 0-based index each (default: found by name; without a header the
    columns are x, y, z[, t]). time_unit: 's' (default for floats), 'ms', 'us' or 'ns'.
    """
    path = os.fspath(path)
    first = ""
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.strip() and not line.lstrip().startswith(("#", "//")):
                first = line.strip().lstrip("\ufeff")
                break
    if not first:
        raise ValueError(f"{path}: no data in the text file")
    delim = _sniff(first) if delimiter == "auto" else delimiter
    cells = [c.strip() for c in (first.split(delim) if delim else first.split())]
    has_header = (not all(_is_number(c) for c in cells)) if header == "auto" else bool(header)
    if has_header:
        names = [c.strip().strip('"') for c in cells]
    elif columns is not None:
        names = list(columns)
    else:
        names = ["x", "y", "z", "t"][:len(cells)] + [f"c{i}" for i in range(4, len(cells))]
    if len(names) != len(cells):
        raise ValueError(f"{path}: {len(names)} column names for {len(cells)} columns")

    def col(spec, default):
        if spec is None:
            return default
        if isinstance(spec, (int, np.integer)):
            if not 0 <= spec < len(names):
                raise ValueError(f"{path}: column index {spec} out of range (0-{len(names) - 1})")
            return names[spec]
        if spec not in names:
            raise ValueError(f"{path}: no column {spec!r} (columns: {', '.join(names)})")
        return spec

    low = {n.lower(): n for n in names}
    sel = {"x": col(x, low.get("x")), "y": col(y, low.get("y")), "z": col(z, low.get("z"))}
    if None in sel.values():
        raise ValueError(f"{path}: cannot find x, y, z columns (columns: {', '.join(names)}); pass x=, y=, z=")
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be one of {', '.join(TIME_UNITS)}, got {time_unit!r}")
    tcol = col(time_column, None)
    rows = []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        lines = (ln for ln in f if ln.strip() and not ln.lstrip().startswith(("#", "//")))
        if has_header:
            next(lines, None)
        rows = list(itertools.islice(lines, max_points)) if max_points is not None else list(lines)
    if not rows:
        data = {nm: np.zeros(0) for nm in names}
    else:
        try:
            arr = np.loadtxt(rows, delimiter=delim, dtype=np.float64, ndmin=2)
        except ValueError as e:
            raise ValueError(f"{path}: bad row in the text data ({e})") from None
        if arr.shape[1] != len(names):
            raise ValueError(f"{path}: {arr.shape[1]} values a row, {len(names)} columns")
        data = {nm: arr[:, i] for i, nm in enumerate(names)}
        if "time_ns" in low:   # integer nanoseconds: every digit matters
            i = names.index(low["time_ns"])
            data[low["time_ns"]] = np.loadtxt(rows, delimiter=delim, dtype=np.int64, usecols=(i,), ndmin=1)
        tname = tcol or next((low[n] for n in TIME_NAMES if n in low), None)
        if tname is not None and time_unit == "ns":
            # Nanoseconds as integers; beyond 2**53 a float64 drops digits, so parse the column again.
            col_t = data[tname]
            if np.abs(col_t).max() >= 2.0 ** 53:
                col_t = np.loadtxt(rows, delimiter=delim, dtype=np.int64, usecols=(names.index(tname),), ndmin=1)
            elif (col_t == np.round(col_t)).all():
                col_t = col_t.astype(np.int64)
            data[tname] = col_t
    fields = {"x": data[sel["x"]], "y": data[sel["y"]], "z": data[sel["z"]]}
    fields.update({k: v for k, v in data.items() if k not in sel.values() and k.lower() not in ("x", "y", "z")})
    rec = recording_from_fields(fields, source=path, fmt="text", time_field=tcol, time_unit=time_unit,
                                require_time=require_time, metadata={"columns": names})
    if max_points is not None:
        rec.metadata["limited_to_max_points"] = int(max_points)
    return rec
