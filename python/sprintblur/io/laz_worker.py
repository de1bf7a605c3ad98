"""The LAZ worker: a child process that decodes LAZ files for this one, and the framing between them.

Every LAZ file is decoded in a worker, never in the calling process. The LAZ backend (lazrs, Rust)
can be driven by crafted data into failures no Python handler survives: a point-format-7 stream
whose GPS-time decoder calls itself on every context switch it decodes overflowed the stack after
130,000 frames (a SIGSEGV), and a panic unwinds with a message only. In a worker, a crash becomes a
ValueError naming the file, and the next file gets a fresh worker. A panic leaves the worker
usable: it is safe Rust unwinding out of one decoder, each request opens its own reader, and a
worker that dies anyway is replaced. Plain LAS stays in the calling process.

The messages are frames: a 4-byte little-endian length, a JSON header of that length, then the raw
bytes of the arrays the header lists (C order, in the order listed). JSON and raw numbers cannot run
code when read, so a worker that a damaged file took over can at worst send a malformed frame, which
is a ValueError naming the file here; every size in a reply is checked against what was asked for
before anything is allocated.
"""
from __future__ import annotations

import contextlib
import json
import os
import struct
import threading

import numpy as np

from .recording import OPTIONAL_FIELDS, PointRecording

_HEADER_MAX = 1 << 20              # bytes of JSON in one frame (a reply's metadata is a few hundred)
_MESSAGE_MAX = 1 << 16             # characters of an error message sent back
_ARRAYS_MAX = 32
_METADATA_WIDTH_MAX = 32           # values a point in one metadata array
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
        raise Truncated(f"the {what} ends after {len(data)} of {n} bytes")
    return data


class Malformed(Exception):
    """A frame that does not follow the framing; turned into a ValueError naming the file."""


class Truncated(Malformed):
    """A frame cut short: a worker killed while writing, or one that stopped in the middle."""


def read_header(f) -> dict:
    """The JSON header of the next frame; EOFError when the stream ends before it."""
    (n,) = struct.unpack("<I", _read_exact(f, 4, "frame length", first=True))
    if n > _HEADER_MAX:
        raise Malformed(f"a header of {n:,} bytes, beyond {_HEADER_MAX:,}")
    try:
        header = json.loads(_read_exact(f, n, "header").decode("utf-8"))
    except (ValueError, RecursionError) as e:   # JSONDecodeError, UnicodeDecodeError, nesting
        raise Malformed(f"the header is not JSON ({type(e).__name__})") from None
    if not isinstance(header, dict):
        raise Malformed(f"the header is a JSON {type(header).__name__}, not an object")
    return header


def _count(value, what: str) -> int:
    if type(value) is not int or value < 0:
        raise Malformed(f"{what} is {_shown(value)}, not a count")
    return value


def _shown(value) -> str:
    s = repr(value)
    return s if len(s) <= 80 else s[:77] + "..."


def _read_array(f, entry, rows: int, part: str, name: str) -> np.ndarray:
    dtype = entry.get("dtype")
    if not isinstance(dtype, str) or dtype not in _DTYPES:
        raise Malformed(f"{part} {name!r} has dtype {_shown(dtype)}, not one of {', '.join(sorted(_DTYPES))}")
    shape = entry.get("shape")
    want = [rows, 3] if (part, name) == ("column", "points") else [rows]
    got = [_count(s, f"a dimension of {part} {name!r}") for s in shape] if isinstance(shape, list) else None
    # A metadata array may hold a few values a point (an extra-bytes dimension of 2 or 3 elements).
    if part == "metadata" and got is not None and len(got) == 2 and 1 <= got[1] <= _METADATA_WIDTH_MAX:
        want = [rows, got[1]]
    if got != want:
        raise Malformed(f"{part} {name!r} has shape {_shown(shape)}, expected {want}")
    a = np.empty(want, np.dtype(dtype))
    view, got = memoryview(a.reshape(-1).view(np.uint8)), 0
    while got < len(view):
        k = f.readinto(view[got:])
        if not k:
            raise Truncated(f"the data of {part} {name!r} ends after {got} of {len(view)} bytes")
        got += k
    return a


