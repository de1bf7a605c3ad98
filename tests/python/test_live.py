"""Live input on loopback: real UDP sockets, the sensor's command channel with `replay
--as-sensor`, loss / reordering / duplicates / a restart injected, the recording kept as it
arrives, and the streaming job giving the same frames from the kept file. Every wait is bounded."""
import json
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from lvx_oracle import read_lvx
from sprintblur.io.lvx import LvxStreamWriter, iter_lvx_packets
from sprintblur.live import LiveOptions, LiveSession, StreamConfig
from sprintblur.replay import run_lvx
from sprintblur.live.stream import StreamJob
from sprintblur.livox_sdk import protocol as P
from sprintblur.livox_sdk.sensor import SensorClient, SensorEmulator


@pytest.fixture(scope="module")
def packets(default_rec):
    rec = default_rec
    return rec.lvx_path, [(raw, ns) for raw, ns, _ in iter_lvx_packets(rec.lvx_path)]


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def start_session(tmp_path, name="live", **kw):
    port = free_port()
    opt = LiveOptions(str(tmp_path / name), listen=("127.0.0.1", port), frame_format="npz",
                      status=open(os.devnull, "w"), **{"duration": 30.0, "idle_stop": 0.7, **kw})
    sess = LiveSession(opt, StreamConfig())
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("summary", sess.run()), daemon=True)
    th.start()
    time.sleep(0.3)
    return sess, th, out, port


def send(port, items, gap=0.0001):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i, raw in enumerate(items):
        s.sendto(raw, ("127.0.0.1", port))
        if gap and i % 10 == 0:
            time.sleep(gap * 10)
    s.close()


def test_lvx_written_as_it_arrives_reads_back(tmp_path, packets):
    path, pk = packets
    w = LvxStreamWriter(tmp_path / "r.lvx")
    for raw, ns in pk[:600]:
        w.add(raw, ns)
    part = tmp_path / "r.lvx.part"
    assert part.exists() and not (tmp_path / "r.lvx").exists() and w.frames >= 3   # frames on disk already
    w.close()
    got, src = read_lvx(str(tmp_path / "r.lvx")), read_lvx(path)
    n = 600 * 96
    assert np.array_equal(got.points, src.points[:n]) and np.array_equal(got.point_time_ns, src.point_time_ns[:n])
    assert got.frame_duration_ms == 50 and got.n_frames == 5


def test_loss_reordering_duplicates_and_garbage_counted(tmp_path, packets):
    _, pk = packets
    raws = [raw for raw, _ in pk[:1500]]
    dropped = set(range(100, 1400, 97))                      # 14 lost inside the stream
    order = [i for i in range(1500) if i not in dropped]
    for a in range(200, 1300, 150):                          # 8 swaps: each one packet older than the newest
        j, k = order.index(a), order.index(a + 1)
        order[j], order[k] = order[k], order[j]
    items = [raws[i] for i in order]
    items[50:50] = [raws[10], b"\x00" * 7, b"junk" * 100]    # one duplicate, two garbage datagrams
    sess, th, out, port = start_session(tmp_path)
    send(port, items)
    th.join(timeout=30)
    assert not th.is_alive()
    s = out["summary"]
    assert s["lost_packets"] == len(dropped) == 14
    assert s["reordered_packets"] == 8 and s["duplicate_packets"] == 1 and s["bad_packets"] == 2
    assert s["packets"] == 1500 - 14
    on_disk = json.loads((tmp_path / "live" / "summary.json").read_text())
    assert on_disk["lost_packets"] == 14 and on_disk["points"] == (1500 - 14) * 96
    kept = read_lvx(str(tmp_path / "live" / "recording.lvx"))
    assert len(kept.package_timestamp_ns) == 1500 - 14


def test_sensor_that_stops_and_restarts(tmp_path, packets):
    _, pk = packets
    raws = [raw for raw, _ in pk[:4000]]
    sess, th, out, port = start_session(tmp_path)
    send(port, raws[2500:4000])                              # 0.6 s of stream from t = 1.0 s
    time.sleep(0.3)
    send(port, raws[:300])                                   # the sensor's clock starts again at 0
    th.join(timeout=30)
    assert not th.is_alive()
    s = out["summary"]
    assert s["restarts"] == 1 and s["lost_packets"] == 0 and s["packets"] == 1800
    assert s["frames_closed"] >= 12 + 2 and s["late_packets"] == 0


@pytest.mark.slow
def test_stream_grouping_does_not_change_frames(packets):
    path, _ = packets
    a = run_lvx(path, batch=1).frames
    b = run_lvx(path, batch=313).frames
    assert len(a) == len(b) > 90
    assert all(x.index == y.index and np.array_equal(x.points, y.points) for x, y in zip(a, b))


