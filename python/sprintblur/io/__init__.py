"""File formats: Livox LVX v1.1 (reader and Tele-15 writer)."""
from .lvx import DeviceInfo, LvxFile, read_lvx, write_lvx

__all__ = ["DeviceInfo", "LvxFile", "read_lvx", "write_lvx"]
