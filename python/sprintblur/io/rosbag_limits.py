"""Bounded decompression inside rosbags, so that a small compressed bag cannot take the machine.

rosbags inflates a ROS 2 bag with zstd FILE compression into a temporary folder, a zstd
MESSAGE-compressed message, an MCAP chunk and a ROS 1 bz2/lz4 chunk in memory, each without
a bound. ``bounded(max_bytes)`` is a context in which every one of these stops past
``max_bytes`` bytes of output with ``DecompressionLimit`` (a ValueError); outside it they
behave as rosbags' own. The decompressors are replaced in rosbags' modules once (by
``install``); the bound is per thread.
"""
from __future__ import annotations

import bz2
import contextlib
import threading

from .limits import how_to_raise

_state = threading.local()
_lock = threading.Lock()
_installed = False


class DecompressionLimit(ValueError):
    """Decompressed data passed the reading budget."""


def _limit():
    return getattr(_state, "max_bytes", None)


def _refuse(what, limit):
    raise DecompressionLimit(f"{what} inflates past {limit:,} bytes, beyond the reading limit "
                             f"max_bytes={limit:,}; {how_to_raise('max_bytes')}")


@contextlib.contextmanager
def bounded(max_bytes: int):
    """Within this context (this thread), rosbags' decompression stops past ``max_bytes``."""
    install()
    old = _limit()
    _state.max_bytes = int(max_bytes)
    try:
        yield
    finally:
        _state.max_bytes = old


def _zstd_bounded(zstd, data, limit, what):
    out, data = [], bytes(data)
    total = 0
    while data:
        d = zstd.ZstdDecompressor()
        chunk = d.decompress(data, max_length=limit - total + 1)
        total += len(chunk)
        out.append(chunk)
        if total > limit:
            _refuse(what, limit)
        if not d.eof:
            if d.needs_input:
                raise zstd.ZstdError("zstd data ends inside a frame")
            _refuse(what, limit)
        data = d.unused_data
    return b"".join(out)


class _ZstdProxy:
    """Stands for the zstd module in rosbags' ROS 2 reader: bounded ``decompress`` and ``open``."""

    def __init__(self, real):
        self._real = real

    def __getattr__(self, name):
        return getattr(self._real, name)

    def decompress(self, data, *args, **kwargs):
        limit = _limit()
        if limit is None or args or kwargs:
            return self._real.decompress(data, *args, **kwargs)
        return _zstd_bounded(self._real, data, limit, "a zstd-compressed bag message")

    def open(self, file, mode="rb", *args, **kwargs):
        f = self._real.open(file, mode, *args, **kwargs)
        limit = _limit()
        return f if limit is None or "r" not in mode else _BoundedFile(f, limit)


class _BoundedFile:
    """A read-only file that refuses to give more than ``limit`` bytes in all."""

    def __init__(self, f, limit):
        self._f, self._limit, self._n = f, limit, 0

    def read(self, size=-1):
        want = self._limit - self._n + 1 if size is None or size < 0 else min(size, self._limit - self._n + 1)
        data = self._f.read(want)
        self._n += len(data)
        if self._n > self._limit:
            _refuse("a zstd-compressed bag file", self._limit)
        return data

    def __getattr__(self, name):
        return getattr(self._f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()


def _wrap_plain(fn, what, bounded_fn):
    def call(data, *rest):
        limit = _limit()
        if limit is None:
            return fn(data, *rest)
        return bounded_fn(data, limit, what)
    return call


def _streams_bounded(new_decompressor, truncated, data, limit, what):
    """Inflate back-to-back compressed streams, refusing past ``limit`` bytes before allocating them."""
    out, data, total = [], bytes(data), 0
    while data:
        d = new_decompressor()
        chunk = d.decompress(data, max_length=limit - total + 1)
        total += len(chunk)
        out.append(chunk)
        if total > limit or not (d.eof or d.needs_input):
            _refuse(what, limit)
        if not d.eof:
            raise truncated
        data = d.unused_data
    return b"".join(out)


def _bz2_bounded(data, limit, what):
    return _streams_bounded(bz2.BZ2Decompressor, OSError("bz2 data ends inside a stream"), data, limit, what)


def _lz4_bounded(data, limit, what):
    import lz4.frame

    return _streams_bounded(lz4.frame.LZ4FrameDecompressor, RuntimeError("lz4 data ends inside a frame"),
                            data, limit, what)


def install():
    """Put the bounded decompressors into rosbags' modules (once; unbounded outside ``bounded``)."""
    global _installed
    if _installed:
        return
    with _lock:
        if _installed:
            return
        from rosbags.rosbag1 import reader as r1
        from rosbags.rosbag2 import reader as r2
        from rosbags.rosbag2 import storage_mcap as mc

        r2.zstd = _ZstdProxy(r2.zstd)
        real_zstd = r2.zstd._real
        for key, bounded_fn in (("bz2", _bz2_bounded), ("lz4", _lz4_bounded)):
            if key in r1.decompressors:
                r1.decompressors[key] = _wrap_plain(r1.decompressors[key], f"a {key}-compressed ROS 1 chunk",
                                                    bounded_fn)
        if "zstd" in mc.DECOMPRESSORS:
            mc.DECOMPRESSORS["zstd"] = _wrap_plain(mc.DECOMPRESSORS["zstd"], "a zstd-compressed MCAP chunk",
                                                   lambda d, lim, w: _zstd_bounded(real_zstd, d, lim, w))
        if "lz4" in mc.DECOMPRESSORS:
            mc.DECOMPRESSORS["lz4"] = _wrap_plain(mc.DECOMPRESSORS["lz4"], "an lz4-compressed MCAP chunk",
                                                  _lz4_bounded)
        _installed = True
