"""ROS 1 and ROS 2 bags written by rosbags' own writers, read back exactly; bags without point clouds refused."""
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2

from sprintblur.io import rosbag as rb
from sprintblur.io.read import iter_chunks, read

CUSTOM = "livox_ros_driver/msg/CustomMsg"


def _store(ros2):
    return rb.typestore(ros2)


def _header(store, stamp, frame_id):
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    extra = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}
    return Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=frame_id, **extra)


def _custom(store, k, n, rng, pkg="livox_ros_driver"):
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    P, M = T[f"{pkg}/msg/CustomPoint"], T[f"{pkg}/msg/CustomMsg"]
    base = 1_700_000_000_000_000_000 + k * 100_000_000
    off = np.sort(rng.integers(0, 100_000_000, n)).astype(np.uint32)
    xyz = rng.normal(0, 5, (n, 3)).astype(np.float32)
    refl = rng.integers(0, 256, n).astype(np.uint8)
    pts = [P(offset_time=int(off[i]), x=float(xyz[i, 0]), y=float(xyz[i, 1]), z=float(xyz[i, 2]),
             reflectivity=int(refl[i]), tag=int(i % 4), line=int(i % 6)) for i in range(n)]
    msg = M(header=_header(store, base, "livox_frame" + "x" * k),
            timebase=base, point_num=n, lidar_id=1, rsvd=np.zeros(3, np.uint8), points=pts)
    return msg, base + off.astype(np.int64), xyz.astype(np.float64), refl


def _cloud2(store, k, n, rng, time_field="timestamp", time_dtype=(8, "f8")):
    T = store.types
    Header, Time, PF = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"], T["sensor_msgs/msg/PointField"]
    stamp = 1_600_000_000_000_000_000 + k * 50_000_000
    code, tdt = time_dtype
    dt = np.dtype({"names": ["x", "y", "z", "intensity", "tag", "line", time_field],
                   "formats": ["<f4", "<f4", "<f4", "<f4", "u1", "u1", "<" + tdt],
                   "offsets": [0, 4, 8, 12, 16, 17, 24], "itemsize": 32})
    rec = np.zeros(n, dt)
    rec["x"], rec["y"], rec["z"] = rng.normal(0, 5, (3, n)).astype(np.float32)
    rec["intensity"] = rng.integers(0, 256, n)
    rec["tag"], rec["line"] = np.arange(n) % 4, np.arange(n) % 6
    off_ns = np.sort(rng.integers(0, 50_000_000, n))
    rec[time_field] = (stamp + off_ns) * 1e-9 if tdt == "f8" else off_ns
    fields = [PF(name=nm, offset=dt.fields[nm][1], datatype=c, count=1)
              for nm, c in zip(dt.names, [7, 7, 7, 7, 2, 2, code])]
    msg = T["sensor_msgs/msg/PointCloud2"](
        header=_header(store, stamp, "livox"), height=1, width=n,
        fields=fields, is_bigendian=False, point_step=32, row_step=32 * n,
        data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)
    return msg, stamp + off_ns, rec


def _write(path, ros2, topics, storage=None):
    """topics: {topic: (msgtype, [msgs])}"""
    store = _store(ros2)
    if ros2:
        w = Writer2(path, version=9, **({"storage_plugin": storage} if storage else {}))
    else:
        w = Writer1(path)
    with w:
        conns = {t: w.add_connection(t, mt, typestore=store) for t, (mt, _) in topics.items()}
        for t, (mt, msgs) in topics.items():
            for i, m in enumerate(msgs):
                data = store.serialize_cdr(m, mt) if ros2 else store.serialize_ros1(m, mt)
                w.write(conns[t], 1_000 + i, data)


