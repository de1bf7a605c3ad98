"""Atomic output: files and whole sets of files written beside the target, then moved in place.

A reader of the target sees either the old output or the complete new one, never a partial
write. Without ``overwrite`` an existing target is refused, and the final step uses a hard
link (files) or a rename onto a missing or empty folder (folders) so that a target appearing
between the check and the move is still not replaced.

Temporary names are ``.<target name>.sprintblur-tmp-<pid>-<random>`` beside the target (the
same filesystem, so the move is a rename). A process killed mid-write leaves only such a hidden
name; the next write to the same target removes the ones whose process is gone.

``output_folder`` publishes a folder of outputs at once. Every folder it writes holds a small
manifest (``sprintblur-manifest.json``) listing its files; an existing folder is replaced only
when it is empty or holds nothing but the files its manifest lists, so files the user put
there are never deleted. ``output_files`` publishes several files beside each other (one file
and its tables) from one temporary folder, the main file last.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import secrets
import shutil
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


TMP_TAG = ".sprintblur-tmp-"
MANIFEST = "sprintblur-manifest.json"
_LEFTOVER = re.compile(r"\.sprintblur-(?:tmp|old)-(\d+)-")


def _tmp_prefix(path, tag=TMP_TAG) -> str:
    return f".{os.path.basename(path)}{tag}{os.getpid()}-"


def temp_prefix(path) -> str:
    """The start of a temporary name for ``path`` that ``clean_leftovers`` recognises."""
    return _tmp_prefix(os.fspath(path))


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def clean_leftovers(path) -> list:
    """Remove the temporary files and folders that a killed earlier write to ``path`` left
    beside it (recognised by name; those of a process still running are left alone)."""
    path = os.path.abspath(os.fspath(path))
    directory, name = os.path.split(path)
    removed = []
    try:
        entries = os.listdir(directory)
    except OSError:
        return removed
    start = f".{name}.sprintblur-"
    for entry in entries:
        if not entry.startswith(start):
            continue
        m = _LEFTOVER.match(entry, len(name) + 1)
        if m is None or _alive(int(m.group(1))):
            continue
        full = os.path.join(directory, entry)
        try:
            if os.path.isdir(full) and not os.path.islink(full):
                shutil.rmtree(full)
            else:
                os.unlink(full)
            removed.append(full)
        except OSError:
            pass
    return removed


def _place(staged: str, path: str, overwrite: bool) -> None:
    """Move a finished file to ``path``: replacing only with ``overwrite``, and never a target
    that appeared while it was written."""
    if overwrite:
        os.replace(staged, path)
        return
    try:
        os.link(staged, path)        # fails if the target appeared meanwhile
    except FileExistsError:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
    except OSError:
        # Filesystems without hard links: a checked replace.
        if os.path.lexists(path):
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
        os.replace(staged, path)


@contextlib.contextmanager
def atomic_path(path, overwrite: bool = False, protect=()):
    """Yield a temporary path in the target's directory; on success it becomes ``path``."""
    path = check_target(path, overwrite, protect)
    directory = os.path.dirname(os.path.abspath(path))
    clean_leftovers(path)
    # The target's extension ends the temporary name too: writers that choose the encoding by
    # extension (LAZ) see the real one.
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=os.path.splitext(path)[1], dir=directory)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _default_mode())
        _place(tmp, path, overwrite)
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


def _dir_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


