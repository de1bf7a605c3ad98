"""Livox LVX v1.1 point data: layouts of data types 0-8, decoding, per-point time.

Shared by every LVX reader: a package's points are one NumPy structured array (one row a
record) and decode without a Python loop, whether one package or a memory-mapped block of
thousands of same-type packages is given.

Spherical records give the zenith angle theta and azimuth phi in 0.01 degree:
x = d sin(theta) cos(phi), y = d sin(theta) sin(phi), z = d cos(theta).
Multi-return records (types 4, 5, 7, 8) become one point a return, the returns of a record
next to each other and sharing its time. The older v0 layout stores the Cartesian coordinates
and depths as float32 metres instead of integer millimetres (same record sizes).
"""
from __future__ import annotations

import struct

import numpy as np

# The header of a Livox SDK v1 data packet (version, slot, lidar id, reserved, status code,
# timestamp type, data type, timestamp), as the sensor sends it and as an LVX v1.1 package stores
# it after a device index byte: defined here once, as a struct and as a numpy dtype.
DATA_HEADER = struct.Struct("<BBBBIBB8s")                        # 18 bytes
PACKAGE_HEADER = struct.Struct("<B" + DATA_HEADER.format[1:])    # 19 bytes: device index + the above

# Device types of LVX v1.1 device info.
DEVICE_TYPES = {0: "hub", 1: "mid-40/mid-100", 2: "tele-15", 3: "horizon", 6: "mid-70", 7: "avia"}
# Time between consecutive records of a package, ns, by device type.
POINT_INTERVAL_NS = {1: 10_000, 2: 4_167, 3: 4_167, 6: 10_000, 7: 4_167}
IMU_DATA_TYPE = 6

PACKAGE_HEADER_DTYPE = np.dtype([("device_index", "u1"), ("version", "u1"), ("slot_id", "u1"),
                                 ("lidar_id", "u1"), ("reserved", "u1"), ("status_code", "<u4"),
                                 ("timestamp_type", "u1"), ("data_type", "u1"), ("timestamp", "u1", (8,))])
assert PACKAGE_HEADER_DTYPE.itemsize == PACKAGE_HEADER.size == 1 + DATA_HEADER.size
# Byte offsets inside the package header, for strided checks on a memory map.
DATA_TYPE_OFFSET = PACKAGE_HEADER_DTYPE.fields["data_type"][1]
DEVICE_INDEX_OFFSET = 0


def _ret(i, coord, spherical):
    if spherical:
        return [(f"depth{i}", coord), (f"reflectivity{i}", "u1"), (f"tag{i}", "u1")]
    return [(f"x{i}", coord), (f"y{i}", coord), (f"z{i}", coord), (f"reflectivity{i}", "u1"), (f"tag{i}", "u1")]


def _layouts(coord):
    """Record dtypes by data type; ``coord`` is the dtype of coordinates and depths."""
    ang = [("theta", "<u2"), ("phi", "<u2")]
    return {
        0: (np.dtype([("x", coord), ("y", coord), ("z", coord), ("reflectivity", "u1")]), 100),
        1: (np.dtype([("depth", coord)] + ang + [("reflectivity", "u1")]), 100),
        2: (np.dtype([("x", coord), ("y", coord), ("z", coord), ("reflectivity", "u1"), ("tag", "u1")]), 96),
        3: (np.dtype([("depth", coord)] + ang + [("reflectivity", "u1"), ("tag", "u1")]), 96),
        4: (np.dtype(_ret(1, coord, False) + _ret(2, coord, False)), 48),
        5: (np.dtype(ang + _ret(1, coord, True) + _ret(2, coord, True)), 48),
        6: (np.dtype([("gyro_x", "<f4"), ("gyro_y", "<f4"), ("gyro_z", "<f4"),
                      ("acc_x", "<f4"), ("acc_y", "<f4"), ("acc_z", "<f4")]), 1),
        7: (np.dtype(_ret(1, coord, False) + _ret(2, coord, False) + _ret(3, coord, False)), 30),
        8: (np.dtype(ang + _ret(1, coord, True) + _ret(2, coord, True) + _ret(3, coord, True)), 30),
    }


RECORD_LAYOUTS = {1: _layouts("<i4"), 0: _layouts("<f4")}   # by layout generation: v1.1, v0
RETURNS = {0: 1, 1: 1, 2: 1, 3: 1, 4: 2, 5: 2, 7: 3, 8: 3}
SPHERICAL = {1, 3, 5, 8}
assert [RECORD_LAYOUTS[1][k][0].itemsize for k in range(9)] == [13, 9, 14, 10, 28, 16, 24, 42, 22]
assert all(RECORD_LAYOUTS[0][k][0].itemsize == RECORD_LAYOUTS[1][k][0].itemsize for k in range(9))