@pytest.mark.parametrize("ros2", [False, True])
def test_custom_msg_bag(tmp_path, ros2):
    rng = np.random.default_rng(5)
    store = _store(ros2)
    parts = [_custom(store, k, n, rng) for k, n in enumerate([7, 30, 1, 12])]
    path = tmp_path / ("b2" if ros2 else "b.bag")
    _write(path, ros2, {"/livox/lidar": (CUSTOM, [p[0] for p in parts]),
                        "/status": ("std_msgs/msg/String", [store.types["std_msgs/msg/String"](data="ok")])})
    rec = read(path)
    assert rec.metadata["topic"] == "/livox/lidar" and rec.metadata["n_messages"] == 4
    np.testing.assert_array_equal(rec.time_ns, np.concatenate([p[1] for p in parts]))
    np.testing.assert_array_equal(rec.points, np.concatenate([p[2] for p in parts]))
    np.testing.assert_array_equal(rec.reflectivity, np.concatenate([p[3] for p in parts]))
    assert rec.line.tolist() == [i % 6 for n in (7, 30, 1, 12) for i in range(n)]
    chunks = list(iter_chunks(path, chunk_points=48_000))     # two messages a chunk
    assert [len(c) for c in chunks] == [37, 13]
    np.testing.assert_array_equal(np.concatenate([c.time_ns for c in chunks]), rec.time_ns)
    # The NumPy fast path agrees with rosbags' own deserializer on every message.
    reader, tmp = rb._open(path)
    with reader:
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == "/livox/lidar"]):
            fast = rb._custom_fast(raw, reader.is2)
            slow = rb._custom_slow(reader.deserialize(raw, conn.msgtype))
            assert fast is not None and fast[1] == slow[1]
            np.testing.assert_array_equal(fast[2], slow[2])


@pytest.mark.parametrize("ros2", [False, True])
def test_pointcloud2_bag(tmp_path, ros2):
    rng = np.random.default_rng(6)
    store = _store(ros2)
    parts = [_cloud2(store, k, 40, rng, "offset_time", (6, "u4")) for k in range(3)]
    path = tmp_path / ("p2" if ros2 else "p.bag")
    _write(path, ros2, {"/points": ("sensor_msgs/msg/PointCloud2", [p[0] for p in parts])})
    rec = read(path)
    np.testing.assert_array_equal(rec.time_ns, np.concatenate([p[1] for p in parts]))
    exp = np.concatenate([np.stack([p[2][a] for a in "xyz"], 1) for p in parts]).astype(np.float64)
    np.testing.assert_array_equal(rec.points, exp)
    assert rec.tag.tolist() == [i % 4 for _ in range(3) for i in range(40)]
    assert rec.reflectivity.tolist() == np.concatenate([p[2]["intensity"] for p in parts]).astype(int).tolist()


def test_pointcloud2_absolute_float_timestamps_and_topic_choice(tmp_path):
    rng = np.random.default_rng(8)
    store = _store(False)
    pc = [_cloud2(store, k, 20, rng) for k in range(2)]
    cm = [_custom(store, 0, 5, rng, pkg="livox_ros_driver2")]
    path = tmp_path / "m.bag"
    _write(path, False, {"/cloud": ("sensor_msgs/msg/PointCloud2", [p[0] for p in pc]),
                         "/livox2": ("livox_ros_driver2/msg/CustomMsg", [cm[0][0]])})
    auto = read(path)               # two point-cloud topics: the only CustomMsg one wins
    assert auto.metadata["topic"] == "/livox2" and len(auto) == 5
    rec = read(path, topic="/cloud")
    # float64 epoch seconds hold the time to a few hundred ns
    np.testing.assert_allclose(rec.time_ns, np.concatenate([p[1] for p in pc]), atol=500, rtol=0)
    with pytest.raises(ValueError, match="no topic '/nope'"):
        read(path, topic="/nope")


def test_bag_refusals(tmp_path):
    store = _store(False)
    path = tmp_path / "empty.bag"
    _write(path, False, {"/status": ("std_msgs/msg/String", [store.types["std_msgs/msg/String"](data="a")]),
                         "/s": ("std_msgs/msg/String", [store.types["std_msgs/msg/String"](data="hi")])})
    with pytest.raises(ValueError, match="no point clouds.*/status"):
        read(path)
    with pytest.raises(ValueError, match="not a point cloud"):
        read(path, topic="/s")
    rng = np.random.default_rng(1)
    two = tmp_path / "two.bag"
    _write(two, False, {"/a": ("sensor_msgs/msg/PointCloud2", [_cloud2(store, 0, 3, rng)[0]]),
                        "/b": ("sensor_msgs/msg/PointCloud2", [_cloud2(store, 0, 3, rng)[0]])})
    with pytest.raises(ValueError, match="several point-cloud topics"):
        read(two)
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x01" * 64)
    with pytest.raises(ValueError, match="cannot open the bag"):
        read(broken)
    ros2 = tmp_path / "r2"
    _write(ros2, True, {"/s": ("std_msgs/msg/String", [_store(True).types["std_msgs/msg/String"](data="x")])})
    with pytest.raises(ValueError, match="no point clouds"):
        read(ros2)


