"""Live input from a Livox sensor: the UDP receiver, the streaming job (background, runner, 50 ms
frames, the chain) and the LVX recording written as the packets arrive."""
from ..io.lvx import LvxStreamWriter, iter_lvx_packets
from .receiver import LiveOptions, LiveSession, PacketStats
from .stream import StreamConfig, StreamFrame, StreamJob, run_lvx

__all__ = ["LvxStreamWriter", "LiveOptions", "LiveSession", "PacketStats", "StreamConfig", "StreamFrame",
           "StreamJob", "iter_lvx_packets", "run_lvx"]