def record_layout(data_type: int, generation: int = 1):
    """(record dtype, records per package) of a data type; ValueError for an unknown one."""
    try:
        return RECORD_LAYOUTS[generation][int(data_type)]
    except KeyError:
        raise ValueError(f"unknown LVX point data type {data_type}") from None


def package_size(data_type: int, generation: int = 1) -> int:
    dt, n = record_layout(data_type, generation)
    return PACKAGE_HEADER_DTYPE.itemsize + n * dt.itemsize


def point_interval_ns(device_type: int) -> int:
    try:
        return POINT_INTERVAL_NS[int(device_type)]
    except KeyError:
        raise ValueError(f"no known point interval for device type {device_type} "
                         f"({DEVICE_TYPES.get(device_type, 'unknown')}); pass point_interval_ns") from None


def decode_timestamps(timestamp_type, raw) -> np.ndarray:
    """Package timestamps as int64 ns. ``raw``: (P, 8) uint8, ``timestamp_type``: (P,).

    Types 0 (none), 1 (PTP) and 4 (PPS) hold a u64 of ns; type 3 (PPS + GPS) holds UTC
    year since 2000, month, day, hour and a u32 of microseconds in the hour, turned into ns
    since the Unix epoch.
    """
    raw = np.ascontiguousarray(raw, dtype=np.uint8).reshape(-1, 8)
    tt = np.asarray(timestamp_type).reshape(-1)
    bad = ~np.isin(tt, (0, 1, 3, 4))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"unknown timestamp type {int(tt[i])} (package {i})")
    u = raw.view("<u8").reshape(-1)
    utc = tt == 3
    # A u64 of 2**63 or more would wrap negative as int64: refused, not wrapped.
    big = ~utc & (u > np.uint64(np.iinfo(np.int64).max))
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise ValueError(f"package timestamp {int(u[i])} ns does not fit in int64 ns (package {i})")
    ns = u.astype(np.int64)
    if utc.any():
        r = raw[utc]
        year = r[:, 0].astype(np.int64) + 2000
        month, day, hour = r[:, 1].astype(np.int64), r[:, 2].astype(np.int64), r[:, 3].astype(np.int64)
        us = np.ascontiguousarray(r[:, 4:8]).view("<u4").reshape(-1).astype(np.int64)
        ok = (month >= 1) & (month <= 12) & (day >= 1) & (day <= 31) & (hour <= 23) & (us < 3_600_000_000)
        if not ok.all():
            i = int(np.flatnonzero(utc)[np.flatnonzero(~ok)[0]])
            raise ValueError(f"invalid UTC timestamp {r[np.flatnonzero(~ok)[0]].tolist()} (package {i})")
        months = ((year - 1970) * 12 + month - 1).astype("datetime64[M]")
        days = months.astype("datetime64[D]").astype(np.int64) + day - 1
        ns[utc] = days * 86_400_000_000_000 + hour * 3_600_000_000_000 + us * 1000
    return ns


def _spherical(depth_m, theta, phi):
    th = np.radians(theta.astype(np.float64) * 0.01)
    ph = np.radians(phi.astype(np.float64) * 0.01)
    st = np.sin(th)
    return np.stack([depth_m * st * np.cos(ph), depth_m * st * np.sin(ph), depth_m * np.cos(th)], axis=-1)


