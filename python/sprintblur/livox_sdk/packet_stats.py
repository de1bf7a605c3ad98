"""Counts of a Livox data stream as it arrives: packets, points, lost, duplicate, reordered and bad
packets, sensor restarts."""
from __future__ import annotations

from typing import Optional

from . import protocol as P

# A timestamp this far back or ahead of the newest is a sensor that stopped and restarted.
RESTART_BACK_NS = 1_000_000_000
RESTART_GAP_NS = 5_000_000_000
_PRUNE_MIN = 8192          # timestamps a stream keeps before the old ones are let go


class PacketStats:
    """Counts per stream (slot, LiDAR id, data type). Lost packets come from the timestamps: a
    segment from its first to its last packet should hold ``span / period + 1`` packets (period:
    points a packet x point interval); those not received are lost. A packet older than the
    newest is ``reordered``; one already seen a ``duplicate`` (dropped). A jump back of more than
    1 s or ahead by more than 5 s starts a new segment (``restarts``)."""

    def __init__(self, interval_ns: Optional[int] = None, device_type: Optional[int] = None):
        self.interval_ns, self.device_type = interval_ns, device_type
        self.packets = self.points = self.bad = self.duplicates = self.reordered = self.restarts = 0
        self.imu = 0
        self._streams: dict = {}
        self._closed_lost = 0

    def interval(self, data_type: int) -> int:
        return self.interval_ns or P.interval_for(data_type, self.device_type)

    def add(self, pk: P.DataPacket) -> bool:
        """Count one packet; False for a duplicate (to be dropped)."""
        if pk.data_type == 6:
            self.imu += 1
            self.packets += 1
            return True
        key = (pk.slot, pk.lidar_id, pk.data_type)
        ts = pk.timestamp_ns
        seg = self._streams.get(key)
        if seg is not None and (ts < seg["max"] - RESTART_BACK_NS or ts > seg["max"] + RESTART_GAP_NS):
            self._closed_lost += self._lost(seg)
            self.restarts += 1
            seg = None
        if seg is None:
            seg = self._streams[key] = {"min": ts, "max": ts, "seen": set(), "count": 0, "prune_at": _PRUNE_MIN,
                                        "period": P.packet_period_ns(pk.data_type, self.interval(pk.data_type))}
        if ts in seg["seen"]:
            self.duplicates += 1
            return False
        if ts < seg["max"]:
            self.reordered += 1
        seg["seen"].add(ts)
        seg["count"] += 1
        seg["min"], seg["max"] = min(seg["min"], ts), max(seg["max"], ts)
        if len(seg["seen"]) > seg["prune_at"]:
            # A packet over 1 s older than the newest starts a segment of its own before it is looked
            # up here: older timestamps can never be a duplicate again, and are let go (else the set
            # grows by a Tele-15's 2,500 packets every second of the session).
            cut = seg["max"] - RESTART_BACK_NS
            seg["seen"] = {t for t in seg["seen"] if t >= cut}
            seg["prune_at"] = max(_PRUNE_MIN, 2 * len(seg["seen"]))
        self.packets += 1
        _, n = P.lp.record_layout(pk.data_type)
        self.points += n * P.lp.RETURNS[pk.data_type]
        return True

    @staticmethod
    def _lost(seg) -> int:
        expected = int(round((seg["max"] - seg["min"]) / seg["period"])) + 1
        return max(expected - seg["count"], 0)

    @property
    def lost(self) -> int:
        return self._closed_lost + sum(self._lost(s) for s in list(self._streams.values()))


class SourceFilter:
    """Which hosts' datagrams are parsed at all: the sensor's (``--sensor`` implies it) or those
    allowed (``--allow`` with ``--listen``); every host where none is named. Others are counted in
    ``rejected`` and dropped unread, so nobody else on the network puts a point in the recording."""

    def __init__(self, allow=()):
        import ipaddress

        hosts = set()
        for a in allow:
            try:
                hosts.add(str(ipaddress.ip_address(str(a).strip())))
            except ValueError:
                raise ValueError(f"not an IP address to accept packets from: {a!r}") from None
        self.allow = frozenset(hosts)
        self.rejected = 0

    def accepts(self, host: str) -> bool:
        if not self.allow or host in self.allow:
            return True
        self.rejected += 1
        return False
