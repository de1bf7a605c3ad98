"""LZF, the byte-oriented compressor of PCD's binary_compressed data, in plain Python.

A stream is a sequence of runs, each starting with a control byte c:
c < 32: a literal run of c + 1 bytes follows; otherwise a back-reference of length
(c >> 5) + 2 (when c >> 5 == 7 the next byte adds to the length) at distance
((c & 31) << 8) + next byte + 1 before the current output position. Copies may overlap
their own output (a short pattern repeated). The C module ``lzf`` (python-lzf /
python-neo-lzf) is used instead when installed, for speed; both give the same bytes back.
"""
from __future__ import annotations

try:  # optional accelerator
    import lzf as _c_lzf
except ImportError:  # pragma: no cover - depends on the environment
    _c_lzf = None

MAX_LITERAL = 32
MAX_OFFSET = 8191
MAX_MATCH = 264


def decompress(data, out_len: int, *, use_c: bool = True) -> bytes:
    """Decompress ``data`` to exactly ``out_len`` bytes; ValueError if the stream is corrupt."""
    data = bytes(data)
    if out_len == 0:
        if data:
            raise ValueError("LZF data for an empty result")
        return b""
    if use_c and _c_lzf is not None:
        try:
            out = _c_lzf.decompress(data, out_len + 1)
        except Exception as e:  # the C module raises ValueError or SystemError on corrupt data
            raise ValueError(f"corrupt LZF data ({e})") from None
        if out is None or len(out) != out_len:
            raise ValueError(f"corrupt LZF data (gives {0 if out is None else len(out)} bytes, expected {out_len})")
        return out
    out = bytearray(out_len)
    ip = op = 0
    n = len(data)
    while ip < n:
        c = data[ip]
        ip += 1
        if c < 32:
            ln = c + 1
            if ip + ln > n or op + ln > out_len:
                raise ValueError(f"corrupt LZF data (literal run past the end at input byte {ip - 1})")
            out[op:op + ln] = data[ip:ip + ln]
            ip += ln
            op += ln
            continue
        ln = c >> 5
        if ln == 7:
            if ip >= n:
                raise ValueError("corrupt LZF data (cut inside a back-reference)")
            ln += data[ip]
            ip += 1
        ln += 2
        if ip >= n:
            raise ValueError("corrupt LZF data (cut inside a back-reference)")
        ref = op - ((c & 31) << 8) - data[ip] - 1
        ip += 1
        if ref < 0 or op + ln > out_len:
            raise ValueError(f"corrupt LZF data (back-reference outside the output at input byte {ip - 2})")
        dist = op - ref
        if dist >= ln:
            out[op:op + ln] = out[ref:ref + ln]
        else:  # overlapping copy: the last `dist` bytes repeat
            pattern = bytes(out[ref:op])
            out[op:op + ln] = (pattern * (ln // dist + 1))[:ln]
        op += ln
    if op != out_len:
        raise ValueError(f"corrupt LZF data (gives {op} bytes, expected {out_len})")
    return bytes(out)


def _literals(out, data, start, end):
    while start < end:
        k = min(MAX_LITERAL, end - start)
        out.append(k - 1)
        out += data[start:start + k]
        start += k


def compress(data, *, use_c: bool = True) -> bytes:
    """Compress ``data`` (greedy matching over a hash of 3-byte sequences)."""
    data = bytes(data)
    n = len(data)
    if use_c and _c_lzf is not None and n:
        out = _c_lzf.compress(data, n + n // 16 + 64)
        if out is not None:
            return out
    out = bytearray()
    table = {}
    ip = lit = 0
    while ip + 2 < n:
        key = data[ip:ip + 3]
        ref = table.get(key)
        table[key] = ip
        if ref is not None and ip - ref - 1 <= MAX_OFFSET:
            maxl = min(MAX_MATCH, n - ip)
            ln = 3
            while ln + 8 <= maxl and data[ref + ln:ref + ln + 8] == data[ip + ln:ip + ln + 8]:
                ln += 8
            while ln < maxl and data[ref + ln] == data[ip + ln]:
                ln += 1
            _literals(out, data, lit, ip)
            off = ip - ref - 1
            code = ln - 2
            if code < 7:
                out.append((code << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(code - 7)
            out.append(off & 0xFF)
            ip += ln
            lit = ip
        else:
            ip += 1
    _literals(out, data, lit, n)
    return bytes(out)
