"""A kept LVX v1.1 recording (what ``sprintblur live`` writes as the packets arrive) fed to the
streaming job packet by packet, in the order they arrived: the live session's frames again, bit
for bit, without the sensor (``sprintblur correct --streaming``, ``live --from-file``)."""
from __future__ import annotations

from typing import Optional

from .io.lvx import index_lvx, iter_lvx_packets
from .io.writers import write_frames
from .live.stream import StreamConfig, StreamJob
from .livox_sdk.protocol import interval_for, parse_data_packet
from .mounting import Mounting


def run_lvx(path, config: Optional[StreamConfig] = None, on_frame=None, interval_ns: Optional[int] = None,
            batch: int = 125):
    """The streaming job over a recorded LVX file, packets in file order (what ``live`` kept), fed
    ``batch`` packets at a time (the grouping does not change the frames)."""

    job = StreamJob(config, on_frame, clock=lambda: 0.0)
    block, device_type = [], None

    def step(dt):
        return interval_ns or interval_for(dt, device_type)

    for raw, _ns, devices in iter_lvx_packets(path):
        device_type = devices[0]["type_code"] if devices else None
        block.append(parse_data_packet(raw))
        if len(block) >= batch:
            job.add_packets(block, step, [0.0] * len(block))
            block = []
    if block:
        job.add_packets(block, step, [0.0] * len(block))
    job.finish()
    return job


def lvx_mounting(path):
    """The mounting an LVX v1.1 file stores (its extrinsics, when enabled), else None; a clear
    ValueError for anything that is not an LVX v1.1 recording."""
    try:
        index = index_lvx(path, allow_truncated=True)
    except ValueError as e:
        raise ValueError(f"{path}: the streaming job takes an LVX v1.1 recording (what 'sprintblur live' "
                         f"keeps): {e}") from None
    if index.generation != 1:
        raise ValueError(f"{path}: the streaming job takes an LVX v1.1 recording (what 'sprintblur live' keeps), "
                         f"not LVX{'2' if index.generation == 2 else ' v0'}")
    return Mounting.from_device(index.devices[0]) if index.devices else None


def write_lvx_frames(path, out, config: Optional[StreamConfig] = None, *, format=None, one_file=False,
                     overwrite=False, interval_ns: Optional[int] = None):
    """The streaming job over an LVX v1.1 recording, its frames and per-frame parameters written by
    ``io.writers.write_frames`` (what ``sprintblur correct --streaming`` and ``live --from-file``
    do). Returns (job, what write_frames returned)."""
    lvx_mounting(path)
    job = run_lvx(path, config, interval_ns=interval_ns)
    if not job.frames:
        raise ValueError(f"{path}: no runner frames found")
    written = write_frames(out, job.frames, format=format, one_file=one_file, parameters=job.parameters(),
                           overwrite=overwrite, protect=[path])
    return job, written
