"""The live session under a flood on loopback (real UDP sockets, every sender a process of its own):
the sensor's stream at 1x, 20x its packet rate of well-formed data packets from another address and
random datagrams from a third (``benchmarks/bench_flood.py``, which runs it for 60 s and prints the
figures)."""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))


@pytest.mark.slow
def test_flood_from_other_hosts_loses_nothing_of_the_sensor(tmp_path, default_rec):
    from bench_flood import run
    from sprintblur.io.lvx import iter_lvx_packets
    from sprintblur.livox_sdk import protocol as P

    r = run(seconds=10.0, factor=20, path=default_rec.lvx_path, out=str(tmp_path))
    # The flood ran at about 20x the sensor's rate (the senders' own count of what the kernel took).
    assert r["sent"]["flood"] >= 15 * r["sent"]["sensor"] > 0
    # Every packet of the sensor arrived, none was lost or dropped on the way to the job ...
    assert r["received"] == r["sent"]["sensor"] and r["lost_packets"] == 0 and r["queue_dropped_packets"] == 0
    # ... the kept recording is the sensor's packets and nothing else (no invented point) ...
    assert r["kept_equals_sensor"]
    kept = [P.parse_data_packet(raw).decode(4167)["points"] for raw, _ns, _dev in
            iter_lvx_packets(os.path.join(r["session"], "recording.lvx"))]
    assert np.abs(np.concatenate(kept)).max() < 1000      # metres: the flood's points are 800-900 km out
    # ... every datagram of the others was counted and none parsed ...
    assert r["rejected_source_packets"] == r["sent"]["flood"] + r["sent"]["junk"] and r["bad_packets"] == 0
    # ... and the session's memory did not grow with the backlog (50,000 datagrams a second).
    assert r["rss_growth_mb"] <= 100
    assert r["frames"] > 100
