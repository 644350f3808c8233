"""Import Open3D, supplying the libusb it links against when the system lacks it.

The open3d wheels link ``libusb-1.0.so.0`` (for RealSense support terrainctl never uses);
minimal machines do not have it. ``libusb-package`` ships that library inside a wheel;
loading it first, globally, satisfies the dynamic linker without a system package.
"""

from __future__ import annotations

from functools import cache
from typing import Any


@cache
def open3d() -> Any:
    """The ``open3d`` module."""
    try:
        import open3d as o3d
    except ImportError as err:
        if "libusb" not in str(err):
            raise
        import ctypes

        import libusb_package

        ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)
        import open3d as o3d
    return o3d
