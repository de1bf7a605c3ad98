"""``sprintblur replay``: send a recording's packets over UDP at their recorded timing."""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "replay", help="send an LVX recording over UDP as a Livox sensor would",
        description="Sends the packets of an LVX v1.1 recording as Livox SDK v1 data packets to HOST:PORT at "
                    "their recorded timing (divided by --rate). With --as-sensor it acts as the sensor: "
                    "broadcasts itself to HOST:PORT (the discovery port, default 55000), answers the "
                    "handshake, heartbeat and start / stop sampling on its command port, and sends the data "
                    "to the data port the host gave in the handshake while sampling is on.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  sprintblur replay sprint.lvx --to 127.0.0.1:56001\n"
               "  sprintblur replay sprint.lvx --to 127.0.0.1:55000 --as-sensor --rate 2")
    p.add_argument("input", help="an LVX v1.1 recording")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="where the data (or the broadcasts) go")
    p.add_argument("--rate", type=float, default=1.0, help="speed against the recorded timing (default 1.0)")
    p.add_argument("--as-sensor", action="store_true", help="answer discovery, handshake and heartbeat")
    p.add_argument("--sensor-address", default="127.0.0.1:65000", metavar="HOST:PORT",
                   help="with --as-sensor: the command port to answer on (default 127.0.0.1:65000)")
    p.add_argument("--wait", type=float, default=30.0, help="with --as-sensor: seconds to wait for a host (default 30)")
    p.add_argument("--limit-packets", type=int, default=None, metavar="N", help="send only the first N packets")
    p.set_defaults(func=run)


def _packets(path, limit):
    from ..io.lvx import iter_lvx_packets

    for i, (raw, ns, _dev) in enumerate(iter_lvx_packets(path)):
        if limit is not None and i >= limit:
            return
        yield raw, ns


def run(args) -> int:
    import socket

    from ..livox_sdk.sensor import SensorEmulator, pace
    from .inputs import check_input_file
    from .live import parse_hostport

    path = check_input_file(args.input)
    if not (args.rate > 0 and args.rate < 1e6):
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    host, port = parse_hostport(args.to, 55000 if args.as_sensor else None, "--to")
    if args.limit_packets is not None and args.limit_packets < 0:
        raise ValueError("--limit-packets must be >= 0")
    next(iter(_packets(path, 1)), None)          # refuse a bad file before anything is sent
    if args.as_sensor:
        from ..io.lvx import index_lvx

        dev = (index_lvx(path, allow_truncated=True).devices or [{}])[0]
        emu = SensorEmulator(parse_hostport(args.sensor_address, 65000, "--sensor-address"), (host, port),
                             broadcast_code=(dev.get("serial") or "0TFDH5SIM000001")[:15],
                             device_type=int(dev.get("type_code", 2))).start()
        try:
            sent = emu.stream(_packets(path, args.limit_packets), args.rate, wait_s=args.wait)
        finally:
            emu.close()
        c = emu.counts
        print(f"sent {sent} packets as a sensor ({c['handshakes']} handshake(s), {c['heartbeats']} heartbeats, "
              f"{c['broadcasts']} broadcasts)")
        return 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 0
    try:
        for raw, _due in pace(_packets(path, args.limit_packets), args.rate):
            sock.sendto(raw, (host, port))
            n += 1
    finally:
        sock.close()
    print(f"sent {n} packets to {host}:{port}")
    return 0
