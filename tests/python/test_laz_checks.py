"""What a LAZ file's header, LAZ description and chunk table can hold, checked before any decoder
allocates by them (io/las.py): real files written by laspy, then one field changed."""
from __future__ import annotations

import struct

import numpy as np
import pytest

from sprintblur.io.read import iter_chunks, read


def _laz(tmp_path, fmt, version, n=30, name="a.laz"):
    import laspy

    rng = np.random.default_rng(fmt)
    las = laspy.create(point_format=fmt, file_version=version)
    las.x, las.y, las.z = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    las.gps_time = np.linspace(0, 1, n)
    p = tmp_path / name
    las.write(str(p), laz_backend=laspy.LazBackend.Lazrs)
    return p


def _laszip_vlr(data: bytes) -> int:
    """Byte offset of the laszip VLR's payload."""
    header_size, _, n_vlrs = struct.unpack_from("<HII", data, 94)
    pos = header_size
    for _ in range(n_vlrs):
        user, record_id, length = data[pos + 2:pos + 18].split(b"\0", 1)[0], *struct.unpack_from("<HH", data, pos + 18)
        if user == b"laszip encoded" and record_id == 22204:
            return pos + 54
        pos += 54 + length
    raise AssertionError("no laszip VLR")


def _patched(path, offset, fmt, value):
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    out = path.with_name("patched-" + path.name)
    out.write_bytes(bytes(data))
    return str(out)


def _refused_every_way(path, match):
    with pytest.raises(ValueError, match=match) as e:
        read(path)
    assert path in str(e.value)
    for n in (1, 1000, 50_000):
        with pytest.raises(ValueError, match=match):
            list(iter_chunks(path, format="las", chunk_points=n))


@pytest.mark.parametrize("fmt, version", [(1, "1.2"), (3, "1.2"), (6, "1.4"), (7, "1.4"), (8, "1.4")])
def test_the_files_as_written_read_back(tmp_path, fmt, version):
    p = _laz(tmp_path, fmt, version)
    rec = read(str(p))
    assert len(rec.points) == 30 and rec.metadata["point_format"] == fmt
    assert sum(len(c.points) for c in iter_chunks(str(p), chunk_points=7)) == 30


@pytest.mark.parametrize("fmt, version, item, size", [(1, "1.2", 0, 20), (1, "1.2", 1, 8), (7, "1.4", 0, 30)])
def test_an_item_size_unlike_its_type_is_refused(tmp_path, fmt, version, item, size):
    p = _laz(tmp_path, fmt, version)
    vlr = _laszip_vlr(p.read_bytes())
    bad = _patched(p, vlr + 34 + 6 * item + 2, "<H", 63_251)
    _refused_every_way(bad, rf"LAZ item {item} \(type \d+\) announces 63251 bytes a point; that item has {size}")


def test_items_that_do_not_make_up_the_point_record_are_refused(tmp_path):
    p = _laz(tmp_path, 1, "1.2")
    record = struct.unpack_from("<H", p.read_bytes(), 105)[0]
    bad = _patched(p, 105, "<H", record + 4)
    with pytest.raises(ValueError, match=rf"the LAZ items hold {record} bytes a point, the header's point "
                                         rf"records {record + 4}"):
        read(bad)


def test_an_unknown_item_type_is_refused(tmp_path):
    p = _laz(tmp_path, 1, "1.2")
    bad = _patched(p, _laszip_vlr(p.read_bytes()) + 34, "<H", 77)
    _refused_every_way(bad, "LAZ item 0 has an unknown type 77")


def test_more_points_than_fixed_size_chunks_hold_are_refused(tmp_path):
    p = _laz(tmp_path, 1, "1.2")            # one chunk of at most 50,000 points
    bad = _patched(p, 107, "<I", 50_001)
    _refused_every_way(bad, "LAZ header announces 50,001 points; its 1 chunks of 50,000 points hold at most 50,000")


def test_more_points_than_the_layered_chunks_announce_are_refused(tmp_path):
    p = _laz(tmp_path, 7, "1.4")
    bad = _patched(p, 247, "<Q", 31)        # LAS 1.4's 64-bit count: one more than the chunk holds
    _refused_every_way(bad, "LAZ header announces 31 points; its 1 chunks hold 30")
