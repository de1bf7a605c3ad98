"""An LVX v1.1 recording written as the packets arrive.

The headers are those of ``sprintblur.io.lvx`` (public and private header, device info); each
LVX frame (``frame_duration_ms`` of package time) is written whole with its 24-byte frame header
and flushed, so what was received is on disk even if the processing falls behind or the program
is stopped. While recording the file is ``<name>.part``; ``close`` renames it to its final name
(a rename: a reader sees either no file or the complete one). After a kill the ``.part`` file
holds every frame written so far and reads with ``allow_truncated``.
"""
from __future__ import annotations

import os

from . import records as lvxfmt
from .records import DeviceInfo


class LvxStreamWriter:
    def __init__(self, path, device: DeviceInfo | None = None, frame_duration_ms: int = 50):
        self.path = os.fspath(path)
        if os.path.lexists(self.path):
            raise FileExistsError(f"{self.path} exists")
        self.part = self.path + ".part"
        if not 0 < int(frame_duration_ms) < 2 ** 32:
            raise ValueError("frame_duration_ms must be a positive u32")
        self.frame_ns = int(frame_duration_ms) * 1_000_000
        self.device = device or DeviceInfo()
        self._f = open(self.part, "xb")
        head = (lvxfmt.PUBLIC_HEADER.pack(lvxfmt.SIGNATURE, 1, 1, 0, 0, lvxfmt.MAGIC)
                + lvxfmt.PRIVATE_HEADER.pack(int(frame_duration_ms), 1) + self.device.pack())
        self._f.write(head)
        self._f.flush()
        self.offset = len(head)
        self.frames = 0
        self.packages = 0
        self._body: list = []
        self._first_ns = None

    def add(self, packet: bytes, timestamp_ns: int) -> None:
        """One data packet as received (18-byte header and records)."""
        if self._first_ns is not None and not (0 <= timestamp_ns - self._first_ns < self.frame_ns):
            self.flush_frame()
        if self._first_ns is None:
            self._first_ns = timestamp_ns
        self._body.append(bytes((self.device.device_index,)) + bytes(packet))
        self.packages += 1

    def flush_frame(self) -> None:
        if not self._body:
            return
        body = b"".join(self._body)
        nxt = self.offset + lvxfmt.FRAME_HEADER.size + len(body)
        self._f.write(lvxfmt.FRAME_HEADER.pack(self.offset, nxt, self.frames) + body)
        self._f.flush()
        self.offset = nxt
        self.frames += 1
        self._body, self._first_ns = [], None

    def close(self) -> str:
        """Write what is left, sync and give the file its final name; returns that name."""
        if self._f.closed:
            return self.path
        self.flush_frame()
        os.fsync(self._f.fileno())
        self._f.close()
        if os.path.lexists(self.path):
            raise FileExistsError(f"{self.path} appeared while recording; the recording stays in {self.part}")
        os.rename(self.part, self.path)
        return self.path
