"""Both ends of the command channel over UDP: the host side (discovery, handshake, heartbeat,
start / stop sampling) and a sensor that answers them and streams recorded packets (what
``sprintblur replay --as-sensor`` runs). Loopback or a real network; every wait is bounded."""
from __future__ import annotations

import socket
import threading
import time
from typing import Iterable, Optional

from . import protocol as P


def local_ip_towards(ip: str) -> str:
    """The local address the system would use to reach ``ip`` (no packet is sent)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect((ip, P.SENSOR_COMMAND_PORT))
        return s.getsockname()[0]
    finally:
        s.close()


def wait_for_broadcast(sensor_ip: Optional[str], port: int = P.BROADCAST_PORT, timeout: float = 3.0,
                       bind: str = "") -> Optional[dict]:
    """The first broadcast message (from ``sensor_ip`` if given) within ``timeout`` seconds."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((bind, port))
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            s.settimeout(left)
            try:
                data, addr = s.recvfrom(2048)
            except socket.timeout:
                break
            if sensor_ip is not None and addr[0] != sensor_ip:
                continue
            try:
                info = P.parse_broadcast(P.parse_frame(data))
            except ValueError:
                continue
            return {**info, "ip": addr[0]}
        return None
    finally:
        s.close()


class SensorClient:
    """The host's side of the command channel to one sensor."""

    def __init__(self, sensor_ip: str, data_port: int, *, sensor_port: int = P.SENSOR_COMMAND_PORT,
                 host_ip: Optional[str] = None, cmd_port: int = 0, imu_port: int = 0, timeout: float = 1.0,
                 retries: int = 3):
        self.sensor = (sensor_ip, int(sensor_port))
        self.host_ip = host_ip or local_ip_towards(sensor_ip)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.host_ip, cmd_port))
        self.cmd_port = self.sock.getsockname()[1]
        self.data_port, self.imu_port = int(data_port), int(imu_port)
        self.timeout, self.retries = timeout, retries
        self.seq = 0
        self.lock = threading.Lock()
        self.heartbeats = self.heartbeat_acks = 0
        self.bad_frames = 0
        self.work_state = None
        self._stop = threading.Event()
        self._hb: Optional[threading.Thread] = None

    def _request(self, build, key) -> P.Command:
        with self.lock:
            for _ in range(self.retries):
                self.seq = (self.seq + 1) & 0xFFFF
                self.sock.sendto(build(self.seq), self.sensor)
                end = time.monotonic() + self.timeout
                while (left := end - time.monotonic()) > 0:
                    self.sock.settimeout(left)
                    try:
                        data, addr = self.sock.recvfrom(2048)
                    except socket.timeout:
                        break
                    try:
                        ack = P.parse_frame(data)
                    except ValueError:
                        self.bad_frames += 1
                        continue
                    if ack.packet_type == P.ACK and ack.key == key and ack.seq == self.seq:
                        return ack
            raise ConnectionError(f"no answer from the sensor at {self.sensor[0]}:{self.sensor[1]} to command "
                                  f"{key} after {self.retries} tries")

    def _ok(self, ack, what):
        if not ack.payload or ack.payload[0] != 0:
            raise ConnectionError(f"the sensor refused the {what} (return code {ack.payload[:1].hex() or 'none'})")

    def connect(self) -> None:
        ack = self._request(lambda s: P.handshake_request(s, self.host_ip, self.data_port, self.cmd_port,
                                                          self.imu_port), (P.GENERAL, P.ID_HANDSHAKE))
        self._ok(ack, "handshake")
        self._hb = threading.Thread(target=self._heartbeat, name="livox-heartbeat", daemon=True)
        self._hb.start()

    def _heartbeat(self):
        while not self._stop.wait(1.0):
            self.heartbeats += 1
            try:
                ack = self._request(P.heartbeat_request, (P.GENERAL, P.ID_HEARTBEAT))
            except (ConnectionError, OSError):
                continue
            self.heartbeat_acks += 1
            if len(ack.payload) >= 2:
                self.work_state = ack.payload[1]

    @classmethod
    def start(cls, sensor_ip: str, data_port: int, *, sensor_port: int = P.SENSOR_COMMAND_PORT,
              discovery_port: int = P.BROADCAST_PORT, discovery_timeout: float = 3.0,
              host_ip: Optional[str] = None):
        """Wait for the sensor's broadcast, hand-shake (data to ``data_port``) and start sampling:
        (the client, what the broadcast said or None)."""
        info = wait_for_broadcast(sensor_ip, discovery_port, discovery_timeout)
        client = cls(sensor_ip, data_port, sensor_port=sensor_port,
                     host_ip=host_ip if host_ip not in ("", "0.0.0.0") else None)
        client.connect()
        return client, info

    def sampling(self, start: bool) -> None:
        self._ok(self._request(lambda s: P.sampling_request(s, start), (P.GENERAL, P.ID_SAMPLING)),
                 "start of sampling" if start else "stop of sampling")

    def close(self) -> None:
        self._stop.set()
        if self._hb is not None:
            self._hb.join(timeout=3 * self.timeout * self.retries)
        try:
            with self.lock:
                self.seq = (self.seq + 1) & 0xFFFF
                self.sock.sendto(P.build_frame(P.CMD, self.seq, P.GENERAL, P.ID_DISCONNECT), self.sensor)
        except OSError:
            pass
        self.sock.close()


