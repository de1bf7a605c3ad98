"""``read(path)``: one entry point for every supported point-cloud file.

The reader is chosen by the file's content first (magic bytes), then by its extension;
a content that contradicts the extension wins and is noted in ``metadata["detected"]``.
Options are passed to the chosen reader (see each reader for the ones it takes).
"""
from __future__ import annotations

import inspect
import os

from . import options as _options

from .limits import resolve as resolve_limits
from .recording import PointRecording

_EXT = {".lvx": "lvx", ".lvx2": "lvx2", ".las": "las", ".laz": "las", ".pcd": "pcd", ".ply": "ply",
        ".bag": "rosbag", ".db3": "rosbag", ".mcap": "rosbag", ".npy": "npy", ".npz": "npz",
        ".csv": "text", ".txt": "text", ".xyz": "text", ".pts": "text", ".asc": "text"}


def _sniff(path) -> str | None:
    """The format a file's content says it is (None when the content decides nothing)."""
    if os.path.isdir(path):
        if os.path.exists(os.path.join(path, "metadata.yaml")):
            return "rosbag"
        raise ValueError(f"{path}: a directory, and not a ROS 2 bag (no metadata.yaml)")
    with open(path, "rb") as f:
        head = f.read(512)
    if head.startswith(b"livox_tech"):
        return "lvx2" if len(head) > 16 and head[16] == 2 else "lvx"
    if head.startswith(b"LASF"):
        return "las"
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"PK\x03\x04"):
        return "npz"
    if head.startswith(b"#ROSBAG V2.0") or head.startswith(b"\x89MCAP") or head.startswith(b"SQLite format 3\0"):
        return "rosbag"
    if head.startswith(b"ply\n") or head.startswith(b"ply\r\n"):
        return "ply"
    text = head.lstrip()
    if text.startswith(b"# .PCD") or text.startswith(b"VERSION") or b"\nFIELDS " in head[:512] and b"\nVERSION" in head:
        return "pcd"
    if head.startswith(b"Version,Slot ID,LiDAR Index"):
        return "livox_csv"
    return None


