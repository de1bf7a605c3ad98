"""Atomic file output: write to a temporary file beside the target, then move it in place.

A reader of the target sees either the old file or the complete new one, never a partial
write; an interrupted write leaves no stray file behind. Without ``overwrite`` an existing
target is refused, and the final step uses a hard link so that a file appearing between the
check and the move is still not replaced.
"""
from __future__ import annotations

import contextlib
import os
import tempfile


def _default_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_target(path, overwrite: bool = False, protect=()) -> str:
    """Refuse a target that exists (unless ``overwrite``) or that is one of ``protect`` (inputs)."""
    path = os.fspath(path)
    for p in protect:
        p = os.fspath(p)
        if os.path.exists(p) and os.path.exists(path) and os.path.samefile(p, path):
            raise ValueError(f"{path}: refusing to write over the input file {p}")
        if os.path.abspath(p) == os.path.abspath(path):
            raise ValueError(f"{path}: refusing to write over the input file {p}")
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a directory")
    if os.path.lexists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    return path


@contextlib.contextmanager
def atomic_path(path, overwrite: bool = False, protect=()):
    """Yield a temporary path in the target's directory; on success it becomes ``path``."""
    path = check_target(path, overwrite, protect)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _default_mode())
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)        # fails if the target appeared meanwhile
            except FileExistsError:
                raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
            except OSError:
                # Filesystems without hard links: fall back to a checked replace.
                if os.path.lexists(path):
                    raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
                os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", overwrite: bool = False, protect=(), **kwargs):
    """``open()`` for writing, atomically (see ``atomic_path``)."""
    if not any(c in mode for c in "wx"):
        raise ValueError(f"atomic_open is for writing, got mode {mode!r}")
    with atomic_path(path, overwrite, protect) as tmp:
        with open(tmp, mode.replace("x", "w"), **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
