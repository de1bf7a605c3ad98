"""Write the seed corpus: small files of every family made by the project's own writers and the
test suite's file builders. ``python fuzz/make_seeds.py DIR`` writes DIR/<family>/*."""
from __future__ import annotations

import os
import shutil
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "python"))


def _put(out, family, name, data: bytes):
    if data[:4] == b"LASF" and len(data) >= 94:
        # The writers stamp today's date into a LAS header: a fixed one keeps the seeds, and the
        # short fuzz pass grown from them, the same on any day.
        data = data[:90] + (1).to_bytes(2, "little") + (2020).to_bytes(2, "little") + data[94:]
    d = os.path.join(out, family)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def _recording(n=40, seed=0):
    from sprintblur.io.recording import PointRecording

    rng = np.random.default_rng(seed)
    return PointRecording(rng.normal(size=(n, 3)), np.linspace(0, 0.1, n), time_ns=np.arange(n) * 2500,
                          reflectivity=rng.integers(0, 255, n), tag=np.zeros(n), line=np.ones(n))


def _laz_formats(out, tmp, rng):
    import laspy

    for fmt, version in ((1, "1.2"), (3, "1.2"), (7, "1.4"), (8, "1.4")):
        las = laspy.create(point_format=fmt, file_version=version)
        n = 30
        las.x, las.y, las.z = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
        las.intensity = rng.integers(0, 255, n)
        las.gps_time = np.linspace(0, 1, n)
        if "red" in las.point_format.dimension_names:
            las.red, las.green, las.blue = (rng.integers(0, 65535, n) for _ in range(3))
        p = os.path.join(tmp, f"f{fmt}.laz")
        las.write(p, do_compress=True, laz_backend=laspy.LazBackend.Lazrs)
        _put(out, "las", f"format{fmt}.laz", open(p, "rb").read())


