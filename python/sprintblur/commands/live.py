"""``sprintblur live``: a Livox sensor's UDP stream -> the corrected runner, frame by frame."""
from __future__ import annotations

import argparse
import os

from ..config import METHODS
from ..io.writers import FORMATS


def parse_hostport(text: str, default_port=None, what="--listen"):
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, default_port
    try:
        port = int(port)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be HOST:PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{what}: port {port} is not in 0..65535")
    return host or "0.0.0.0", port


def add_stream_options(p) -> None:
    p.add_argument("--method", choices=METHODS, default="proposed", help="what to apply (default proposed)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mount", metavar="X,Y,Z[,ROLL,PITCH,YAW]",
                   help="sensor pose in track axes (m, deg); default 10 m behind the start line, 0.8 m up")
    p.add_argument("--lane-box", metavar="X0,X1,Y0,Y1,Z0,Z1", help="keep only this box (track axes)")
    p.add_argument("--config", metavar="JSON", help="chain parameters (see 'sprintblur info')")
    p.add_argument("--background-s", type=float, default=1.0,
                   help="seconds at the start from which the static scene is learnt (default 1.0)")
    p.add_argument("--window-frames", type=int, default=10,
                   help="runner frames the motion parameters are estimated over (default 10)")
    p.add_argument("--format", choices=tuple(FORMATS), default="pcd",
                   help="frame files (default pcd)")


def stream_config(args):
    from ..extraction import ExtractionConfig
    from ..config import StreamConfig
    from ..mounting import Mounting
    from .inputs import InputOptions

    # The live job always skips frames too small for the chain (it cannot stop the stream for one).
    opts = InputOptions.from_args(args, need_path=False)
    return StreamConfig(method=args.method, chain=opts.chain.replace(drop_sparse_frames=True),
                        extraction=opts.extraction() or ExtractionConfig(), mount=opts.mount or Mounting(),
                        background_s=args.background_s, window_frames=args.window_frames,
                        min_frames=min(StreamConfig.min_frames, args.window_frames))


def register(sub) -> None:
    p = sub.add_parser(
        "live", help="take a Livox sensor's stream and write the corrected runner as it runs",
        description="Receives Livox SDK v1 data packets over UDP (from a sensor after the handshake, or from "
                    "whatever sends them to --listen), keeps the raw stream as DIR/recording.lvx as it "
                    "arrives, learns the static scene from the first seconds, finds the runner, cuts 50 ms "
                    "frames, corrects each and writes it to DIR/frames/ as it completes, shows a status line "
                    "and writes DIR/summary.json at the end. --from-file runs the same job over a recording "
                    "(what live kept gives the same frames; the same as 'sprintblur correct --streaming').",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  sprintblur live --sensor 192.168.1.50 -o session1/ --duration 30\n"
               "  sprintblur live --listen 127.0.0.1:56001 -o out/ --duration 10   # with sprintblur replay\n"
               "  sprintblur live --from-file session1/recording.lvx -o again/")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sensor", metavar="IP", help="handshake with this sensor, then take its data")
    src.add_argument("--listen", metavar="HOST:PORT", help="take data packets arriving here")
    src.add_argument("--from-file", metavar="LVX", help="run the streaming job over a recording instead")
    p.add_argument("-o", "--output", required=True, help="output folder (new or empty)")
    p.add_argument("--duration", type=float, default=60.0, help="seconds to listen (default 60)")
    p.add_argument("--idle-stop", type=float, default=None, metavar="S",
                   help="stop S seconds after the last packet")
    p.add_argument("--data-port", type=int, default=0,
                   help="with --sensor: local port for the data (default: any free one, told in the handshake)")
    p.add_argument("--sensor-port", type=int, default=65000, help="the sensor's command port (default 65000)")
    p.add_argument("--discovery-port", type=int, default=55000, help="port of the sensor's broadcasts (default 55000)")
    p.add_argument("--discovery-timeout", type=float, default=3.0, help="seconds to wait for a broadcast (default 3)")
    p.add_argument("--allow", metavar="IP[,IP...]", default=None,
                   help="with --listen: take packets only from these hosts (--sensor takes only the sensor's); "
                        "others are counted (rejected_source_packets) and never parsed")
    p.add_argument("--point-interval-ns", type=int, default=None,
                   help="time between points of a packet (default: from the device or data type)")
    add_stream_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..io.lvx import DeviceInfo
    from ..live.receiver import LiveOptions, LiveSession

    cfg = stream_config(args)
    if args.from_file:
        return _from_file(args, cfg)
    if args.sensor:
        import ipaddress

        try:
            ipaddress.IPv4Address(args.sensor)
        except ValueError:
            raise ValueError(f"--sensor must be an IPv4 address, got {args.sensor!r}") from None
        from ..livox_sdk.sensor import local_ip_towards

        listen = (local_ip_towards(args.sensor), args.data_port)
    else:
        listen = parse_hostport(args.listen)
    allow = tuple(a for a in (args.allow or "").split(",") if a.strip())
    if allow and args.sensor:
        raise ValueError("--allow goes with --listen (--sensor takes only the sensor's packets)")
    m = cfg.mount
    device = DeviceInfo(extrinsic_enable=1 if args.mount else 0, roll=m.roll, pitch=m.pitch, yaw=m.yaw,
                        x=m.x, y=m.y, z=m.z)
    opt = LiveOptions(args.output, listen=listen, sensor=args.sensor, sensor_port=args.sensor_port,
                      discovery_port=args.discovery_port, discovery_timeout=args.discovery_timeout,
                      duration=args.duration, idle_stop=args.idle_stop, frame_format=args.format,
                      interval_ns=args.point_interval_ns, device=device, allow=allow)
    s = LiveSession(opt, cfg).run()
    rejected = f", {s['rejected_source_packets']} from other hosts rejected" if s["rejected_source_packets"] else ""
    print(f"{s['packets']} packets, {s['points']} points, {s['lost_packets']} lost{rejected}; {s['frames']} frames, "
          f"latency p50 {s['latency_ms_p50']} ms, p99 {s['latency_ms_p99']} ms; wrote {args.output}")
    return 0


def _from_file(args, cfg) -> int:
    """The streaming job over a recording, at once: the code of ``sprintblur correct --streaming``
    (``replay.write_lvx_frames``), its frames written to DIR/frames/ as live lays them out."""
    from ..live.receiver import FRAMES_DIR
    from ..replay import write_lvx_frames
    from .inputs import check_input_file

    path = check_input_file(args.from_file)
    out = os.fspath(args.output)
    if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
        raise ValueError(f"{out} exists and is not an empty folder")
    job, _ = write_lvx_frames(path, os.path.join(out, FRAMES_DIR), cfg, format=args.format,
                              interval_ns=args.point_interval_ns)
    print(f"{len(job.frames)} frames from {path} to {args.output}")
    return 0
