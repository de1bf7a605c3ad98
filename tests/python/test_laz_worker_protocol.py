"""The framing between the parent and its LAZ worker (io/laz_worker.py): JSON headers and
raw array bytes, nothing that runs code when read. A worker that sends anything else is a ValueError
naming the file, whatever the bytes."""
from __future__ import annotations

import contextlib
import json
import os
import struct
import threading

import numpy as np
import pytest

from sprintblur.io import las, laz_worker
from sprintblur.io.recording import PointRecording

# A stand-in worker: reads one request, answers with the bytes of the file given and exits.
_FAKE = ("import struct, sys; i = sys.stdin.buffer; i.read(struct.unpack('<I', i.read(4))[0]); "
         "sys.stdout.buffer.write(open(sys.argv[1], 'rb').read()); sys.stdout.flush()")


def _frame(header, payload=b"") -> bytes:
    data = header if isinstance(header, bytes) else json.dumps(header).encode()
    return struct.pack("<I", len(data)) + data + payload


def _points_header(rows=2, **changes):
    h = {"kind": "ok", "rows": rows, "device": {}, "metadata": {"format": "laz"},
         "metadata_keys": ["format"],
         "arrays": [{"part": "column", "name": "points", "dtype": "<f8", "shape": [rows, 3]},
                    {"part": "column", "name": "times", "dtype": "<f8", "shape": [rows]}]}
    h.update(changes)
    return h


def _payload(rows=2):
    return np.arange(rows * 3, dtype="<f8").tobytes() + np.arange(rows, dtype="<f8").tobytes()


@pytest.fixture
def good_laz(tmp_path):
    from sprintblur.io.writers import write_recording

    rng = np.random.default_rng(3)
    p = str(tmp_path / "good.laz")
    write_recording(p, PointRecording(rng.normal(size=(25, 3)), np.linspace(0, 1, 25),
                                      reflectivity=rng.integers(0, 255, 25), tag=rng.integers(0, 3, 25)))
    return p


@pytest.fixture
def fresh_workers(monkeypatch):
    """An empty worker pool for the test (and its workers gone after it)."""
    monkeypatch.setattr(laz_worker.Worker, "_idle", [])
    yield
    for w in laz_worker.Worker._idle:
        w._retire()


@pytest.fixture
def worker_replying(monkeypatch, tmp_path):
    """Makes the next worker a stand-in that answers with the bytes given (and then `then`)."""
    def use(reply: bytes, then=""):
        path = tmp_path / "reply.bin"
        path.write_bytes(reply)
        monkeypatch.setattr(laz_worker.Worker, "COMMAND", ("-c", _FAKE + then, str(path)))
    return use


