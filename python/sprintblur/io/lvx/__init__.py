"""Livox LVX files: v1.1 (and the older v0 layout) and LVX2.

``records`` holds the byte layouts and constants, ``reader`` the memory-mapped v1.1 / v0 reader
(``read_lvx``, ``iter_lvx``, ``index_lvx``, ``iter_lvx_packets``), ``writer`` the Tele-15 v1.1 writer
(``write_lvx``), ``stream_writer`` the v1.1 file written as packets arrive (``LvxStreamWriter``) and
``lvx2`` the LVX2 reader (``read_lvx2``, ``iter_lvx2``).
"""
from .lvx2 import iter_lvx2, read_lvx2
from .reader import LvxIndex, index_lvx, iter_lvx, iter_lvx_packets, read_lvx
from .records import (DEVICE_INFO, FRAME_HEADER, MAGIC, PACKAGE_HEADER, PRIVATE_HEADER, PUBLIC_HEADER, SIGNATURE,
                      TELE15_PACKAGE_BYTES, TELE15_RECORD, DeviceInfo)
from .stream_writer import LvxStreamWriter
from .writer import write_lvx

__all__ = ["DeviceInfo", "LvxIndex", "LvxStreamWriter", "read_lvx", "iter_lvx", "index_lvx", "iter_lvx_packets", "write_lvx", "read_lvx2", "iter_lvx2",
           "SIGNATURE", "MAGIC", "PUBLIC_HEADER", "PRIVATE_HEADER", "DEVICE_INFO", "FRAME_HEADER", "PACKAGE_HEADER",
           "TELE15_RECORD", "TELE15_PACKAGE_BYTES"]