def main(out):
    from sprintblur.io.lvx import write_lvx
    from sprintblur.io.writers import write_recording
    from test_io_lvx import _records, _u64, build_lvx, build_lvx2

    os.makedirs(out, exist_ok=True)
    tmp = tempfile.mkdtemp()
    try:
        rec = _recording()
        # LVX: the writer's Tele-15 file, and the builders' files of every data type, v0 layout, IMU.
        rng = np.random.default_rng(1)
        p = os.path.join(tmp, "w.lvx")
        write_lvx(p, rng.integers(-5000, 5000, (2 * 96, 3)), rng.integers(0, 255, 192), np.zeros(192, int),
                  np.array([10, 4_000_000]))
        _put(out, "lvx", "writer.lvx", open(p, "rb").read())
        _put(out, "cli", "writer.lvx", open(p, "rb").read())
        for d, n in ((0, 100), (1, 100), (2, 96), (3, 96), (4, 48), (5, 48), (6, 1), (7, 30), (8, 30)):
            _put(out, "lvx", f"type{d}.lvx", bytes(build_lvx([[(0, d, 0, _u64(10), _records(rng, d, n))]])))
        _put(out, "lvx", "v0.lvx", bytes(build_lvx([[(0, 2, 0, _u64(5), _records(rng, 2, 96))]], v0=True)))
        _put(out, "lvx", "utc.lvx", bytes(build_lvx([[(0, 2, 3, bytes([24, 5, 17, 9, 0, 1, 2, 3]),
                                                       _records(rng, 2, 96))]])))
        _put(out, "lvx2", "a.lvx2", bytes(build_lvx2([(7, 1, 5, [(1, 2, 3, 4, 5)] * 20),
                                                       (7, 2, 6, [(1, 2, 3, 4, 5)] * 7)])))
        _put(out, "lvx2", "one.lvx2", bytes(build_lvx2([(7, 2, 1, [(9, 8, 7, 6, 5)] * 3)])))
        # PCD, PLY, LAS, LAZ, CSV, NPZ through the project's writers.
        for family, name, kw in (("pcd", "b.pcd", {}), ("pcd", "c.pcd", {"pcd_encoding": "binary_compressed"}),
                                 ("pcd", "a.pcd", {"pcd_encoding": "ascii"}), ("ply", "b.ply", {}),
                                 ("ply", "a.ply", {"ply_binary": False}), ("las", "b.las", {}),
                                 ("las", "b.laz", {}), ("text", "b.csv", {}), ("npz", "b.npz", {})):
            p = os.path.join(tmp, name)
            write_recording(p, rec, **kw)
            _put(out, family, name, open(p, "rb").read())
            _put(out, "cli", name, open(p, "rb").read())
        # LAZ of other point formats, written by laspy itself: point-wise compression (formats 1 and 3,
        # LAS 1.2), layered with colour and NIR (formats 7 and 8), few points a chunk.
        _laz_formats(out, tmp, rng)
        # Text as found in the wild: Livox Viewer CSV, trailing delimiters, no header, spaces.
        from test_io_formats import _livox_rows

        _put(out, "text", "viewer.csv", ("Version,Slot ID,LiDAR Index,Rsvd,Error Code,Timestamp Type,Data Type,"
                                         "Timestamp,X,Y,Z,Reflectivity,Tag,Ori_x,Ori_y,Ori_z,Ori_radius,"
                                         "Ori_theta,Ori_phi\n" + "".join(_livox_rows(1000, 5))).encode())
        _put(out, "text", "trailing.csv", b"x,y,z,intensity,\n1.5,2,3,40,\n4,5,6.25,41,\n")
        _put(out, "text", "plain.txt", b"# x y z t\n1 2 3 0.5\n4 5 6 0.75\n")
        _put(out, "text", "semi.csv", b"stamp;px;py;pz;i\n1000;1;2;3;9\n2000;4;5;6;8\n")
        # NPY: plain, with time, structured.
        for name, arr in (("xyz.npy", rng.normal(size=(5, 3))), ("xyzt.npy", rng.normal(size=(4, 5)).astype("<f4")),
                          ("rec.npy", np.zeros(3, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<f8")]))):
            p = os.path.join(tmp, name)
            np.save(p, arr)
            _put(out, "npy", name, open(p, "rb").read())
        # Datagrams: real data packets of the default run's kind and the SDK's command frames.
        from sprintblur.livox_sdk import protocol as P

        def datagrams(items):
            return b"".join(len(d).to_bytes(2, "little") + d for d in items)

        recs = rng.integers(-3000, 3000, (96, 3)).astype("<i4")
        refl = rng.integers(0, 255, 96).astype("u1")
        body = b"".join(x.tobytes() + bytes([r, 0]) for x, r in zip(recs, refl))
        stream = [P.build_data_packet(2, 10_000_000 + k * 400_000, body) for k in range(300)]
        _put(out, "net", "stream.bin", datagrams(stream))
        cmds = [P.broadcast_message(0, "0TFDH5SIM000001"), P.handshake_request(1, "127.0.0.1", 56001, 56002),
                P.heartbeat_ack(2), P.sampling_request(3, True)]
        _put(out, "net", "commands.bin", datagrams(cmds + stream[:20]))
        _put(out, "net", "restart.bin", datagrams(stream[:100] + [P.build_data_packet(2, 5_000_000, body)] + stream[100:160]))
        # Bags (ROS 1 and the .db3 of a ROS 2 bag, whose metadata.yaml the rosbag2 target keeps fixed).
        from test_io_rosbag import CUSTOM, _cloud2, _custom, _store, _write

        _write(os.path.join(tmp, "g.bag"), False, {"/l": (CUSTOM, [_custom(_store(False), k, 5, rng)[0] for k in range(2)])})
        _put(out, "rosbag1", "custom.bag", open(os.path.join(tmp, "g.bag"), "rb").read())
        _write(os.path.join(tmp, "c.bag"), False, {"/c": ("sensor_msgs/msg/PointCloud2",
                                                          [_cloud2(_store(False), k, 4, rng)[0] for k in range(2)])})
        _put(out, "rosbag1", "cloud2.bag", open(os.path.join(tmp, "c.bag"), "rb").read())
        _write(os.path.join(tmp, "bag"), True, {"/l": (CUSTOM, [_custom(_store(True), k, 5, rng)[0] for k in range(2)])})
        db = [f for f in os.listdir(os.path.join(tmp, "bag")) if f.endswith(".db3")][0]
        _put(out, "rosbag2", "custom.db3", open(os.path.join(tmp, "bag", db), "rb").read())
        meta = open(os.path.join(tmp, "bag", "metadata.yaml")).read().replace(db, "bag_0.db3")
        with open(os.path.join(out, "rosbag2-metadata.yaml"), "w") as f:
            f.write(meta)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build", "fuzz", "seeds"))