MALFORMED = {
    "truncated length": (b"\x10\x00", "frame length ends after 2 of 4 bytes"),
    "truncated header": (struct.pack("<I", 100) + b'{"kind": "ok"', "header ends after 13 of 100 bytes"),
    "absurd header length": (struct.pack("<I", 0xFFFFFFFF), "a header of 4,294,967,295 bytes"),
    "not JSON": (_frame(b"\x80\x04\x95 pickled"), "the header is not JSON"),
    "JSON but not an object": (_frame([1, 2]), "a JSON list, not an object"),
    "deeply nested JSON": (_frame(b"[" * 100_000 + b"]" * 100_000), "the header is not JSON"),
    "unknown kind": (_frame({"kind": "exec"}), "unknown reply kind 'exec'"),
    "object dtype": (_frame(_points_header(arrays=[{"part": "column", "name": "points", "dtype": "|O",
                                                    "shape": [2, 3]}]), b"\0" * 48), "dtype '|O'"),
    "big-endian dtype": (_frame(_points_header(arrays=[{"part": "column", "name": "points", "dtype": ">f8",
                                                        "shape": [2, 3]}]), b"\0" * 48), "dtype '>f8'"),
    "structured dtype": (_frame(_points_header(arrays=[{"part": "column", "name": "points",
                                                        "dtype": [["x", "<f8"]], "shape": [2, 3]}])),
                         "dtype [['x', '<f8']]"),
    "wrong points shape": (_frame(_points_header(arrays=[{"part": "column", "name": "points", "dtype": "<f8",
                                                          "shape": [3, 2]}]), b"\0" * 48),
                           "'points' has shape [3, 2], expected [2, 3]"),
    "negative dimension": (_frame(_points_header(arrays=[{"part": "column", "name": "times", "dtype": "<f8",
                                                          "shape": [-2]}])), "not a count"),
    "bool dimension": (_frame(_points_header(rows=True)), "the point count is True, not a count"),
    "absurd point count": (_frame(_points_header(rows=1 << 60)), "1,152,921,504,606,846,976 points, more than"),
    "metadata too wide": (_frame(_points_header(metadata={"format": "laz"}, metadata_keys=["format", "m"],
                                                arrays=_points_header()["arrays"] + [
                                                    {"part": "metadata", "name": "m", "dtype": "<i4",
                                                     "shape": [2, 33]}]), _payload()),
                          "metadata 'm' has shape [2, 33], expected [2]"),
    "unknown column": (_frame(_points_header(arrays=[{"part": "column", "name": "__class__", "dtype": "<f8",
                                                      "shape": [2]}])), "unknown column '__class__'"),
    "truncated data": (_frame(_points_header(), _payload()[:-5]), "'times' ends after 11 of 16 bytes"),
    "no times": (_frame(_points_header(arrays=_points_header()["arrays"][:1]), _payload()[:48]),
                 "without points and times"),
    "column twice": (_frame(_points_header(arrays=_points_header()["arrays"] * 2), _payload() * 2), "sent twice"),
    "metadata keys mismatch": (_frame(_points_header(metadata_keys=["format", "extra"]), _payload()),
                               "metadata keys do not match"),
    "unhashable metadata key": (_frame(_points_header(metadata_keys=[["format"]]), _payload()),
                                "metadata keys do not match"),
    "metadata not an object": (_frame(_points_header(metadata=[1]), _payload()), "without metadata and device"),
    "arrays on an end": (_frame({"kind": "end", "arrays": [{}]}), "arrays in a reply of kind 'end'"),
    "unknown exception type": (_frame({"kind": "error",
                                       "error": {"type": "SystemExit", "message": "x"}}), "without a known exception"),
    "unhashable exception type": (_frame({"kind": "error",
                                          "error": {"type": ["ValueError"], "message": "x"}}),
                                  "without a known exception"),
    "a chunk for a read": (_frame(_points_header(kind="chunk"), _payload()), "a reply of kind 'chunk' to a read"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_reply_is_a_value_error_naming_the_file_and_the_problem(case, good_laz, fresh_workers,
                                                                             worker_replying):
    reply, problem = MALFORMED[case]
    worker_replying(reply)
    with pytest.raises(ValueError) as e:
        las.read_las(good_laz, max_points=10)
    msg = str(e.value)
    assert msg.startswith(f"{good_laz}: cannot read LAZ (the LAZ worker sent a malformed reply: "), msg
    assert problem in msg, msg
    assert type(e.value) is ValueError and laz_worker.Worker._idle == []     # that worker is not asked again


def test_a_malformed_chunk_is_a_value_error_too(good_laz, fresh_workers, worker_replying):
    worker_replying(_frame(_points_header(rows=5), _payload(5)))
    with pytest.raises(ValueError, match="5 points, more than the 4 asked for"):
        list(las.iter_las(good_laz, chunk_points=4))
    worker_replying(_frame({"kind": "dropped"}))
    with pytest.raises(ValueError, match="a reply of kind 'dropped' to a chunk request"):
        list(las.iter_las(good_laz, chunk_points=4))
    assert laz_worker.Worker._idle == []


def test_an_error_reply_is_raised_as_its_message(good_laz, fresh_workers, worker_replying):
    worker_replying(_frame({"kind": "error",
                                   "error": {"type": "ValueError", "message": "x.laz: the reason"}}))
    with pytest.raises(ValueError, match="^x.laz: the reason$"):
        las.read_las(good_laz)


def test_a_worker_that_dies_in_the_middle_of_a_reply_is_a_crash(good_laz, fresh_workers, worker_replying):
    worker_replying(_frame(_points_header(), _payload()[:20]), then="; import os, signal; os.kill(os.getpid(), 9)")
    with pytest.raises(ValueError, match="crashed the process decoding it: killed by SIGKILL"):
        las.read_las(good_laz)


def _through_a_pipe(write, read):
    """read(the reading end) while a thread writes (replies larger than the pipe holds)."""
    r, w = os.pipe()
    rf, wf = os.fdopen(r, "rb"), os.fdopen(w, "wb")

    def writer():
        with contextlib.suppress(BrokenPipeError), wf:   # the reader may stop early
            write(wf)

    t = threading.Thread(target=writer)
    t.start()
    try:
        return read(rf)
    finally:
        rf.close()
        t.join()


def test_a_recording_round_trips_through_the_framing():
    rng = np.random.default_rng(5)
    n = 30_000     # more than a pipe holds at once
    meta = {"format": "laz", "scales": [1e-4, 1e-4, 1e-4], "intensity": rng.integers(0, 1 << 16, n).astype(np.uint16),
            "time_source": None, "frame": np.arange(n, dtype=np.int64), "las_version": "1.4", "flag": np.ones(n, bool),
            "extra3": rng.integers(0, 9, (n, 3)).astype(np.int32)}
    rec = PointRecording(rng.normal(size=(n, 3)), np.sort(rng.uniform(0, 2, n)), reflectivity=rng.integers(0, 255, n),
                         tag=rng.integers(0, 4, n), return_index=rng.integers(0, 2, n), metadata=meta)
    kind, got = _through_a_pipe(lambda f: laz_worker.write_reply(f, "chunk", rec),
                                lambda f: laz_worker.read_reply(f, n))
    assert kind == "chunk"
    assert list(got.metadata) == list(rec.metadata)                       # the same keys, in order
    for k, v in rec.metadata.items():
        if isinstance(v, np.ndarray):
            assert got.metadata[k].dtype == v.dtype and np.array_equal(got.metadata[k], v)
        else:
            assert got.metadata[k] == v
    for k, v in rec.columns().items():
        assert got.columns()[k].dtype == v.dtype and np.array_equal(got.columns()[k], v), k
    assert set(got.columns()) == set(rec.columns()) and got.device == {}
    with pytest.raises(laz_worker.Malformed, match="more than the 29,999 asked for"):
        _through_a_pipe(lambda f: laz_worker.write_reply(f, "ok", rec), lambda f: laz_worker.read_reply(f, n - 1))


def test_an_error_that_is_not_on_the_list_is_sent_as_a_runtime_error():
    class Odd(Exception):
        pass

    for err, want in ((UnicodeDecodeError("utf-8", b"\xff", 0, 1, "bad"), ValueError),
                      (KeyError("k"), LookupError), (Odd("odd"), RuntimeError)):
        kind, got = _through_a_pipe(lambda f: laz_worker.write_reply(f, "error", err),
                                       lambda f: laz_worker.read_reply(f, 0))
        assert kind == "error" and type(got) is want
        assert str(got) == (str(err) if want is not RuntimeError else "Odd: odd")


def test_the_real_worker_reads_what_this_process_reads(good_laz, fresh_workers):
    laspy = las._laspy()
    limits = las.resolve(None)
    ref = las.read_here(laspy, good_laz, None, limits)
    ref_chunks = list(las.iter_here(laspy, good_laz, 10, limits))
    got, chunks = las.read_las(good_laz), list(las.iter_las(good_laz, chunk_points=10))
    assert len(laz_worker.Worker._idle) == 1
    for a, b in [(ref, got), *zip(ref_chunks, chunks)]:
        assert a.metadata.keys() == b.metadata.keys()
        assert all(np.array_equal(a.metadata[k], b.metadata[k]) for k in a.metadata)
        for k, v in a.columns().items():
            assert b.columns()[k].dtype == v.dtype and np.array_equal(b.columns()[k], v)
    assert len(chunks) == 3
    with pytest.raises(ValueError, match="reading limit"):
        las.read_las(good_laz, limits={"max_points": 5})
    assert len(laz_worker.Worker._idle) == 1


def test_a_bytes_path_is_read_as_the_path(good_laz, fresh_workers):
    ref = las.read_las(good_laz)
    got = las.read_las(os.fsencode(good_laz))
    chunks = list(las.iter_las(os.fsencode(good_laz), chunk_points=10))
    np.testing.assert_array_equal(got.points, ref.points)
    np.testing.assert_array_equal(np.concatenate([c.points for c in chunks]), ref.points)


def test_nothing_is_pickled():
    import inspect

    assert "pickle" not in inspect.getsource(las) and "pickle" not in inspect.getsource(laz_worker)


def test_a_worker_whose_reply_is_refused_part_way_is_stopped_not_waited_for(good_laz, fresh_workers,
                                                                             worker_replying, monkeypatch):
    """A refused reply larger than the pipe: the worker is blocked writing the rest and would never
    see the end of its requests, so it is killed rather than waited for."""
    import signal

    stopped = []
    retire = laz_worker.Worker._retire

    def spy(self, kill=False):
        retire(self, kill)
        stopped.append((kill, self.proc.returncode))

    monkeypatch.setattr(laz_worker.Worker, "_retire", spy)
    bad = _points_header(arrays=[{"part": "column", "name": "points", "dtype": "|O", "shape": [2, 3]}])
    worker_replying(_frame(bad, b"\0" * (4 << 20)))
    with pytest.raises(ValueError, match="malformed reply: column 'points' has dtype '|O'"):
        las.read_las(good_laz)
    assert stopped == [(True, -signal.SIGKILL)]


def test_an_extra_bytes_dimension_of_three_values_reads_as_in_this_process(tmp_path, fresh_workers):
    import laspy

    rng = np.random.default_rng(4)
    f = laspy.create(point_format=6, file_version="1.4")
    f.add_extra_dim(laspy.ExtraBytesParams(name="frame", type="3int32"))
    n = 30_000                                     # a reply larger than the pipe holds
    f.x, f.y, f.z = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    f.frame = rng.integers(0, 100, (n, 3))
    p = str(tmp_path / "frame3.laz")
    f.write(p, laz_backend=laspy.LazBackend.Lazrs)
    ref = las.read_here(las._laspy(), p, None, las.resolve(None))
    got = las.read_las(p)
    assert got.metadata["frame"].shape == (n, 3)
    np.testing.assert_array_equal(got.metadata["frame"], ref.metadata["frame"])
    np.testing.assert_array_equal(got.points, ref.points)
