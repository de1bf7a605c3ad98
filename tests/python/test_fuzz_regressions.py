"""Every input the fuzzing harness (fuzz/) found a crash with, kept in tests/python/data/fuzz/:
each now reads or is refused with a ValueError naming the file, and ``sprintblur info`` exits 0 or 2."""
import contextlib
import io
import os

import numpy as np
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
    "laz_gps_time_stack_overflow.laz": "a LAS 1.4 point-format-7 LAZ file of 1,178 bytes on which the LAZ "
                                       "backend's GPS-time decoder called itself 130,994 frames deep: a stack "
                                       "overflow (SIGSEGV) that killed the process, fuzzer and pytest alike",
    "laz_item_size_chunks_3gb.las": "a 766-byte LAZ file whose POINT10 item announces 63,251 bytes a point: "
                                    "iter_chunks allocated 3.1 GB (50,000 points x the item size) before its "
                                    "ValueError",
    "bag_extra_field_count.bag": "a ROS 1 bag whose PointCloud2 'line' field has count 2 in one message: numpy's "
                                 "concatenate raised a ValueError naming no file",
    "bag2_null_message_data": "a ROS 2 bag whose message row holds NULL data: TypeError converting None "
                                  "to bytes in the CustomMsg decoder",
    "npy_bool_in_shape.npy": "an .npy header whose shape holds False, (False, 4, 5): a zero-size array that "
                             "numpy.zeros refused with TypeError",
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


def test_a_bool_in_an_npy_shape_is_named():
    path = os.path.join(DATA, "npy_bool_in_shape.npy")
    with pytest.raises(ValueError, match=r"bad \.npy shape \(False, 4, 5\)"):
        read(path)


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


# No process decodes LAZ but a worker (io/laz_worker.py). A panic of the backend leaves the worker in
# use (safe Rust unwound out of one decoder; each request opens its own reader); a worker that dies is a
# ValueError naming the file and the next file gets a fresh one.
_AFTER_PANICS = r"""
import os, sys
import numpy as np
from sprintblur.io import las, laz_worker
from sprintblur.io.read import iter_chunks, read

panic, good, overflow = sys.argv[1], sys.argv[2], sys.argv[3]
ref, ref_chunks = read(good), list(iter_chunks(good, chunk_points=7))
pid = laz_worker.Worker._idle[0].proc.pid
for i in range(int(sys.argv[4])):
    for fn in (read, lambda p: list(iter_chunks(p, chunk_points=1000))):
        try:
            fn(panic)
        except ValueError as e:
            assert panic in str(e) and "LAZ backend failed" in str(e), e
        else:
            raise AssertionError("the damaged file was read")
    assert [w.proc.pid for w in laz_worker.Worker._idle] == [pid]   # the same worker, still in use
    rec = read(good)
    assert np.array_equal(rec.points, ref.points) and np.array_equal(rec.times, ref.times)
    assert rec.metadata["format"] == "laz" and rec.metadata["point_format"] == ref.metadata["point_format"]
    chunks = list(iter_chunks(good, chunk_points=7))
    assert [len(c.points) for c in chunks] == [len(c.points) for c in ref_chunks]
    assert all(np.array_equal(a.points, b.points) for a, b in zip(chunks, ref_chunks))
    for fn in (read, lambda p, **kw: list(iter_chunks(p, chunk_points=20, **kw))):
        try:
            fn(good, limits={"max_points": 10})
        except ValueError as e:
            assert good in str(e) and "reading limit" in str(e), e
        else:
            raise AssertionError("the reading limit was not applied")
        assert len(laz_worker.Worker._idle) == 1       # refused without a crash: the worker is kept
    it = iter_chunks(good, chunk_points=7)
    next(it)
    it.close()                                         # stopped early: the worker is kept
    assert [w.proc.pid for w in laz_worker.Worker._idle] == [pid]
# The stack overflow kills the worker, not this process; the next file gets a fresh worker.
for fn in (read, lambda p: list(iter_chunks(p, chunk_points=3))):
    try:
        fn(overflow)
    except ValueError as e:
        assert overflow in str(e) and "crashed the process decoding it: killed by SIGSEGV" in str(e), e
    else:
        raise AssertionError("the overflowing file was read")
    assert laz_worker.Worker._idle == []
    assert np.array_equal(read(good).points, ref.points)
    assert [w.proc.pid for w in laz_worker.Worker._idle] != [pid]
print("CLEAN")
"""


