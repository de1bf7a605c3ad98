"""The LAZ worker process's loop (started by ``laz_worker.Worker``): requests in, one reply each,
the file decoded here with the reader of ``las``."""
from __future__ import annotations

import os

from . import las, laz_worker
from .limits import Limits


def worker_main():
    """The worker's loop: requests on the protocol stream, one reply each; leaves at the end of the
    stream or at a request it cannot read."""
    # The protocol has stdin and stdout to itself: whatever else writes to fd 1 goes to stderr.
    rfile = os.fdopen(os.dup(0), "rb")
    wfile = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    laspy = las._laspy()
    chunks = None
    while True:
        try:
            request = laz_worker.read_header(rfile)
            op = request["op"]
            if op in ("read", "iter"):
                path, limits = request["path"], Limits(**request["limits"])
        except (EOFError, laz_worker.Malformed, KeyError, TypeError, ValueError):
            return
        try:
            if op == "read":
                reply = ("ok", las.read_here(laspy, path, request["max_points"], limits))
            elif op == "iter":
                chunks = las.iter_here(laspy, path, request["chunk_points"], limits)
                reply = ("chunk", next(chunks))
            elif op == "next":
                reply = ("chunk", next(chunks))
            elif op == "drop":
                chunks, reply = None, ("dropped", None)
            else:
                return
        except StopIteration:
            chunks, reply = None, ("end", None)
        except Exception as e:   # noqa: BLE001 - sent back and raised there
            chunks, reply = None, ("error", e)
        try:
            laz_worker.write_reply(wfile, *reply)
        except (TypeError, ValueError) as e:   # something in the reply the framing cannot carry
            laz_worker.write_reply(wfile, "error", RuntimeError(f"the LAZ worker cannot send its reply: {e}"))
