"""Output sets: published whole from a temporary folder beside the target, never mixed with an
older set, never replacing files we did not write; a killed run leaves no partial set and the
rerun works without --overwrite."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sprintblur.io.atomic import (MANIFEST, TMP_TAG, clean_leftovers, folder_state, output_files,
                                  output_folder)
from sprintblur.io.read import read
from sprintblur.io.writers import write_frames, write_table


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_folder_published_whole_and_replaced_whole(tmp_path):
    target = tmp_path / "out"
    with output_folder(target) as tmp:
        assert not target.exists() and os.path.dirname(tmp) == str(tmp_path)
        for name in ("a.txt", "b.txt"):
            with open(os.path.join(tmp, name), "w") as f:
                f.write("one")
    assert sorted(os.listdir(target)) == sorted([MANIFEST, "a.txt", "b.txt"]) and folder_state(target)[0] == "ours"
    with pytest.raises(FileExistsError, match="overwrite"):
        with output_folder(target):
            pytest.fail("the body must not run")
    with output_folder(target, overwrite=True) as tmp:
        with open(os.path.join(tmp, "c.txt"), "w") as f:
            f.write("two")
    assert sorted(os.listdir(target)) == sorted([MANIFEST, "c.txt"])     # nothing of the old set is left
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_failure_leaves_the_old_set_and_no_temporary_folder(tmp_path):
    target = tmp_path / "out"
    with output_folder(target) as tmp:
        open(os.path.join(tmp, "a.txt"), "w").write("old")
    with pytest.raises(RuntimeError):
        with output_folder(target, overwrite=True) as tmp:
            open(os.path.join(tmp, "a.txt"), "w").write("new")
            raise RuntimeError("interrupted")
    assert (target / "a.txt").read_text() == "old" and sorted(os.listdir(tmp_path)) == ["out"]


def test_folders_we_did_not_write_are_never_replaced(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.txt").write_text("keep")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="did not write"):
            with output_folder(mine, overwrite=overwrite):
                pass
    ours = tmp_path / "ours"
    with output_folder(ours) as tmp:
        open(os.path.join(tmp, "a.txt"), "w").write("x")
    (ours / "added.txt").write_text("the user's")
    with pytest.raises(ValueError, match="added.txt"):
        with output_folder(ours, overwrite=True):
            pass
    (ours / MANIFEST).write_text("{broken")
    assert folder_state(ours)[0] == "foreign"
    afile = tmp_path / "f.txt"
    afile.write_text("a file")
    with pytest.raises(ValueError, match="not a folder"):
        with output_folder(afile):
            pass
    src = tmp_path / "ours2"
    with output_folder(src) as tmp:
        open(os.path.join(tmp, "in.pcd"), "w").write("x")
    with pytest.raises(ValueError, match="input"):
        with output_folder(src, overwrite=True, protect=[src / "in.pcd"]):
            pass
    assert (mine / "data.txt").read_text() == "keep" and afile.read_text() == "a file"
    assert (ours / "added.txt").exists() and (src / "in.pcd").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    with output_folder(empty) as tmp:                    # an empty folder is taken without overwrite
        open(os.path.join(tmp, "a.txt"), "w").write("x")
    assert (empty / "a.txt").exists()


def test_leftovers_of_dead_runs_are_cleaned_live_ones_kept(tmp_path):
    target = tmp_path / "out"
    dead = tmp_path / f".out{TMP_TAG}{_dead_pid()}-abc"
    dead.mkdir()
    (dead / "frame_00000.pcd").write_text("partial")
    dead_file = tmp_path / f".out{TMP_TAG}{_dead_pid()}-xyz.pcd"
    dead_file.write_text("partial")
    live = tmp_path / f".out{TMP_TAG}{os.getppid()}-def"
    live.mkdir()
    other = tmp_path / ".out.notours"
    other.write_text("user")
    removed = clean_leftovers(target)
    assert sorted(removed) == sorted([str(dead), str(dead_file)])
    assert live.exists() and other.exists()


def test_several_files_published_together(tmp_path):
    write_table(tmp_path / "t", {"a": np.arange(3.0)})
    assert sorted(os.listdir(tmp_path)) == ["t.csv", "t.json"]
    stamp = (tmp_path / "t.csv").stat().st_mtime_ns
    with pytest.raises(FileExistsError):
        write_table(tmp_path / "t", {"a": np.arange(4.0)})
    assert (tmp_path / "t.csv").stat().st_mtime_ns == stamp
    (tmp_path / "t.json").unlink()
    with pytest.raises(FileExistsError):       # one of the set exists: none is written
        write_table(tmp_path / "t", {"a": np.arange(4.0)})
    assert sorted(os.listdir(tmp_path)) == ["t.csv"]
    with pytest.raises(RuntimeError, match="not written"):
        with output_files([tmp_path / "u.csv", tmp_path / "u.json"]) as tmp:
            open(os.path.join(tmp, "u.csv"), "w").write("only one")
    assert sorted(os.listdir(tmp_path)) == ["t.csv"]


_KILLABLE = textwrap.dedent("""
    import sys, time
    import {module} as m
    original = m.{name}
    calls = [0]
    def stalled(*a, **k):
        out = original(*a, **k)
        calls[0] += 1
        if calls[0] == {after}:
            print("STALLED", flush=True)
            time.sleep(120)
        return out
    m.{name} = stalled
    {run}