def read_reply(f, max_rows: int):
    """(kind, value) from the worker: value a PointRecording ("ok", "chunk"), an exception
    to raise ("error") or None. Raises EOFError when the worker closed the stream before a reply,
    Malformed when a reply breaks the framing or holds more than ``max_rows`` points."""
    header = read_header(f)
    kind = header.get("kind")
    if not isinstance(kind, str) or kind not in _REPLY_KINDS:
        raise Malformed(f"unknown reply kind {_shown(kind)}")
    arrays = header.get("arrays", [])
    if kind not in ("ok", "chunk") and arrays:
        raise Malformed(f"arrays in a reply of kind {kind!r}")
    if kind == "error":
        err = header.get("error")
        if not isinstance(err, dict) or not isinstance(err.get("message"), str) or \
                not isinstance(err.get("type"), str) or err["type"] not in _EXCEPTIONS:
            raise Malformed(f"an error reply without a known exception type and a message: {_shown(err)}")
        return kind, _EXCEPTIONS[err["type"]](err["message"])
    if kind not in ("ok", "chunk"):
        return kind, None
    return kind, _read_recording(f, header, arrays, max_rows)


def _read_recording(f, header, arrays, max_rows) -> PointRecording:
    rows = _count(header.get("rows"), "the point count")
    if rows > max_rows:
        raise Malformed(f"{rows:,} points, more than the {max_rows:,} asked for")
    meta, device, order = header.get("metadata"), header.get("device"), header.get("metadata_keys")
    if not isinstance(meta, dict) or not isinstance(device, dict):
        raise Malformed("a recording without metadata and device objects")
    if not isinstance(arrays, list) or len(arrays) > _ARRAYS_MAX:
        raise Malformed(f"the array list is {_shown(arrays)}")
    columns, meta_arrays = {}, {}
    for entry in arrays:
        if not isinstance(entry, dict) or entry.get("part") not in ("column", "metadata") or \
                not isinstance(entry.get("name"), str):
            raise Malformed(f"an array entry {_shown(entry)} without a part (column or metadata) and a name")
        part, name = entry["part"], entry["name"]
        into = columns if part == "column" else meta_arrays
        if part == "column" and name not in _COLUMNS:
            raise Malformed(f"unknown column {name!r}")
        if name in into or (part == "metadata" and name in meta):
            raise Malformed(f"{part} {name!r} sent twice")
        into[name] = _read_array(f, entry, rows, part, name)
    if "points" not in columns or "times" not in columns:
        raise Malformed("a recording without points and times")
    if not isinstance(order, list) or not all(isinstance(k, str) for k in order) or \
            len(order) != len(meta) + len(meta_arrays) or set(order) != set(meta) | set(meta_arrays):
        raise Malformed("the metadata keys do not match the metadata sent")
    metadata = {k: meta_arrays[k] if k in meta_arrays else meta[k] for k in order}
    try:
        return PointRecording(**columns, device=device, metadata=metadata)
    except (ValueError, TypeError) as e:   # pragma: no cover - the shapes and dtypes are checked above
        raise Malformed(f"not a recording ({e})") from None


def write_reply(f, kind, value):
    header = {"kind": kind}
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


class Worker:
    """A child process decoding LAZ files on request (see above); idle ones are kept for reuse."""

    COMMAND = ("-c", "from sprintblur.io.laz_worker_main import worker_main; worker_main()")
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

    def _retire(self, kill: bool = False):
        """Let the worker go: it ends at the end of its requests; ``kill`` ends it at once (one whose
        reply was refused part-way may be blocked writing the rest, and would never read the end)."""
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        if not kill:
            with contextlib.suppress(Exception):
                self.proc.wait(timeout=10)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def _ask(self, path, request, max_rows=0):
        try:
            _write_frame(self.proc.stdin, request)
            reply = read_reply(self.proc.stdout, max_rows)
        except Malformed as e:
            # A cut frame: the worker died or is dying (its returncode says which); any other
            # refusal: it is still writing, and is stopped.
            self._retire(kill=not isinstance(e, Truncated))
            if not (isinstance(e, Truncated) and self.proc.returncode):   # else it died while writing
                raise ValueError(f"{path}: cannot read LAZ (the LAZ worker sent a malformed reply: {e})") from None
            self._crashed(path)
        except (EOFError, OSError, ValueError):
            self._retire()
            self._crashed(path)
        return reply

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
        kind, value = w._ask(path, request, rows)
        if kind not in ("ok", "error"):
            w._unexpected(path, kind, "a read")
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
                kind, value = w._ask(path, request, rows)
                request = {"op": "next"}
                if kind in ("error", "end"):
                    done = True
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
                    w._ask(path, {"op": "drop"})
                    w._give_back()
