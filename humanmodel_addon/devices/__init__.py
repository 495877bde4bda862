"""Live frame sources (Kinect v1/v2, Azure Kinect, simulated, replay); all optional imports.

Importing this package never imports a device library: ``freenect``,
``pylibfreenect2``, ``pyk4a`` and ``usb`` are imported when a device is opened
or discovered. :func:`discover` lists every source with whether it can be used
now and, if not, why and how to fix it — for the panel; it never raises.

Modules
-------
``base``          FrameSource, Capabilities, DeviceUnavailable (Frame is ``core.capture_session.Frame``)
``kinect_v1``     color + depth through libfreenect's ``freenect`` sync API
``kinect_v1_usb`` motor, LED, accelerometer through pyusb (VID 045E, PID 02B0)
``kinect_v2``     pylibfreenect2
``azure``         pyk4a
``simulated``     the simulator's participant, scripted (walk in, arms up and down, settle)
``replay``        capture folders, TUM RGB-D, fakenect recordings
``recorder``      captures to capture folders
"""
from __future__ import annotations

import dataclasses
import importlib.util

from .base import Capabilities, DeviceUnavailable, Frame, FrameSource

__all__ = ["Capabilities", "DeviceInfo", "DeviceUnavailable", "Frame", "FrameSource", "SOURCES", "discover",
           "open_source"]

#: Source key -> label, in the order the panel lists them.
SOURCES = {
    "kinect_v1": "Kinect v1 (libfreenect)",
    "kinect_v1_motor": "Kinect v1 motor, LED and accelerometer (pyusb)",
    "kinect_v2": "Kinect v2 (libfreenect2)",
    "azure": "Azure Kinect (pyk4a)",
    "simulated": "Simulated participant",
    "replay": "Replay a recording",
}


@dataclasses.dataclass(frozen=True)
class DeviceInfo:
    """One line of :func:`discover`.

    Attributes
    ----------
    key : str
        A :data:`SOURCES` key.
    label : str
    available : bool
        Usable now.
    reason : str
        Why not (or a note when available), for the panel.
    install : str
        The fix alone, empty when none applies.
    """

    key: str
    label: str
    available: bool
    reason: str = ""
    install: str = ""


def _has_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _kinect_v1(usb_backend) -> DeviceInfo:
    from . import kinect_v1, kinect_v1_usb

    label = SOURCES["kinect_v1"]
    if not _has_module("freenect"):
        return DeviceInfo("kinect_v1", label, False,
                          "libfreenect's Python wrapper `freenect` is not installed: " + kinect_v1.INSTALL_FREENECT,
                          "sudo apt install libfreenect-dev && pip install freenect")
    products = [p for p, _, _ in kinect_v1_usb.list_kinect_usb(backend=usb_backend)]
    if kinect_v1_usb.CAMERA_PRODUCT_ID in products or kinect_v1_usb.K4W_CAMERA_PRODUCT_ID in products:
        return DeviceInfo("kinect_v1", label, True, "camera found on USB")
    if products or _usb_can_search(usb_backend):
        return DeviceInfo("kinect_v1", label, False, "no Kinect v1 camera (VID 045E, PID 02AE/02BF) on USB: plug in "
                          "the Kinect and its own power supply")
    return DeviceInfo("kinect_v1", label, True, "freenect installed; the camera is looked for when opened")


def _usb_can_search(backend) -> bool:
    try:
        import usb.core

        usb.core.find(idVendor=0xFFFF, idProduct=0xFFFF, backend=backend)
        return True
    except Exception:
        return False


def _kinect_motor(usb_backend) -> DeviceInfo:
    from . import kinect_v1_usb

    label = SOURCES["kinect_v1_motor"]
    try:
        motor = kinect_v1_usb.find_motor(backend=usb_backend)
    except DeviceUnavailable as err:
        return DeviceInfo("kinect_v1_motor", label, False, str(err), err.install)
    motor.close()
    return DeviceInfo("kinect_v1_motor", label, True, "motor device found")


def _kinect_v2() -> DeviceInfo:
    from . import kinect_v2

    label = SOURCES["kinect_v2"]
    if not _has_module("pylibfreenect2"):
        return DeviceInfo("kinect_v2", label, False,
                          "`pylibfreenect2` is not installed: " + kinect_v2.INSTALL_PYLIBFREENECT2,
                          "pip install pylibfreenect2")
    lib = kinect_v2.import_pylibfreenect2()
    count = lib.Freenect2().enumerateDevices()
    if count == 0:
        return DeviceInfo("kinect_v2", label, False, "no Kinect v2 found by libfreenect2 (USB 3 port, power adapter)")
    return DeviceInfo("kinect_v2", label, True, f"{count} device(s) found")


def _azure() -> DeviceInfo:
    from . import azure

    label = SOURCES["azure"]
    if not _has_module("pyk4a"):
        return DeviceInfo("azure", label, False, "`pyk4a` is not installed: " + azure.INSTALL_PYK4A,
                          "pip install pyk4a")
    lib = azure.import_pyk4a()
    count = lib.connected_device_count()
    if count == 0:
        return DeviceInfo("azure", label, False, "no Azure Kinect connected")
    return DeviceInfo("azure", label, True, f"{count} device(s) found")


def _simulated() -> DeviceInfo:
    from ..core.template import SHIPPED_TEMPLATE

    label = SOURCES["simulated"]
    if not SHIPPED_TEMPLATE.is_file():
        return DeviceInfo("simulated", label, False, f"the template {SHIPPED_TEMPLATE} is missing; rebuild it with "
                          "scripts/ (see README)")
    return DeviceInfo("simulated", label, True, "a scripted synthetic participant")


def discover(*, usb_backend=None) -> list:
    """Every frame source, with whether it is usable now and why not; never raises.

    Parameters
    ----------
    usb_backend : usb.backend.IBackend, optional
        pyusb backend for the USB checks (tests pass a fake).

    Returns
    -------
    list of DeviceInfo
        In :data:`SOURCES` order.
    """
    checks = {"kinect_v1": lambda: _kinect_v1(usb_backend), "kinect_v1_motor": lambda: _kinect_motor(usb_backend),
              "kinect_v2": _kinect_v2, "azure": _azure, "simulated": _simulated,
              "replay": lambda: DeviceInfo("replay", SOURCES["replay"], True,
                                           "choose a capture folder, a TUM RGB-D sequence or a fakenect recording")}
    out = []
    for key, check in checks.items():
        try:
            out.append(check())
        except Exception as err:  # discovery must never take the panel down
            out.append(DeviceInfo(key, SOURCES[key], False, f"check failed: {type(err).__name__}: {err}"))
    return out


def open_source(key: str, **options) -> FrameSource:
    """Create and open the frame source ``key`` (a :data:`SOURCES` key except the motor).

    Raises
    ------
    DeviceUnavailable
        What is missing and how to fix it.
    """
    if key == "kinect_v1":
        from .kinect_v1 import KinectV1 as cls
    elif key == "kinect_v2":
        from .kinect_v2 import KinectV2 as cls
    elif key == "azure":
        from .azure import AzureKinect as cls
    elif key == "simulated":
        from .simulated import SimulatedDevice as cls
    elif key == "replay":
        from .replay import ReplayDevice as cls
    else:
        raise DeviceUnavailable(f"unknown frame source {key!r}; expected one of "
                                f"{[k for k in SOURCES if k != 'kinect_v1_motor']}", missing="device")
    return cls(**options).open()