""")


def _kill_mid_write(tmp_path, module, name, after, run):
    """Run ``run`` in a subprocess that stalls after the ``after``-th call of module.name, then SIGKILL it."""
    code = _KILLABLE.format(module=module, name=name, after=after, run=run)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=tmp_path)
    try:
        line = p.stdout.readline()
        assert line.strip() == "STALLED", p.stderr.read()
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL


def _visible(folder):
    return sorted(e for e in os.listdir(folder) if not e.startswith("."))


def _scene(tmp_path):
    from sprintblur.mounting import Mounting
    from sprintblur.sim.synthetic import scene_stream

    p, t, _ = scene_stream(duration=1.0, seed=5, background_points=20000)
    path = tmp_path / "scene.npz"
    np.savez(path, points=Mounting().to_sensor(p), times=t)
    return path


@pytest.mark.slow
def test_killed_correct_leaves_no_partial_set_and_the_rerun_works(tmp_path, capsys):
    from sprintblur.cli import main

    src = _scene(tmp_path)
    out = tmp_path / "out"
    argv = ["correct", str(src), "-o", str(out), "--format", "npz"]
    run = f"from sprintblur.cli import main; main({argv!r})"
    _kill_mid_write(tmp_path, "sprintblur.io.writers", "_write_one", 3, run)
    assert _visible(tmp_path) == ["scene.npz"]                  # no partial set, no visible temporary
    assert any(TMP_TAG in e for e in os.listdir(tmp_path))      # what was killed is hidden beside it
    assert main(argv) == 0                                      # no --overwrite needed
    assert sorted(os.listdir(tmp_path)) == ["out", "scene.npz"]  # the killed run's leftovers are gone
    frames = sorted(out.glob("frame_*.npz"))
    assert len(frames) == 20 and (out / "frames.csv").exists() and folder_state(out)[0] == "ours"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # Killed while replacing with --overwrite: the old set stays complete and untouched.
    _kill_mid_write(tmp_path, "sprintblur.io.writers", "_write_one", 5,
                    f"from sprintblur.cli import main; main({argv + ['--overwrite']!r})")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main(argv + ["--overwrite"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["out", "scene.npz"]
    assert len(read(frames[4])) > 50
    capsys.readouterr()


@pytest.mark.slow
def test_killed_simulate_leaves_no_partial_set_and_the_rerun_works(tmp_path, capsys):
    from sprintblur.cli import main

    argv = ["simulate", "--out", str(tmp_path / "run"), "--frames", "3", "--no-background"]
    # Stalled after the LVX file is written, before the sidecar.
    _kill_mid_write(tmp_path, "sprintblur.sim.recording", "write_lvx", 1,
                    f"from sprintblur.cli import main; main({argv!r})")
    assert _visible(tmp_path) == []
    assert main(argv) == 0
    assert sorted(os.listdir(tmp_path)) == ["run"]
    assert sorted(os.listdir(tmp_path / "run")) == sorted([MANIFEST, "recording.lvx", "recording.truth.npz"])
    assert len(read(tmp_path / "run" / "recording.lvx")) > 1000
    capsys.readouterr()


def test_killed_one_file_write_leaves_nothing_visible(tmp_path):
    frames = [np.random.default_rng(i).normal(size=(50, 3)) for i in range(4)]
    np.save(tmp_path / "frames.npy", np.stack(frames))
    run = ("import numpy as np; from sprintblur.io.writers import write_frames; "
           "write_frames('all.ply', list(np.load('frames.npy')), one_file=True, parameters={'r_t': np.ones(4)})")
    _kill_mid_write(tmp_path, "sprintblur.io.writers", "_write_one", 1, run)
    assert _visible(tmp_path) == ["frames.npy"]
    res = write_frames(tmp_path / "all.ply", frames, one_file=True, parameters={"r_t": np.ones(4)})
    assert _visible(tmp_path) == ["all.frames.csv", "all.frames.json", "all.ply", "frames.npy"]
    assert sorted(os.listdir(tmp_path)) == _visible(tmp_path)
    assert len(read(res["frames"][0])) == 200