def detect_format(path) -> str:
    """The reader ``read`` would use: lvx, lvx2, las, pcd, ply, rosbag, npy, npz, livox_csv or text."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    by_content = _sniff(path)
    if by_content:
        return by_content
    ext = os.path.splitext(path)[1].lower()
    if ext in _EXT and _EXT[ext] != "text":
        raise ValueError(f"{path}: extension {ext} but the content is not {_EXT[ext].upper()} (bad magic bytes)")
    if ext in _EXT:
        return "text"
    raise ValueError(f"{path}: unknown point-cloud format (extension {ext or 'none'}, content not recognised)")


def _readers():
    from . import las, livox_csv, lvx, numpy_formats, pcd, ply, rosbag
    return {"lvx": lvx.read_lvx, "lvx2": lvx.read_lvx2, "las": las.read_las, "pcd": pcd.read_pcd,
            "ply": ply.read_ply, "rosbag": rosbag.read_bag, "npy": numpy_formats.read_npy,
            "npz": numpy_formats.read_npz, "livox_csv": livox_csv.read_livox_csv, "text": livox_csv.read_text}


# Options every reader takes: the reading budget.
_BUDGET = ("limits", "max_bytes")
# Options of the text readers that the command line forwards; other readers refuse them by name.
TEXT_OPTIONS = ("columns", "time_column", "time_unit")


def _check_options(path, fmt, fn, options, extra=()):
    params = [p for p in inspect.signature(fn).parameters if p != "path"]
    bad = [k for k in options if k not in params and k not in extra]
    if bad:
        text = [k for k in bad if k in TEXT_OPTIONS]
        if text:
            raise ValueError(f"{path}: the {fmt} format takes no {', '.join(text)} option (only plain XYZ/CSV/TXT "
                             f"point lists do; this reader takes: {', '.join(params) or 'none'})")
        raise ValueError(f"{path}: the {fmt} reader takes no option {', '.join(bad)} "
                         f"(it takes: {', '.join(params) or 'none'})")


def _budget(options):
    """Fold ``max_bytes`` into one ``limits`` (resolved with the environment)."""
    max_bytes = options.pop("max_bytes", None)
    options["limits"] = resolve_limits(options.pop("limits", None), max_bytes=max_bytes)
    return options


def read(path, format: str | None = None, **options) -> PointRecording:
    """Read a point-cloud file into a PointRecording.

    format: force a reader (one of ``detect_format``'s names) instead of detecting it.
    options: passed to that reader; an option it does not take is refused (ValueError). Every
    reader takes ``limits`` (a ``sprintblur.io.limits.Limits`` or a dict of it) and ``max_bytes``,
    the reading budget; see ``sprintblur.io.limits``.
    """
    path = os.fspath(path)
    fmt = format or detect_format(path)
    readers = _readers()
    if fmt not in readers:
        raise ValueError(f"unknown format {fmt!r} (known: {', '.join(readers)})")
    fn = readers[fmt]
    _check_options(path, fmt, fn, options, extra=_BUDGET)
    rec = fn(path, **_budget(options))
    ext = os.path.splitext(path)[1].lower()
    rec.metadata.setdefault("source", path)
    rec.metadata["detected"] = fmt
    if ext in _EXT and _EXT[ext] not in (fmt, "text") and not (fmt == "livox_csv" and _EXT[ext] == "text"):
        rec.metadata["extension_mismatch"] = ext
    return rec


# The formats read piece by piece: the module and function of each.
_STREAMED = {"lvx": ("lvx", "iter_lvx"), "lvx2": ("lvx", "iter_lvx2"), "las": ("las", "iter_las"),
             "livox_csv": ("livox_csv", "iter_livox_csv"), "rosbag": ("rosbag", "iter_bag_recordings")}
STREAMED_FORMATS = tuple(_STREAMED)


def iter_chunks(path, format: str | None = None, *, chunk_points: int = 1_000_000, **options):
    """Yield the file as consecutive PointRecordings of about ``chunk_points`` points.

    LVX v1.1 and LVX2 (by frames, from a memory map), LAS/LAZ (laspy chunks), Livox CSV (rows) and
    ROS bags (messages) are read piece by piece; the other formats are read once (binary PCD,
    PLY and .npy through a memory map) and handed out in slices.
    """
    path = os.fspath(path)
    fmt = format or detect_format(path)
    chunk_points = _options.count("chunk_points", chunk_points, allow_none=False, minimum=1)
    if fmt in _STREAMED:
        import importlib

        fn = getattr(importlib.import_module(f".{_STREAMED[fmt][0]}", __package__), _STREAMED[fmt][1])
        _check_options(path, fmt, fn, options, extra=_BUDGET)
        options = _budget(options)
    if fmt == "lvx":
        from .lvx import iter_lvx
        # A Tele-15 frame of 50 ms holds about 12,000 points.
        yield from iter_lvx(path, chunk_frames=max(1, chunk_points // 12_000), **options)
    elif fmt == "lvx2":
        from .lvx import iter_lvx2
        yield from iter_lvx2(path, chunk_frames=max(1, chunk_points // 10_000), **options)
    elif fmt == "las":
        from .las import iter_las
        yield from iter_las(path, chunk_points=chunk_points, **options)
    elif fmt == "livox_csv":
        from .livox_csv import iter_livox_csv
        yield from iter_livox_csv(path, chunk_rows=chunk_points, **options)
    elif fmt == "rosbag":
        from .rosbag import iter_bag_recordings
        # A Livox message of 100 ms holds about 24,000 points.
        yield from iter_bag_recordings(path, chunk_messages=max(1, chunk_points // 24_000), **options)
    else:
        rec = read(path, format=fmt, **options)
        if len(rec) == 0:
            yield rec
            return
        for a in range(0, len(rec), chunk_points):
            yield rec.subset(slice(a, a + chunk_points))