def _listing(folder) -> list:
    """Relative paths of everything in ``folder`` but its directories, sorted."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = os.path.relpath(root, folder)
        for name in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            out.append(name if rel == "." else os.path.join(rel, name))
    return sorted(out)


def folder_state(path) -> tuple:
    """('missing' | 'empty' | 'ours' | 'foreign', detail): whether ``path`` may be replaced.

    'ours': a folder whose manifest lists every file in it; 'foreign': anything else that is not
    empty (detail names a file sprintblur did not write, or says what is wrong)."""
    path = os.fspath(path)
    if not os.path.lexists(path):
        return "missing", ""
    if os.path.islink(path) or not os.path.isdir(path):
        return "foreign", "it is not a folder"
    entries = _listing(path)
    if not entries:
        return "empty", ""
    try:
        with open(os.path.join(path, MANIFEST), encoding="utf-8") as f:
            doc = json.load(f)
        listed = set(doc["files"]) if doc.get("written_by") == "sprintblur" else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        listed = None
    if listed is None:
        return "foreign", f"no {MANIFEST}"
    extra = [e for e in entries if e != MANIFEST and e not in listed]
    if extra:
        return "foreign", f"{extra[0]} is not one of its outputs"
    return "ours", ""


def check_output_folder(path, overwrite: bool = False, protect=()) -> str:
    """Refuse a folder target that may not be replaced (see ``output_folder``); its absolute path."""
    path = os.path.abspath(os.fspath(path))
    for p in protect:
        p = os.path.abspath(os.fspath(p))
        if p == path or p.startswith(path.rstrip(os.sep) + os.sep):
            raise ValueError(f"{path}: refusing to replace the folder that holds the input {p}")
        if os.path.lexists(path) and os.path.exists(p) and os.path.samefile(p, path):
            raise ValueError(f"{path}: refusing to write over the input {p}")
    if os.path.lexists(path) and (os.path.islink(path) or not os.path.isdir(path)):
        raise ValueError(f"{path} exists and is not a folder")
    state, detail = folder_state(path)
    if state == "foreign":
        raise ValueError(f"{path} holds files sprintblur did not write ({detail}); refusing to replace it: "
                         f"choose another output folder or empty it")
    if state == "ours" and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (--overwrite) to replace it")
    return path


def _exchange(a: str, b: str) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), b)


def write_manifest(folder, kind: str, extra=None) -> None:
    """List every file of ``folder`` in its manifest, so that a later run knows it may replace it."""
    from .. import __version__

    doc = {"written_by": "sprintblur", "version": __version__, "kind": kind,
           "files": [e for e in _listing(folder) if e != MANIFEST], **(extra or {})}
    with open(os.path.join(folder, MANIFEST), "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def output_folder(path, overwrite: bool = False, protect=(), kind: str = "output", manifest=None):
    """Yield a new temporary folder beside ``path``; on success it becomes ``path`` as a whole.

    ``path`` may be missing, an empty folder, or (with ``overwrite``) an earlier output of ours;
    a folder holding anything else is refused (ValueError), as is one holding a ``protect``
    path. The old set is replaced in one step (an atomic exchange where the system has it), so
    it is never mixed with the new one."""
    path = check_output_folder(path, overwrite, protect)
    parent = os.path.dirname(path)
    os.makedirs(parent, exist_ok=True)
    clean_leftovers(path)
    tmp = tempfile.mkdtemp(prefix=_tmp_prefix(path), dir=parent)
    try:
        yield tmp
        write_manifest(tmp, kind, manifest)
        os.chmod(tmp, _dir_mode())
        check_output_folder(path, overwrite, protect)   # again: it may have changed meanwhile
        if os.path.isdir(path) and folder_state(path)[0] == "ours":
            if not _exchange(tmp, path):
                old = tempfile.mkdtemp(prefix=_tmp_prefix(path, ".sprintblur-old-"), dir=parent)
                os.rename(path, os.path.join(old, "set"))
                os.rename(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
        else:
            try:
                os.rename(tmp, path)   # onto nothing, or onto an empty folder
            except OSError as e:
                if e.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                    raise FileExistsError(f"{path} appeared while the output was written; "
                                          f"nothing was replaced") from None
                raise
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def output_files(paths, overwrite: bool = False, protect=()):
    """Yield a temporary folder beside ``paths`` (files in one folder); each is written there
    under its own name and, on success, all are moved into place, the last one last (a reader
    that sees it sees the others). Existing targets are refused unless ``overwrite``."""
    paths = [os.path.abspath(check_target(p, overwrite, protect)) for p in paths]
    parents = {os.path.dirname(p) for p in paths}
    if len(parents) != 1 or len({os.path.basename(p) for p in paths}) != len(paths):
        raise ValueError(f"output files must be distinct names in one folder, got {paths}")
    parent = parents.pop()
    os.makedirs(parent, exist_ok=True)
    for p in paths:
        clean_leftovers(p)
    tmp = tempfile.mkdtemp(prefix=_tmp_prefix(paths[-1]), dir=parent)
    try:
        yield tmp
        staged = [os.path.join(tmp, os.path.basename(p)) for p in paths]
        missing = [s for s in staged if not os.path.isfile(s)]
        if missing:
            raise RuntimeError(f"output {missing[0]} was not written")
        mode = _default_mode()
        for s in staged:
            os.chmod(s, mode)
        done = []
        try:
            for s, p in zip(staged, paths):
                _place(s, p, overwrite)
                if not overwrite:
                    done.append(p)
        except BaseException:
            for p in done:      # new files of this set only: nothing that existed before
                with contextlib.suppress(OSError):
                    os.unlink(p)
            raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
