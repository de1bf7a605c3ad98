"""Live input from a Livox sensor: the UDP session (``receiver``: packets in, the raw stream kept as
LVX v1.1, frames out) and the streaming job (``stream``: packets -> 50 ms frames -> the per-frame
step)."""
from .receiver import LiveOptions, LiveSession
from .stream import StreamConfig, StreamFrame, StreamJob

__all__ = ["LiveOptions", "LiveSession", "StreamConfig", "StreamFrame", "StreamJob"]