def decode_records(records, data_type: int, generation: int = 1) -> dict:
    """Decode point records of one data type.

    ``records``: structured array of shape (..., R) (R records a package, any leading
    shape). Returns arrays with one row a return, flattened in record order (returns of a
    record adjacent): ``points`` (M, 3) float64 m, ``reflectivity``, ``tag`` (0 where the type
    has none), ``return_index`` (uint8) and ``record`` (position of the record in its package,
    for the time rule). IMU records (type 6) are refused here: see ``decode_imu``.
    """
    data_type = int(data_type)
    if data_type == IMU_DATA_TYPE:
        raise ValueError("data type 6 holds IMU samples, not points")
    dt, _ = record_layout(data_type, generation)
    if records.dtype != dt:
        raise ValueError(f"records have dtype {records.dtype}, expected the layout of data type {data_type}")
    k = RETURNS[data_type]
    scale = 0.001 if generation == 1 else 1.0
    suffixes = [""] if k == 1 else [str(i) for i in range(1, k + 1)]
    shape = records.shape
    if not shape:
        raise ValueError("records must be an array of at least one dimension")
    if k == 1 and data_type not in SPHERICAL:
        # One return a record: the columns written into place, no stacking copies.
        points = np.empty(shape + (3,), np.float64)
        for j, a in enumerate("xyz"):
            np.multiply(records[a], scale, out=points[..., j])
        return {
            "points": points.reshape(-1, 3),
            "reflectivity": records["reflectivity"].reshape(-1).astype(np.uint8),
            "tag": (records["tag"].reshape(-1).astype(np.uint8) if "tag" in dt.names
                    else np.zeros(records.size, np.uint8)),
            "return_index": np.zeros(records.size, np.uint8),
            "record": np.broadcast_to(np.arange(shape[-1], dtype=np.int64), shape).reshape(-1).copy(),
        }
    pts, refl, tag = [], [], []
    for s in suffixes:
        if data_type in SPHERICAL:
            pts.append(_spherical(records["depth" + s].astype(np.float64) * scale, records["theta"], records["phi"]))
        else:
            pts.append(np.stack([records[a + s].astype(np.float64) * scale for a in "xyz"], axis=-1))
        refl.append(records["reflectivity" + s])
        tag.append(records["tag" + s] if ("tag" + s) in dt.names else np.zeros(records.shape, np.uint8))
    # Stack returns on a new axis after the record axis, then flatten: returns stay adjacent.
    return {
        "points": np.stack(pts, axis=-2).reshape(-1, 3),
        "reflectivity": np.stack(refl, axis=-1).reshape(-1).astype(np.uint8),
        "tag": np.stack(tag, axis=-1).reshape(-1).astype(np.uint8),
        "return_index": np.broadcast_to(np.arange(k, dtype=np.uint8), shape + (k,)).reshape(-1).copy(),
        "record": np.broadcast_to(np.arange(shape[-1], dtype=np.int64)[:, None], shape + (k,)).reshape(-1).copy(),
    }


def point_times_ns(package_ns, records_per_package: int, returns: int, interval_ns) -> np.ndarray:
    """Per-point ns for packages of one type: record i at ``package + i * interval``.

    ``package_ns``: (P,) int64; ``interval_ns``: scalar or (P,) (by each package's device).
    Returns (P * records * returns,) in the order of ``decode_records``.
    """
    package_ns = np.asarray(package_ns, dtype=np.int64).reshape(-1, 1, 1)
    step = np.asarray(interval_ns, dtype=np.int64).reshape(-1, 1, 1)
    if package_ns.size and step.size:
        # Checked before adding: the last record's time must still be an int64.
        if int(step.min()) < 0:
            raise ValueError(f"point interval {int(step.min())} ns is negative")
        last = int(package_ns.max()) + (records_per_package - 1) * int(step.max())
        if last > np.iinfo(np.int64).max:
            raise ValueError(f"package timestamp {int(package_ns.max())} ns plus {records_per_package - 1} point "
                             f"intervals of {int(step.max())} ns passes 2**63 ns (int64); a damaged timestamp?")
    i = np.arange(records_per_package, dtype=np.int64).reshape(1, -1, 1)
    t = package_ns + i * step
    return np.broadcast_to(t, (package_ns.shape[0], records_per_package, returns)).reshape(-1)


def decode_imu(records, package_ns) -> np.ndarray:
    """IMU samples (type 6) with their package time: structured (P,) with a 'time_ns' field."""
    records = np.asarray(records).reshape(-1)
    out = np.empty(records.shape[0], dtype=[("time_ns", "<i8")] + [(n, "<f4") for n in records.dtype.names])
    out["time_ns"] = np.asarray(package_ns, dtype=np.int64).reshape(-1)
    for n in records.dtype.names:
        out[n] = records[n]
    return out


def decode_packets(packets, interval_ns):
    """Runs of same-type point packets (``livox_sdk.DataPacket``, IMU ones skipped) decoded at once:
    yields ((first, end) positions of the run, points (P * n, 3) in sensor axes, each point's ns,
    each packet's ns (P,), points a packet). ``interval_ns``: ns between points, or a callable
    data type -> ns."""
    i = 0
    while i < len(packets):
        dt = packets[i].data_type
        j = i
        while j < len(packets) and packets[j].data_type == dt:
            j += 1
        if dt != IMU_DATA_TYPE:
            rdt, n = record_layout(dt)
            recs = np.frombuffer(b"".join(p.raw[DATA_HEADER.size:] for p in packets[i:j]), dtype=rdt).reshape(j - i, n)
            ts = np.array([p.timestamp_ns for p in packets[i:j]], dtype=np.int64)
            step = interval_ns(dt) if callable(interval_ns) else interval_ns
            yield (i, j), decode_records(recs, dt)["points"], point_times_ns(ts, n, RETURNS[dt], step), ts, n * RETURNS[dt]
        i = j
