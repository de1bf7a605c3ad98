"""Every input the fuzzing harness (fuzz/) found a crash with, kept in tests/python/data/fuzz/:
each now reads or is refused with a ValueError naming the file, and ``sprintblur info`` exits 0 or 2."""
import contextlib
import io
import os

import pytest

from sprintblur.cli import main
from sprintblur.io.read import iter_chunks, read

DATA = os.path.join(os.path.dirname(__file__), "data", "fuzz")
FINDINGS = sorted(f for f in os.listdir(DATA) if not f.startswith("."))
# What each finding did before it was fixed.
WHAT = {
    "laz_chunk_table_count.laz": "a LAZ chunk table announcing 3.7e9 chunks: the LAZ backend aborted the "
                                 "process allocating 59 GB",
    "cli_laz_chunk_table.laz": "the same through `sprintblur info`: 35 GB allocation, process aborted",
    "npz_empty_member_name.npz": "a zip member with an empty name: IndexError in zipfile's is_dir",
    "bag_msgdef_constant.bag": "a ROS 1 bag whose message definition holds a damaged constant: rosbags "
                               "compiles it into Python code that raises SyntaxError",
    "laz_backend_panic.laz": "a LAZ stream on which the LAZ backend panics (index out of bounds in its "
                             "arithmetic decoder): pyo3's PanicException, a BaseException",
    "laz_chunk_size.laz": "a LAZ chunk size of 4.3e9 points: the LAZ backend's buffer capacity overflowed and "
                          "the process aborted",
    "laz_parallel_backend_memory.laz": "a LAS 1.4 LAZ file of 40 points (1.7 KB) with damaged chunk data: "
                                       "laspy's parallel LAZ backend took 2 GB before failing",
    "laz_layer_sizes.laz": "a layered (LAS 1.4) LAZ chunk announcing 2.8e8 points and 21 GB of layers: "
                           "2.1 GB allocated by the LAZ backend before it failed",
}


def test_every_finding_is_described():
    assert set(FINDINGS) == set(WHAT)


@pytest.mark.parametrize("name", FINDINGS)
def test_finding_reads_or_is_refused(name):
    path = os.path.join(DATA, name)
    for fn in (read, lambda p: list(iter_chunks(p, chunk_points=1000))):
        try:
            rec = fn(path)
        except ValueError as e:
            assert path in str(e)
        else:
            assert rec is not None


@pytest.mark.parametrize("name", FINDINGS)
def test_finding_through_the_cli_exits_0_or_2(name):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        code = main(["info", os.path.join(DATA, name)])
    assert code in (0, 2), err.getvalue()


def test_the_harness_runs_every_seed_through_its_target(tmp_path):
    """The fuzz targets and seed generator (fuzz/) work without atheris: every seed is accepted."""
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sys.path.insert(0, os.path.join(root, "fuzz"))
    try:
        import make_seeds
        from targets import FAMILIES, Target
    finally:
        sys.path.pop(0)
    seeds = tmp_path / "seeds"
    make_seeds.main(str(seeds))
    meta = (seeds / "rosbag2-metadata.yaml").read_bytes()
    for family in FAMILIES:
        files = sorted((seeds / family).iterdir())
        assert files, family
        t = Target(family, ros2_metadata=meta if family == "rosbag2" else None)
        try:
            for f in files:
                t(f.read_bytes())
        finally:
            t.close()


def test_the_parallel_laz_backend_finding_reads_in_little_memory():
    """The file that made the parallel LAZ backend take 2 GB is read in a child process well under 1 GB."""
    import subprocess
    import sys

    path = os.path.join(DATA, "laz_parallel_backend_memory.laz")
    # VmHWM (this process image's peak), not ru_maxrss, which Linux carries over from pytest.
    code = ("import sys\nfrom sprintblur.io.read import read\n"
            "try:\n    read(sys.argv[1])\nexcept ValueError:\n    pass\n"
            "print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1])")
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True, check=True)
    assert int(out.stdout.split()[-1]) < 500_000, out.stdout   # KB