def test_handshake_heartbeat_sampling_with_emulated_sensor():
    emu = SensorEmulator(("127.0.0.1", 0), ("127.0.0.1", free_port())).start()
    data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    data.bind(("127.0.0.1", 0))
    data.settimeout(5)
    try:
        c = SensorClient("127.0.0.1", data.getsockname()[1], sensor_port=emu.address[1], host_ip="127.0.0.1",
                         timeout=0.5)
        c.connect()
        assert emu.host == ("127.0.0.1", data.getsockname()[1], c.cmd_port)
        c.sampling(True)
        assert emu.sampling.is_set()
        t = threading.Thread(target=emu.stream, args=([(b"x" * 10, i * 400_032) for i in range(20)], 1.0, 2.0))
        t.start()
        assert data.recv(100) == b"x" * 10
        t.join(timeout=5)
        time.sleep(1.3)
        assert c.heartbeat_acks >= 1 and emu.counts["heartbeats"] >= 1
        c.sampling(False)
        assert not emu.sampling.is_set()
        c.close()
        assert emu.counts["handshakes"] == 1 and emu.counts["bad_frames"] == 0
    finally:
        emu.close()
        data.close()


def test_unanswered_handshake_is_a_clear_error():
    port = free_port()
    with pytest.raises(ConnectionError, match="no answer"):
        SensorClient("127.0.0.1", 1, sensor_port=port, host_ip="127.0.0.1", timeout=0.2, retries=2).connect()


