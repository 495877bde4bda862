"""Azure Kinect through ``pyk4a``, when installed.

Flow (technical notes §5.3): ``PyK4A(Config(color_resolution=RES_720P,
depth_mode=NFOV_UNBINNED, synchronized_images_only=True))``, ``start()``, then
``get_capture()`` giving ``color`` (BGRA) and ``transformed_depth`` (uint16
millimetres mapped into the color camera), ``stop()``. Depth is therefore
registered to color, with the color camera's intrinsics from
``calibration.get_camera_matrix(CalibrationType.COLOR)``. pyk4a has no body
tracking (pyk4a issue #209), so frames carry no skeleton. Written from the
documented flow; not run on a device here.
"""
from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np

from ..core.capture import Calibration, Intrinsics
from ..core.capture_session import Frame
from .base import Capabilities, DeviceUnavailable, LibraryFrameSource, import_device_library

INSTALL_PYK4A = ("install the Azure Kinect Sensor SDK (libk4a; learn.microsoft.com/azure/kinect-dk/sensor-sdk-download), "
                 "then `pip install pyk4a` into Blender's Python")


def import_pyk4a(module=None):
    """The ``pyk4a`` module (or ``module`` when given); raises DeviceUnavailable when missing."""
    return import_device_library("pyk4a", module=module, needed_by="Azure Kinect", how=INSTALL_PYK4A,
                                 install="pip install pyk4a")


class AzureKinect(LibraryFrameSource):
    """Azure Kinect color + depth (registered to color) through pyk4a.

    Parameters
    ----------
    module : module, optional
        A ``pyk4a``-like module (tests pass a fake).
    clock : callable
        Host clock stamping the frames.
    """

    name = "azure-kinect"

    def __init__(self, *, module=None, clock: Callable[[], float] = time.monotonic):
        super().__init__(module=module, clock=clock)
        self._k4a = None

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(color=True, depth=True, registered_depth=True)

    def _open(self) -> None:
        lib = import_pyk4a(self._module_override)
        count = getattr(lib, "connected_device_count", lambda: 1)()
        if count == 0:
            raise DeviceUnavailable("no Azure Kinect found: connect it (USB-C data port and power); on Linux install "
                                    "the SDK's udev rule (99-k4a.rules)", missing="device")
        config = lib.Config(color_resolution=lib.ColorResolution.RES_720P, depth_mode=lib.DepthMode.NFOV_UNBINNED,
                            synchronized_images_only=True)
        k4a = lib.PyK4A(config)
        try:
            k4a.start()
        except Exception as err:
            raise DeviceUnavailable(f"the Azure Kinect did not start ({err}): check that no other program uses it",
                                    missing="device") from None
        m = np.asarray(k4a.calibration.get_camera_matrix(lib.CalibrationType.COLOR), np.float64)
        self._calibration = Calibration.registered(Intrinsics(fx=m[0, 0], fy=m[1, 1], cx=m[0, 2], cy=m[1, 2],
                                                              width=1280, height=720))
        self._k4a = k4a

    def _read(self) -> Optional[Frame]:
        cap = self._k4a.get_capture()
        t = self._clock()
        if cap.color is None or cap.transformed_depth is None:
            return Frame(timestamps={}, calibration=self._calibration)
        bgra = np.asarray(cap.color)
        rgb = np.ascontiguousarray(bgra[..., 2::-1])
        depth = np.asarray(cap.transformed_depth, dtype=np.uint16)
        return Frame(color=rgb, depth=depth, timestamps={"color": t, "depth": t}, calibration=self._calibration)

    def _close(self) -> None:
        if self._k4a is not None:
            try:
                self._k4a.stop()
            finally:
                self._k4a = None