def _good_laz(tmp_path):
    from sprintblur.io.recording import PointRecording
    from sprintblur.io.writers import write_recording

    rng = np.random.default_rng(7)
    p = str(tmp_path / "good.laz")
    write_recording(p, PointRecording(rng.normal(size=(40, 3)), np.linspace(0, 1, 40),
                                      reflectivity=rng.integers(0, 255, 40)))
    return p


def test_laz_is_decoded_in_a_worker_that_outlives_panics_and_whose_crash_is_a_value_error(tmp_path):
    import subprocess
    import sys

    panic = os.path.join(DATA, "laz_backend_panic.laz")
    overflow = os.path.join(DATA, "laz_gps_time_stack_overflow.laz")
    env = dict(os.environ, RUST_BACKTRACE="0")
    out = subprocess.run([sys.executable, "-c", _AFTER_PANICS, panic, _good_laz(tmp_path), overflow, "5"],
                         capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0 and "CLEAN" in out.stdout, (out.returncode, out.stdout, out.stderr[-2000:])


def test_a_laz_worker_that_dies_is_a_value_error_naming_the_file(tmp_path, monkeypatch):
    from sprintblur.io import laz_worker

    good = _good_laz(tmp_path)
    monkeypatch.setattr(laz_worker.Worker, "_idle", [])
    # A worker that dies of a segmentation fault as soon as it is asked anything.
    monkeypatch.setattr(laz_worker.Worker, "COMMAND", ("-c", "import ctypes, sys; sys.stdin.buffer.read(1); "
                                                       "ctypes.string_at(0)"))
    for fn in (read, lambda p: list(iter_chunks(p))):
        with pytest.raises(ValueError, match="crashed the process decoding it: killed by SIGSEGV") as e:
            fn(good)
        assert good in str(e.value)
    assert laz_worker.Worker._idle == []
    # Plain LAS stays in this process whatever happened to the LAZ backend.
    from sprintblur.io.writers import write_recording

    p = str(tmp_path / "plain.las")
    write_recording(p, np.zeros((3, 3)))
    assert len(read(p).points) == 3


def _in_a_child(code: str, *args, timeout=300):
    """Run code in a fresh interpreter (a crash there cannot take pytest down); its stdout and rc."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout,
                         env=dict(os.environ, RUST_BACKTRACE="0"))
    return out.returncode, out.stdout, out.stderr


_EVERY_WAY_IN = r"""
import sys
from sprintblur.io.read import iter_chunks, read
path, want = sys.argv[1], sys.argv[2]
ways = [("read", lambda: read(path))] + [
    (f"iter_chunks({n})", lambda n=n: list(iter_chunks(path, format="las", chunk_points=n)))
    for n in (1, 1000, 50_000, 1_000_000)]
for name, fn in ways:
    try:
        fn()
    except ValueError as e:
        assert path in str(e) and want in str(e), (name, str(e))
    else:
        raise AssertionError(name + " read the file")
print([l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1])
"""


@pytest.mark.parametrize("name, want", [
    ("laz_gps_time_stack_overflow.laz", "crashed the process decoding it: killed by SIGSEGV"),
    ("laz_item_size_chunks_3gb.las", "LAZ item 0 (type 6) announces 63251 bytes a point; that item has 20"),
])
def test_a_hostile_laz_is_a_value_error_every_way_in_within_little_memory(name, want):
    path = os.path.join(DATA, name)
    rc, out, err = _in_a_child(_EVERY_WAY_IN, path, want)
    assert rc == 0, (rc, out, err[-2000:])
    assert int(out.split()[-1]) < 200_000, out      # KB of peak resident memory


@pytest.mark.parametrize("name", ["laz_gps_time_stack_overflow.laz", "laz_item_size_chunks_3gb.las"])
@pytest.mark.parametrize("command", ["info", "correct", "analyze"])
def test_a_hostile_laz_through_the_commands_exits_2_naming_the_file(name, command, tmp_path):
    import subprocess
    import sys

    path = os.path.join(DATA, name)
    args = [path] if command == "info" else [path, "-o", str(tmp_path / "out")]
    out = subprocess.run([sys.executable, "-m", "sprintblur", command, *args], capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, RUST_BACKTRACE="0"))
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert path in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_the_fuzz_replay_runs_each_input_in_a_process_of_its_own():
    """fuzz.py -replay-each: every regression input through the las target, one process each."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    laz = [os.path.join(DATA, f) for f in FINDINGS if f.endswith((".laz", ".las"))]
    out = subprocess.run([sys.executable, os.path.join(root, "fuzz", "fuzz.py"), "las", "-replay-each", *laz],
                         capture_output=True, text=True, timeout=600, env=dict(os.environ, RUST_BACKTRACE="0"))
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    assert f"{len(laz)} inputs replayed one a process, 0 failed" in out.stdout


def _pass_trace(log: str) -> list:
    """What a libFuzzer pass did, input by input (new coverage, reductions), without its timings."""
    import re

    return [re.sub(r"exec/s: \d+ rss: \d+Mb", "", line) for line in log.splitlines()
            if re.match(r"#\d+\s+(NEW|REDUCE|INITED|DONE)", line)]


@pytest.mark.slow
def test_the_short_fuzz_pass_is_the_same_pass_every_time():
    """fuzz/run.sh --short, twice: the same inputs found, the same coverage, line by line."""
    import shutil
    import subprocess

    pytest.importorskip("atheris")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if shutil.which("setarch") is None:
        pytest.skip("setarch (util-linux) is not installed")
    traces = []
    for _ in range(2):
        out = subprocess.run(["bash", os.path.join(root, "fuzz", "run.sh"), "--short", "pcd"], capture_output=True,
                             text=True, timeout=600, env=dict(os.environ, FUZZ_RUNS="4000"))
        assert out.returncode == 0, out.stdout + out.stderr
        with open(os.path.join(root, "build", "fuzz", "logs", "pcd.log")) as f:
            traces.append(_pass_trace(f.read()))
    assert len(traces[0]) > 5 and traces[0] == traces[1]


NET = os.path.join(os.path.dirname(__file__), "data", "fuzz-net")


def test_the_network_findings_are_taken(tmp_path):
    """Datagram sequences the network fuzz target found (fuzz/targets.py, family "net"): one data
    packet stamped 2^63 - 1 ns passed the packet parser and then stopped the live job (its points'
    times overflowed int64) - one datagram from anyone on the network ended the session."""
    import sys

    from sprintblur.livox_sdk import protocol as P

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sys.path.insert(0, os.path.join(root, "fuzz"))
    try:
        from targets import Target
    finally:
        sys.path.pop(0)
    t = Target("net")
    try:
        for name in sorted(os.listdir(NET)):
            with open(os.path.join(NET, name), "rb") as f:
                t(f.read())                       # the job takes whatever arrives
    finally:
        t.close()
    late = P.build_data_packet(2, 2**63 - 1, bytes(14 * 96))
    with pytest.raises(ValueError, match="beyond 2\\^62"):
        P.parse_data_packet(late)
    assert P.parse_data_packet(P.build_data_packet(2, 2**62, bytes(14 * 96))).timestamp_ns == 2**62


_HELD_BY_INSTRUMENTATION = r"""
import os, sys, tracemalloc
sys.path.insert(0, sys.argv[1])
import atheris  # noqa: F401  (the hooks the instrumented code calls)
import fuzz, make_seeds, targets
fuzz._instrument_readers(atheris, "net")
make_seeds.main(sys.argv[2])
seeds = [open(os.path.join(sys.argv[2], "net", f), "rb").read() for f in sorted(os.listdir(os.path.join(sys.argv[2], "net")))]
t = targets.Target("net")
for _ in range(3):
    for s in seeds:
        t(s)
tracemalloc.start()
before = tracemalloc.get_traced_memory()[0]
for _ in range(20):
    for s in seeds:
        t(s)
print(tracemalloc.get_traced_memory()[0] - before, 20 * len(seeds))
t.close()
"""


def test_the_instrumented_network_target_holds_no_memory(tmp_path):
    """The network target as the campaign instruments it keeps nothing from input to input: with
    atheris tracing the frame assembly's comparisons of numpy arrays, every input left about 2 KB
    alive (here about 110 KB an input; with coverage only there, under 0.5 KB) and a campaign ran
    out of its 2 GB after 849,161 inputs."""
    import subprocess
    import sys

    pytest.importorskip("atheris")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run([sys.executable, "-c", _HELD_BY_INSTRUMENTATION, os.path.join(root, "fuzz"), str(tmp_path / "seeds")],
                         capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, SPRINTBLUR_FUZZ_DIR=str(tmp_path / "scratch")))
    assert out.returncode == 0, out.stderr[-3000:]
    grown, inputs = map(int, out.stdout.split()[-2:])
    assert inputs >= 20
    assert grown < 2000 * inputs, f"{grown} bytes held after {inputs} inputs"