@pytest.mark.slow
def test_live_with_replay_as_sensor_then_streaming_equals_kept_file(tmp_path, packets):
    path, _ = packets
    disc, cmd = free_port(), free_port()
    replay = subprocess.Popen([sys.executable, "-m", "sprintblur", "replay", path, "--to", f"127.0.0.1:{disc}",
                               "--as-sensor", "--sensor-address", f"127.0.0.1:{cmd}", "--rate", "2",
                               "--limit-packets", "7500", "--wait", "20"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out = tmp_path / "live"
        rc = subprocess.run([sys.executable, "-m", "sprintblur", "live", "--sensor", "127.0.0.1", "--sensor-port",
                             str(cmd), "--discovery-port", str(disc), "-o", str(out), "--duration", "40",
                             "--idle-stop", "1.5", "--format", "npz"], capture_output=True, text=True, timeout=90)
        assert rc.returncode == 0, rc.stderr
        o, e = replay.communicate(timeout=30)
    finally:
        replay.kill()
    assert "1 handshake" in o, o + e
    s = json.loads((out / "summary.json").read_text())
    assert s["sensor"]["discovered"]["broadcast_code"] == "0TFDH5SIM000001"
    assert s["sensor"]["heartbeat_acks"] >= 1
    assert s["packets"] == 7500 and s["lost_packets"] == 0 and s["frames"] > 40
    # `correct --streaming` over the recording live kept: the same frames, to 1e-9.
    again = tmp_path / "again"
    rc = subprocess.run([sys.executable, "-m", "sprintblur", "correct", str(out / "recording.lvx"), "--streaming",
                         "-o", str(again), "--format", "npz"], capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    live = sorted(f for f in os.listdir(out / "frames") if f.startswith("frame_"))
    offline = sorted(f for f in os.listdir(again) if f.startswith("frame_"))
    assert live == offline and len(live) == s["frames"]
    for name in live:
        a, b = np.load(out / "frames" / name), np.load(again / name)
        pa = np.stack([a["x"], a["y"], a["z"]], 1) if "x" in a else a["points"]
        pb = np.stack([b["x"], b["y"], b["z"]], 1) if "x" in b else b["points"]
        assert pa.shape == pb.shape and np.abs(pa - pb).max(initial=0) <= 1e-9
    # Its parameters are live's, frame by frame.
    pl = json.loads((out / "frames" / "frames.json").read_text())
    pc = json.loads((again / "frames.json").read_text())
    for key in ("r_t", "y_t", "z_t", "n_raw", "n_out"):
        assert np.allclose(_column(pl, key), _column(pc, key), atol=1e-9, rtol=0), key


def _column(table, key):
    return np.asarray(table["parameters"][key], float)


@pytest.mark.slow
def test_correct_streaming_writes_what_the_stream_job_gives(tmp_path, packets):
    path, _ = packets
    out = tmp_path / "s"
    from sprintblur.cli import main

    assert main(["correct", path, "--streaming", "-o", str(out), "--format", "npz", "--method", "previous"]) == 0
    job = run_lvx(path, StreamConfig(method="previous"))
    names = sorted(f for f in os.listdir(out) if f.startswith("frame_"))
    assert names == [f"frame_{f.index:05d}.npz" for f in job.frames]
    for f in job.frames[::10]:
        assert np.array_equal(np.load(out / f"frame_{f.index:05d}.npz")["points"], f.points)
    # Only what the end of the stream closed is marked so (its latency is the wait for the end).
    assert job.frames[-1].at_end and 1 <= sum(f.at_end for f in job.frames) <= 2


def test_correct_streaming_refuses_what_is_not_lvx_v1(tmp_path):
    bad = tmp_path / "cloud.csv"
    bad.write_text("x,y,z,time\n0,0,0,0\n")
    r = subprocess.run([sys.executable, "-m", "sprintblur", "correct", str(bad), "--streaming", "-o",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "LVX v1.1" in r.stderr and not (tmp_path / "o").exists()


def _reference_live_background(pts, sensor, t, size, window, fraction, angle_deg):
    """The live background by numpy alone: per window the cells each grid holds, a cell static when
    held in >= fraction of the windows; a view cell also counts through a range bin either side."""
    win = np.floor(t / window).astype(np.int64)
    angle = np.radians(angle_deg)

    def view_cells(s):
        rng = np.linalg.norm(s, axis=1)
        az, el = np.arctan2(s[:, 1], s[:, 0]), np.arctan2(s[:, 2], np.hypot(s[:, 0], s[:, 1]))
        return np.floor(np.stack([az / angle, el / angle, rng / size], axis=1)).astype(np.int64)

    grids = (np.floor(pts / size).astype(np.int64), view_cells(sensor))
    statics = []
    for cells in grids:
        count = {}
        for w in np.unique(win):
            for c in {tuple(c) for c in cells[win == w]}:
                count[c] = count.get(c, 0) + 1
        statics.append({c for c, n in count.items() if n >= fraction * np.unique(win).size})

    def mask(q_track, q_sensor):
        vox = [tuple(c) in statics[0] for c in np.floor(q_track / size).astype(np.int64)]
        view = [any((c[0], c[1], c[2] + d) in statics[1] for d in (-1, 0, 1)) for c in view_cells(q_sensor)]
        return np.array(vox) | np.array(view)

    return mask


def test_background_learnt_window_by_window_equals_a_numpy_reference():
    from sprintblur.background import BackgroundModel, OccupancyLearner

    rng = np.random.default_rng(3)
    n = 6000
    t = np.sort(rng.uniform(0, 1.0, n))
    static = rng.uniform([-5, -5, 0], [5, 5, 2], (40, 3))
    pts = static[rng.integers(0, 40, n)] + rng.normal(0, 0.02, (n, 3))
    mover = rng.random(n) < 0.2                     # a body crossing the scene: never static
    pts[mover] = np.c_[-4 + 8 * t[mover], np.zeros(mover.sum()), np.ones(mover.sum())]
    sensor = pts + [10.0, 0.0, -0.8]
    sensor[::7] *= 3.0                              # far returns, for the view grid
    ref = _reference_live_background(pts, sensor, t, 0.15, 0.2, 0.5, 0.25)
    query_track = np.r_[pts, rng.uniform(-6, 6, (3000, 3))]
    query_sensor = np.r_[sensor, query_track[n:] * 2.5 + [10.0, 0.0, -0.8]]
    expected = ref(query_track, query_sensor)
    whole = BackgroundModel.learn(pts, sensor, t, 0.15, 0.2, 0.5)
    # In packets: the first window counted, then late points of it (reordered on the wire), then the rest.
    inc = OccupancyLearner(0.15, 0.2, 0.5)
    first = np.flatnonzero(t < 0.2)
    late = first[::9]
    inc.add(pts[np.setdiff1d(first, late)], sensor[np.setdiff1d(first, late)], t[np.setdiff1d(first, late)])
    inc.reduce_before(0.2)
    inc.add(pts[late], sensor[late], t[late])
    for chunk in np.array_split(np.arange(first.size, n), 37):
        inc.add(pts[chunk], sensor[chunk], t[chunk])
        inc.reduce_before(float(t[chunk].max()))
    model = inc.model()
    assert model.windows == whole.windows == 5
    assert 0 < expected.sum() < expected.size
    np.testing.assert_array_equal(whole.mask(query_track, query_sensor), expected)
    np.testing.assert_array_equal(model.mask(query_track, query_sensor), expected)
    assert not model.mask(pts[mover], sensor[mover]).all()
    assert model.mask(pts[~mover], sensor[~mover]).mean() > 0.9
    # A point beyond the core's range is never background, and refuses nothing.
    assert not model.mask(np.array([[2e7, 0, 0]]), np.array([[2e7, 0, 0]])).any()


def test_sprint_curve_from_the_last_window_fits_as_the_batch_fit():
    import warnings

    from sprintblur.motion import fit_sprint_curve
    from sprintblur.sprint_model import frame_displacement_jacobian as _sprint_terms
    from sprintblur.motion import fit_displacement_curve

    rng = np.random.default_rng(5)
    start = None
    for k in range(30):                              # a window moving on by one frame, 0.5-2 s in
        t = 0.5 + 0.05 * (k + np.arange(10))
        d = _sprint_terms(t, 0.05, 10.0, 1.2, 0.2)[0] + rng.normal(0, 0.01, t.size)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = fit_displacement_curve(t, d, "sprint", 0.05)
        got = fit_sprint_curve(t, d, 0.05, start)
        start = [got.params[n] for n in ("v_max", "tau", "t_start")]
        assert got.rms_residual <= ref.rms_residual + 1e-6
        assert abs(got(t[-1]) - ref(t[-1])) < 5e-3
    with pytest.raises(ValueError, match="at least 3"):
        fit_sprint_curve([0.1, 0.2], [0.3, 0.3], 0.05)


def test_cell_clusters_never_merge_what_the_points_keep_apart():
    from sprintblur import _core
    from sprintblur.extraction import cell_clusters

    rng = np.random.default_rng(11)
    body = rng.normal([0, 0, 1], [0.15, 0.1, 0.4], (3000, 3))            # dense: many points a cell
    other = rng.normal([0, 2.0, 1], [0.1, 0.1, 0.3], (400, 3))           # a second person beside it
    stray = rng.uniform([-20, -5, 0], [20, 5, 3], (300, 3))
    pts = np.concatenate([other, body, stray])
    exact = _core.euclidean_clusters(pts, 0.25, 3)
    got = cell_clusters(pts, 0.25, 3)
    assert got.shape == exact.shape and got.dtype == np.int32
    # Each cell cluster lies inside one exact cluster (a refinement: nothing merged) ...
    for c in range(int(got.max()) + 1):
        assert np.unique(exact[got == c]).size == 1
    # ... the two people are apart, labelled by size (the body 0, the other 1) as the core labels them.
    assert np.array_equal(got[400:3400] == 0, exact[400:3400] == 0) and (got[400:3400] == 0).mean() > 0.99
    assert np.array_equal(got[:400] == 1, exact[:400] == 1) and (got[:400] == 1).mean() > 0.95
    assert (got == -1).sum() >= (exact == -1).sum()
    assert cell_clusters(np.zeros((0, 3)), 0.25, 3).size == 0


def test_occupancy_neighbour_axis_equals_a_numpy_reference():
    from sprintblur.background import occupancy

    rng = np.random.default_rng(2)
    pts = rng.uniform(-3, 3, (4000, 3))
    model = occupancy(0.15, 1.0, 0.0)
    model.add(pts[:1500], np.full(1500, 0.5))
    cells = {tuple(c) for c in np.floor(pts[:1500] / 0.15).astype(np.int64)}
    query = rng.uniform(-4, 4, (20000, 3))
    qc = np.floor(query / 0.15).astype(np.int64)
    for axis in (-1, 0, 2):
        steps = (0,) if axis < 0 else (-1, 0, 1)
        unit = np.eye(3, dtype=np.int64)[max(axis, 0)]
        ref = np.array([any(tuple(c + d * unit) in cells for d in steps) for c in qc])
        got = model.static_mask(query, 1.0, neighbour_axis=axis)
        np.testing.assert_array_equal(got, ref)
        assert 0 < got.sum() < got.size
    with pytest.raises(ValueError, match="neighbour_axis"):
        model.static_mask(query, 1.0, neighbour_axis=3)


def test_packets_from_other_hosts_are_rejected_unread(tmp_path, packets):
    """Only the allowed host's packets are parsed and kept: well-formed packets and junk from
    another address (127.0.0.2, a real second socket) are counted and leave no trace."""
    _, pk = packets
    raws = [raw for raw, _ in pk[:800]]
    sess, th, out, port = start_session(tmp_path, allow=("127.0.0.1",))
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind(("127.0.0.2", 0))
    fake = [bytearray(r) for r in raws[:300]]
    for f in fake:
        f[-20:] = b"\x7f" * 20                                  # invented points
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i, raw in enumerate(raws):
        s.sendto(raw, ("127.0.0.1", port))
        if i < 300:
            intruder.sendto(bytes(fake[i]), ("127.0.0.1", port))
            intruder.sendto(os.urandom(1362), ("127.0.0.1", port))
        if i % 10 == 0:
            time.sleep(0.001)
    s.close()
    intruder.close()
    th.join(timeout=30)
    assert not th.is_alive()
    summary = out["summary"]
    assert summary["rejected_source_packets"] == 600 and summary["bad_packets"] == 0
    assert summary["packets"] == 800 and summary["lost_packets"] == 0 and summary["queue_dropped_packets"] == 0
    kept = read_lvx(str(tmp_path / "live" / "recording.lvx"))
    src = read_lvx(packets[0])
    assert np.array_equal(kept.points, src.points[:800 * 96])   # not one invented point


def test_the_allowed_hosts_are_checked():
    from sprintblur.livox_sdk.packet_stats import SourceFilter

    f = SourceFilter(("127.0.0.1", " 10.0.0.5"))
    assert f.accepts("10.0.0.5") and not f.accepts("10.0.0.6") and f.rejected == 1
    assert SourceFilter(()).accepts("1.2.3.4")
    with pytest.raises(ValueError, match="not an IP address"):
        SourceFilter(("sensor.local",))


def _job_over(pk, cfg, until_s):
    """The streaming job fed the packets of the first ``until_s`` seconds, not finished; each frame
    with the stream time (s from the first packet) of the packet block that let it out."""
    job, out_at, state = StreamJob(cfg, clock=lambda: 0.0), [], {}
    job.on_frame = lambda f: out_at.append((f.index, state["t"]))
    t0 = pk[0][1]
    for i in range(0, len(pk), 25):
        block = [P.parse_data_packet(raw) for raw, ns in pk[i:i + 25] if ns - t0 < until_s * 1e9]
        if not block:
            break
        state["t"] = (block[-1].timestamp_ns - t0) * 1e-9
        job.add_packets(block, lambda dt: P.interval_for(dt, None), [0.0] * len(block))
    return job, out_at


def test_frames_go_out_from_the_first_before_the_background_is_learnt(packets):
    _, pk = packets
    job, out_at = _job_over(pk, StreamConfig(), 0.5)
    assert job.background is None                     # still learning at 0.5 s
    # The runner is in every frame from the start: frame k is out within a frame or two of its end
    # (the first waits for a second frame to give a displacement).
    assert [k for k, _ in out_at] == list(range(len(out_at))) and len(out_at) >= 7
    assert all(t <= 0.05 * (k + 1) + 0.05 + 0.03 for k, t in out_at)
    assert all(np.isfinite(f.points).all() and f.n_raw > 1000 for f in job.frames)
    # Held until the model exists, the same frames come out only at background_s.
    held_job, held_at = _job_over(pk, StreamConfig(ground_clearance=None), 0.5)
    assert held_at == [] and held_job.background is None


def test_ground_plane_before_the_scene_is_learnt():
    from sprintblur.background import GroundPlane

    pts = np.array([[1.0, 0.0, -0.2], [1.0, 0.0, 0.04], [1.0, 0.0, 0.06], [1.0, 0.0, 1.5]])
    assert GroundPlane(0.05).mask(pts, pts).tolist() == [True, True, False, False]
    for bad in (float("nan"), float("inf"), 11.0, "0.05"):
        with pytest.raises(ValueError, match="ground_clearance"):
            StreamConfig(ground_clearance=bad)


def test_packet_counts_of_a_long_stream_keep_a_bounded_set():
    from sprintblur.livox_sdk.packet_stats import PacketStats

    stats = PacketStats(4167, 2)
    period = P.packet_period_ns(2, 4167)

    def packet(i):
        return P.DataPacket(5, 1, 1, 0, 0, 2, 10**9 + i * period, b"")

    missing = [i for i in range(100_000) if i % 997 == 5]
    late = set(missing[::2])                     # these come 3 packets later, the others never
    dups = 0
    for i in range(100_000):                     # 40 s of a Tele-15
        if i % 997 != 5:
            assert stats.add(packet(i))
        if i - 3 in late:
            assert stats.add(packet(i - 3))
        if i % 101 == 0 and i > 2000 and (i - 2000) % 997 != 5:   # a duplicate from 0.8 s back, one of the newest
            assert not stats.add(packet(i - 2000)) and not stats.add(packet(i - (i % 997 == 5)))
            dups += 2
    assert stats.lost == len(missing) - len(late)
    assert stats.reordered == len(late) and stats.duplicates == dups
    assert len(next(iter(stats._streams.values()))["seen"]) < 20_000    # not every timestamp kept