def test_ros2_mcap_storage_and_storage_file_path(tmp_path):
    from rosbags.rosbag2 import StoragePlugin

    rng = np.random.default_rng(9)
    store = _store(True)
    parts = [_custom(store, k, 5, rng) for k in range(2)]
    path = tmp_path / "m2"
    _write(path, True, {"/livox/lidar": (CUSTOM, [p[0] for p in parts])}, storage=StoragePlugin.MCAP)
    rec = read(path)
    np.testing.assert_array_equal(rec.time_ns, np.concatenate([p[1] for p in parts]))
    storage_file = next(path.glob("*.mcap"))
    np.testing.assert_array_equal(read(storage_file).points, rec.points)
    lone = tmp_path / "lone.mcap"
    lone.write_bytes(storage_file.read_bytes())
    with pytest.raises(ValueError, match="metadata.yaml"):
        read(lone)


@pytest.mark.parametrize("ros2", [False, True])
def test_empty_bags(tmp_path, ros2):
    nothing = tmp_path / ("n2" if ros2 else "n.bag")
    _write(nothing, ros2, {})
    with pytest.raises(ValueError, match="no point clouds.*topics: none"):
        read(nothing)
    silent = tmp_path / ("s2" if ros2 else "s.bag")
    _write(silent, ros2, {"/livox/lidar": (CUSTOM, [])})
    with pytest.raises(ValueError, match="has no messages"):
        read(silent)


def test_pointcloud2_rows_padding_and_big_endian():
    store = _store(True)
    T = store.types
    PF = T["sensor_msgs/msg/PointField"]
    w, h, step, row = 3, 2, 16, 3 * 16 + 8          # organised cloud, 8 padding bytes a row
    dt = np.dtype({"names": ["x", "y", "z", "t"], "formats": [">f4", ">f4", ">f4", ">u4"],
                   "offsets": [0, 4, 8, 12], "itemsize": 16})
    data = np.zeros((h, row), np.uint8)
    pts = np.zeros((h, w), dt)
    pts["x"] = np.arange(6).reshape(2, 3)
    pts["t"] = np.arange(6).reshape(2, 3) * 1000
    for r in range(h):
        data[r, :w * step] = np.frombuffer(pts[r].tobytes(), np.uint8)
    msg = T["sensor_msgs/msg/PointCloud2"](
        header=_header(store, 10**18, "f"), height=h, width=w,
        fields=[PF(name=n, offset=o, datatype=c, count=1) for n, o, c in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("t", 12, 6))],
        is_bigendian=True, point_step=step, row_step=row, data=data.reshape(-1), is_dense=True)
    xyz, t_ns, extras, src = rb._cloud2(msg, None, "mem")
    assert xyz[:, 0].tolist() == [0, 1, 2, 3, 4, 5]
    assert (t_ns - 10**18).tolist() == [0, 1000, 2000, 3000, 4000, 5000] and "offset" in src
    short = T["sensor_msgs/msg/PointCloud2"](
        header=msg.header, height=h, width=w, fields=msg.fields, is_bigendian=True, point_step=step,
        row_step=row, data=data.reshape(-1)[:-10], is_dense=True)
    with pytest.raises(ValueError, match="row_step x height"):
        rb._cloud2(short, None, "mem")


@pytest.mark.parametrize("ros2", [False, True])
def test_bags_with_the_same_definitions_share_one_typestore(tmp_path, ros2):
    rng = np.random.default_rng(9)
    store = _store(ros2)
    clouds = [_cloud2(store, k, 5, rng) for k in range(2)]
    paths = []
    for name, extra in (("a", {}), ("b", {}), ("c", {"/s": ("std_msgs/msg/String",
                                                             [store.types["std_msgs/msg/String"](data="x")])})):
        paths.append(tmp_path / (name if ros2 else f"{name}.bag"))
        _write(paths[-1], ros2, {"/points": (rb.POINTCLOUD2, [c[0] for c in clouds]), **extra})
    stores = []
    for p in paths:
        reader, tmp = rb._open(p)
        with reader:
            stores.append(reader.typestore)
            assert {c.topic for c in reader.connections} == ({"/points", "/s"} if p.stem == "c" else {"/points"})
        want = np.concatenate([np.stack([c[2][a] for a in "xyz"], axis=1) for c in clouds]).astype(np.float64)
        np.testing.assert_array_equal(read(p).points, want)
    assert stores[0] is stores[1] and stores[2] is not stores[0]      # other connections: a store of their own
