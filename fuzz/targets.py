"""Fuzz targets: one a reader family, each taking the raw bytes of one file.

A target writes the bytes to a file on a tmpfs (the readers take paths, and several memory-map
the file), reads it with the family's reader, streams it with ``iter_chunks`` where the format
streams, and accepts exactly two outcomes: a result, or a ValueError that names the file. Any
other exception escapes and is a finding. The CLI target runs ``sprintblur info FILE`` and
accepts only exit codes 0 and 2. The network target ("net") takes a sequence of datagrams (each a
little-endian u16 length and that many bytes): every datagram goes through the SDK command-frame
parser (and the broadcast parser where it is one) and the data-packet parser, each of which may
refuse it only with a ValueError, and the data packets go on, in order, into the live frame
assembly (``live.stream.StreamJob``), which must take whatever arrives.
"""
from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile

SCRATCH = os.environ.get("SPRINTBLUR_FUZZ_DIR") or ("/dev/shm" if os.path.isdir("/dev/shm") else None)

# family -> (file name, format given to the reader, whether iter_chunks streams it)
FAMILIES = {
    "lvx": ("input.lvx", "lvx", True),
    "lvx2": ("input.lvx2", "lvx2", True),
    "pcd": ("input.pcd", "pcd", False),
    "ply": ("input.ply", "ply", False),
    "las": ("input.laz", "las", True),
    "text": ("input.csv", None, False),   # Livox Viewer CSV or plain text, chosen by content
    "npy": ("input.npy", "npy", False),
    "npz": ("input.npz", "npz", False),
    "rosbag1": ("input.bag", "rosbag", True),
    "rosbag2": ("bag/bag_0.db3", "rosbag", True),
    "cli": ("input.pcd", None, False),    # the CLI's input handling; the seeds are files of every kind
    "net": ("datagrams.bin", None, False),  # UDP datagrams as the live session takes them
}
MAX_DATAGRAMS = 4000                       # per input: a few frames of a Tele-15


def _parse_constant_yaml_once():
    """The rosbag2 target fuzzes the .db3 under the seed's metadata.yaml, which never changes; rosbags
    parses that YAML (and the QoS profiles in it) with ruamel at every open, 5-7 ms, most of an
    input's time. Here a text parsed once is handed out again (a deep copy: the reader's own)."""
    import copy

    from rosbags.rosbag2 import metadata, reader

    base, parsed = reader.YAML, {}

    class ParsedOnce:
        def __init__(self, *args, **kwargs):
            self._yaml = base(*args, **kwargs)

        def load(self, text):
            if not isinstance(text, str) or len(parsed) > 64:
                return self._yaml.load(text)
            if text not in parsed:
                parsed[text] = self._yaml.load(text)
            return copy.deepcopy(parsed[text])

        def __getattr__(self, name):
            return getattr(self._yaml, name)

    reader.YAML = metadata.YAML = ParsedOnce


class Target:
    def __init__(self, family: str, *, ros2_metadata: bytes | None = None):
        if family not in FAMILIES:
            raise SystemExit(f"unknown fuzz target {family!r} (known: {', '.join(FAMILIES)})")
        self.family = family
        self.name, self.format, self.streams = FAMILIES[family]
        if os.environ.get("SPRINTBLUR_FUZZ_DIR"):
            # One fixed place (run.sh gives one a family): the same path in every message on every
            # run, which the short pass needs to be the same pass every time.
            self.dir = os.path.join(os.environ["SPRINTBLUR_FUZZ_DIR"], f"sprintblur-fuzz-{family}")
            shutil.rmtree(self.dir, ignore_errors=True)
            os.makedirs(self.dir)
        else:
            self.dir = tempfile.mkdtemp(prefix=f"sprintblur-fuzz-{family}-", dir=SCRATCH)
        self.path = os.path.join(self.dir, self.name)
        os.makedirs(os.path.dirname(self.path), exist_ok=True)
        if family == "rosbag2":
            if ros2_metadata is None:
                raise SystemExit("the rosbag2 target needs the metadata.yaml of its seed bag")
            with open(os.path.join(self.dir, "bag", "metadata.yaml"), "wb") as f:
                f.write(ros2_metadata)
        self.read_path = os.path.dirname(self.path) if family == "rosbag2" else self.path
        if family == "rosbag2":
            _parse_constant_yaml_once()
        from sprintblur.io.read import iter_chunks, read
        self._read, self._iter = read, iter_chunks

    def close(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def __call__(self, data: bytes):
        with open(self.path, "wb") as f:
            f.write(data)
        if self.family == "net":
            return self._net(data)
        if self.family == "cli":
            return self._cli()
        for step in (self._whole, self._chunks) if self.streams else (self._whole,):
            try:
                step()
            except ValueError as e:
                if str(self.read_path) not in str(e) and not str(e).startswith(("time_", "columns")):
                    raise AssertionError(f"ValueError without the file's name: {e}") from e

    def _whole(self):
        rec = self._read(self.read_path, format=self.format)
        assert len(rec.points) == len(rec.times)

    def _chunks(self):
        for rec in self._iter(self.read_path, format=self.format, chunk_points=50_000):
            assert len(rec.points) == len(rec.times)

    def _net(self, data: bytes):
        from sprintblur.live.stream import StreamJob
        from sprintblur.livox_sdk import protocol as P

        packets, at = [], 0
        while at + 2 <= len(data) and len(packets) < MAX_DATAGRAMS:
            n = int.from_bytes(data[at:at + 2], "little")
            datagram, at = data[at + 2:at + 2 + n], at + 2 + n
            try:
                cmd = P.parse_frame(datagram)
                if cmd.key == (P.GENERAL, P.ID_BROADCAST):
                    P.parse_broadcast(cmd)
            except ValueError:
                pass
            try:
                packets.append(P.parse_data_packet(datagram))
            except ValueError:
                pass
        job = StreamJob(clock=lambda: 0.0)
        for i in range(0, len(packets), 37):          # in blocks, as the session drains its queue
            job.add_packets(packets[i:i + 37], lambda dt: P.interval_for(dt, None), [0.0] * len(packets[i:i + 37]))
        job.finish()

    def _cli(self):
        from sprintblur.cli import main

        # The content decides the reader; try the file under a few extensions.
        for ext in (".pcd", ".lvx", ".csv", ".las", ".npz"):
            p = self.path[:-4] + ext
            if p != self.path:
                os.replace(self.path, p)
                self.path = p
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                code = main(["info", p])
            if code not in (0, 2):
                raise AssertionError(f"sprintblur info exited {code} (expected 0 or 2)")