class SensorEmulator:
    """A sensor on ``bind``: broadcasts itself to ``broadcast_to`` once a second until a host shakes
    hands, answers handshake, heartbeat, sampling and disconnect, and sends ``packets`` (bytes,
    timestamp ns) to the host's data port at their recorded timing while sampling is on. A host
    silent for ``heartbeat_timeout`` seconds is dropped, as a sensor does."""

    def __init__(self, bind=("127.0.0.1", P.SENSOR_COMMAND_PORT), broadcast_to=("127.0.0.1", P.BROADCAST_PORT),
                 broadcast_code: str = "0TFDH5SIM000001", device_type: int = 2, heartbeat_timeout: float = 3.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.address = self.sock.getsockname()
        self.broadcast_to = broadcast_to
        self.code, self.device_type = broadcast_code, device_type
        self.heartbeat_timeout = heartbeat_timeout
        self.host = None                 # (ip, data port, cmd port)
        self.sampling = threading.Event()
        self.stop = threading.Event()
        self.counts = {"broadcasts": 0, "handshakes": 0, "heartbeats": 0, "starts": 0, "stops": 0,
                       "disconnects": 0, "bad_frames": 0, "sent": 0}
        self._last_hb = 0.0
        self._threads = []

    def start(self):
        for target in (self._commands, self._broadcast):
            t = threading.Thread(target=target, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _broadcast(self):
        seq = 0
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        out.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        try:
            while not self.stop.is_set():
                if self.host is None:
                    seq = (seq + 1) & 0xFFFF
                    try:
                        out.sendto(P.broadcast_message(seq, self.code, self.device_type), self.broadcast_to)
                        self.counts["broadcasts"] += 1
                    except OSError:
                        pass
                self.stop.wait(1.0 if self.host is not None else 0.2)
        finally:
            out.close()

    def _commands(self):
        self.sock.settimeout(0.2)
        while not self.stop.is_set():
            if self.host is not None and time.monotonic() - self._last_hb > self.heartbeat_timeout:
                self.host = None                 # the host went silent: drop it
                self.sampling.clear()
            try:
                data, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            try:
                cmd = P.parse_frame(data)
            except ValueError:
                self.counts["bad_frames"] += 1
                continue
            if cmd.packet_type != P.CMD or cmd.cmd_set != P.GENERAL:
                continue
            reply = bytes((0,))
            if cmd.cmd_id == P.ID_HANDSHAKE:
                try:
                    hs = P.parse_handshake(cmd.payload)
                except ValueError:
                    self.counts["bad_frames"] += 1
                    continue
                self.host = (hs["host_ip"], hs["data_port"], hs["cmd_port"])
                self._last_hb = time.monotonic()
                self.counts["handshakes"] += 1
            elif self.host is None:
                reply = bytes((1,))              # not connected: refused
            elif cmd.cmd_id == P.ID_HEARTBEAT:
                self._last_hb = time.monotonic()
                self.counts["heartbeats"] += 1
                self.sock.sendto(P.heartbeat_ack(cmd.seq, 1 if self.sampling.is_set() else 0), addr)
                continue
            elif cmd.cmd_id == P.ID_SAMPLING and len(cmd.payload) == 1:
                if cmd.payload[0]:
                    self.sampling.set()
                    self.counts["starts"] += 1
                else:
                    self.sampling.clear()
                    self.counts["stops"] += 1
            elif cmd.cmd_id == P.ID_DISCONNECT:
                self.sampling.clear()
                self.host = None
                self.counts["disconnects"] += 1
            else:
                reply = bytes((1,))
            self.sock.sendto(P.build_frame(P.ACK, cmd.seq, P.GENERAL, cmd.cmd_id, reply), addr)

    def stream(self, packets: Iterable, rate: float = 1.0, wait_s: float = 30.0, sender=None) -> int:
        """Send ``packets`` while sampling is on; waits up to ``wait_s`` for the start each time it stops."""
        data_sock = sender or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for raw, dest_time in pace(packets, rate, pause=self._wait_sampling(wait_s)):
                host = self.host
                if host is None:
                    break
                data_sock.sendto(raw, (host[0], host[1]))
                self.counts["sent"] += 1
        finally:
            if sender is None:
                data_sock.close()
        return self.counts["sent"]

    def _wait_sampling(self, wait_s):
        def pause():
            if self.sampling.is_set():
                return True
            return self.sampling.wait(wait_s) and not self.stop.is_set()
        return pause

    def close(self):
        self.stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self.sock.close()


def pace(packets: Iterable, rate: float = 1.0, pause=None):
    """Yield (bytes, due time) at the packets' recorded timing divided by ``rate``. A timestamp
    that jumps back or ahead by more than a second restarts the clock. ``pause()``, called before
    each packet, returns False to stop; while it blocks the clock is held."""
    if not rate > 0:
        raise ValueError(f"rate must be > 0, got {rate!r}")
    base_ns = start = last_ns = None
    for raw, ns in packets:
        if pause is not None:
            t_before = time.monotonic()
            if not pause():
                return
            waited = time.monotonic() - t_before
            if start is not None and waited > 0.05:
                start += waited
        now = time.monotonic()
        if base_ns is None or not (-1e9 < ns - last_ns < 1e9):
            base_ns, start = ns, now
        due = start + (ns - base_ns) * 1e-9 / rate
        if due - now > 0.001:
            time.sleep(due - now)
        last_ns = ns
        yield raw, due
