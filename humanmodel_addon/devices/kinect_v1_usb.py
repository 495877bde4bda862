"""Kinect v1 motor, LED and accelerometer over USB with pyusb (technical notes §5.3).

The Xbox 360 Kinect (model 1414) shows three USB devices, all vendor 0x045E:
the camera (0x02AE), the audio device (0x02AD) and the *motor* device (0x02B0),
which drives the tilt motor, the LED and the accelerometer through vendor
control transfers on endpoint 0:

=========  =============  ========  ==========================  =======  ==================
command    bmRequestType  bRequest  wValue                      wIndex   data
=========  =============  ========  ==========================  =======  ==================
tilt       0x40 (out)     0x31      int16 half-degrees          0        none
LED        0x40 (out)     0x06      LED code (:class:`Led`)     0        none
state      0xC0 (in)      0x32      0                           0        10 bytes read
=========  =============  ========  ==========================  =======  ==================

The state reply: bytes 2-7 are the accelerometer x, y, z as big-endian int16
(819 counts per g), byte 8 the tilt angle as an int8 in half-degrees (the
firmware's own reading of the accelerometer), byte 9 the motor status
(0 stopped, 1 at the limit, 4 moving).

The protocol clamps the tilt to ±31°; the product is specified for ±27°
(dissertation §3.2.2), which :meth:`KinectMotor.set_tilt` enforces.
The Kinect 1473 and Kinect for Windows have no motor device (their motor goes
through the audio interface after a firmware upload, not supported here).

pyusb's ``usb.core.find(backend=...)`` accepts any ``usb.backend.IBackend``;
the tests pass a fake backend that records each control transfer, so the bytes
above are checked through pyusb's own ``Device.ctrl_transfer``.
"""
from __future__ import annotations

import dataclasses
import enum
import errno as errno_codes
import math
import struct
import sys
from typing import Optional

import numpy as np

from .base import DeviceUnavailable

VENDOR_ID = 0x045E
MOTOR_PRODUCT_ID = 0x02B0
CAMERA_PRODUCT_ID = 0x02AE
AUDIO_PRODUCT_ID = 0x02AD
#: Kinect for Windows camera (no motor device).
K4W_CAMERA_PRODUCT_ID = 0x02BF

#: Tilt allowed by the product (dissertation §3.2.2: "up or down up to 27°").
TILT_LIMIT_DEG = 27.0
#: Tilt the motor protocol itself clamps to (libfreenect's limit).
PROTOCOL_TILT_LIMIT_DEG = 31.0

#: Accelerometer counts per g (Kionix KXSD9) and standard gravity (m/s²).
COUNTS_PER_G = 819.0
GRAVITY = 9.80665

REQUEST_OUT = 0x40  # vendor, device recipient, host to device
REQUEST_IN = 0xC0  # vendor, device recipient, device to host
SET_TILT = 0x31
SET_LED = 0x06
GET_STATE = 0x32
STATE_LENGTH = 10
#: Control transfer timeout, milliseconds.
TIMEOUT_MS = 1000

#: Motor status byte meanings.
TILT_STATUS = {0: "stopped", 1: "limit", 4: "moving"}

#: A udev rule giving every user access to the Kinect's motor device (Linux).
UDEV_RULE = 'SUBSYSTEM=="usb", ATTR{idVendor}=="045e", ATTR{idProduct}=="02b0", MODE="0666"'
UDEV_RULE_FILE = "/etc/udev/rules.d/51-kinect.rules"


class Led(enum.IntEnum):
    """LED codes of the motor device's SET_LED request."""

    OFF = 0
    GREEN = 1
    RED = 2
    YELLOW = 3
    BLINK_GREEN = 4
    BLINK_RED_YELLOW = 6


#: The LED mirrors the capture session (§6.1's template colours): yellow while
#: adjusting, red while holding, green once captured.
LED_FOR_STATE = {"adjusting": Led.YELLOW, "holding": Led.RED, "captured": Led.GREEN}


@dataclasses.dataclass(frozen=True)
class MotorState:
    """One reading of the motor device.

    Attributes
    ----------
    accel_counts : (3,) int
        Raw accelerometer x, y, z.
    accel : (3,) float64
        The same in m/s² (819 counts per g).
    tilt_deg : float
        The firmware's tilt angle, degrees (byte 8 / 2).
    status : int
        Motor status code; ``status_name`` says it in words.
    """

    accel_counts: tuple
    accel: np.ndarray
    tilt_deg: float
    status: int

    @property
    def status_name(self) -> str:
        return TILT_STATUS.get(self.status, f"unknown ({self.status})")


def tilt_request(degrees: float) -> tuple:
    """The control transfer that tilts the sensor, ``(bmRequestType, bRequest, wValue, wIndex, data)``.

    ``degrees`` is clamped to ±:data:`TILT_LIMIT_DEG`; ``wValue`` is the
    int16 number of half-degrees as an unsigned 16-bit field (two's complement).
    """
    deg = float(degrees)
    if not math.isfinite(deg):
        raise DeviceUnavailable(f"tilt must be a finite number of degrees, got {degrees!r}", missing="value")
    deg = min(max(deg, -TILT_LIMIT_DEG), TILT_LIMIT_DEG)
    half = int(round(deg * 2))
    return REQUEST_OUT, SET_TILT, half & 0xFFFF, 0, None


def led_request(state) -> tuple:
    """The control transfer that sets the LED; ``state`` is a :class:`Led` (or its name or code)."""
    if isinstance(state, str):
        try:
            state = Led[state.upper()]
        except KeyError:
            raise DeviceUnavailable(f"unknown LED state {state!r}; expected one of {[s.name for s in Led]}",
                                    missing="value") from None
    try:
        state = Led(int(state))
    except ValueError:
        raise DeviceUnavailable(f"unknown LED code {state!r}; expected one of {[int(s) for s in Led]}",
                                missing="value") from None
    return REQUEST_OUT, SET_LED, int(state), 0, None


def state_request() -> tuple:
    """The control transfer that reads the state: 10 bytes in."""
    return REQUEST_IN, GET_STATE, 0, 0, STATE_LENGTH


def decode_state(data) -> MotorState:
    """Decode the 10-byte state reply (see the module docstring)."""
    raw = bytes(data)
    if len(raw) < STATE_LENGTH:
        raise DeviceUnavailable(f"Kinect motor state: got {len(raw)} bytes, expected {STATE_LENGTH}",
                                missing="device")
    ax, ay, az = struct.unpack(">hhh", raw[2:8])
    (tilt_half,) = struct.unpack("b", raw[8:9])
    counts = (ax, ay, az)
    return MotorState(accel_counts=counts, accel=np.array(counts, np.float64) / COUNTS_PER_G * GRAVITY,
                      tilt_deg=tilt_half / 2.0, status=raw[9])


def tilt_from_accel(accel) -> float:
    """Upward tilt (elevation) of the sensor from its accelerometer, degrees.

    Assumes the Kinect SDK's accelerometer axes (y up, z along the view
    direction; a level sensor reads gravity as (0, -g, 0)), under which a
    sensor pointing θ above the horizon reads ``(0, -g cos θ, -g sin θ)``.
    [assumption: the raw libfreenect axes were not checked on hardware; the
    firmware's own angle, ``MotorState.tilt_deg``, needs no assumption.]
    The capture session's ``pitch_deg`` (looking down positive) is minus this.
    """
    a = np.asarray(accel, np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or math.hypot(a[1], a[2]) == 0:
        raise DeviceUnavailable(f"accelerometer reading must be 3 finite numbers not all zero, got {a.tolist()}",
                                missing="value")
    return math.degrees(math.atan2(-a[2], -a[1]))


# --------------------------------------------------------------------------------------------------
# errors in words


def _import_usb():
    try:
        import usb.core  # noqa: F401  (pyusb is bundled with the extension)
    except ImportError as err:
        raise DeviceUnavailable(
            f"pyusb is not importable ({err}): the Kinect motor, LED and device discovery need it; "
            "reinstall the HumanModel extension, or run `pip install pyusb` into Blender's Python",
            missing="library", install="pip install pyusb") from None
    return sys.modules["usb.core"]


def permission_message(what: str = "the Kinect motor (VID 045E, PID 02B0)", platform: Optional[str] = None) -> str:
    """How to fix an access-denied error on this platform."""
    platform = sys.platform if platform is None else platform
    if platform.startswith("win"):
        return (f"access to {what} was denied: Windows needs a libusb-compatible driver for it. Install the "
                "libusbK (or WinUSB) driver for 'Xbox NUI Motor' with Zadig (https://zadig.akeo.ie), then "
                "unplug and replug the Kinect")
    if platform == "darwin":
        return f"access to {what} was denied: close other programs using the Kinect, then unplug and replug it"
    return (f"access to {what} was denied (USB permissions). Add the udev rule\n    {UDEV_RULE}\n"
            f"to {UDEV_RULE_FILE} (e.g. `echo '{UDEV_RULE}' | sudo tee {UDEV_RULE_FILE}`), run "
            "`sudo udevadm control --reload-rules && sudo udevadm trigger`, then unplug and replug the Kinect")


def no_backend_message() -> str:
    return ("no Kinect motor found (VID 045E, PID 02B0): pyusb found no libusb library to search the USB bus "
            "with. Install libusb-1.0 (Debian/Ubuntu: `sudo apt install libusb-1.0-0`; macOS: `brew install "
            "libusb`; Windows: a libusb-1.0.dll next to Blender, or install the driver with Zadig)")


def _usb_failure(err, action: str) -> DeviceUnavailable:
    code = getattr(err, "errno", None)
    if code == errno_codes.EACCES:
        return DeviceUnavailable(permission_message(), missing="permission",
                                 install=UDEV_RULE if not sys.platform.startswith("win") else "Zadig: libusbK")
    if code == errno_codes.ENODEV:
        return DeviceUnavailable(f"the Kinect motor disappeared while trying to {action}: it was unplugged or "
                                 "lost power; reconnect it", missing="device")
    if code in (errno_codes.ENOSYS, getattr(errno_codes, "ENOTSUP", -1)) and sys.platform.startswith("win"):
        return DeviceUnavailable(permission_message(platform="win32"), missing="permission",
                                 install="Zadig: libusbK")
    return DeviceUnavailable(f"USB error while trying to {action} on the Kinect motor: {err}", missing="device")


# --------------------------------------------------------------------------------------------------
# the device


class KinectMotor:
    """The Kinect v1 motor device: tilt, LED and accelerometer.

    Parameters
    ----------
    device : usb.core.Device
        As found by :func:`find_motor` (or any object with pyusb's ``ctrl_transfer``).
    """

    def __init__(self, device):
        self.device = device

    def _transfer(self, request: tuple, action: str):
        bm, b, value, index, data = request
        try:
            return self.device.ctrl_transfer(bm, b, value, index, data, TIMEOUT_MS)
        except OSError as err:  # usb.core.USBError is an OSError
            raise _usb_failure(err, action) from None
        except NotImplementedError:  # pyusb on Windows without a libusb driver for the device
            raise DeviceUnavailable(permission_message(platform="win32"), missing="permission",
                                    install="Zadig: libusbK") from None

    def set_tilt(self, degrees: float) -> float:
        """Tilt the sensor to ``degrees`` above the horizon (clamped to ±27°); returns the angle sent."""
        request = tilt_request(degrees)
        self._transfer(request, "tilt the sensor")
        value = request[2]
        return (value - 0x10000 if value & 0x8000 else value) / 2.0

    def set_led(self, state) -> Led:
        """Set the LED (:class:`Led`, its name or code); returns the code sent."""
        request = led_request(state)
        self._transfer(request, "set the LED")
        return Led(request[2])

    def show_session_state(self, state) -> Led:
        """Mirror a capture-session state (``"adjusting"``, ``"holding"``, ``"captured"``) on the LED."""
        key = getattr(state, "value", state)
        if key not in LED_FOR_STATE:
            raise DeviceUnavailable(f"unknown capture state {state!r}; expected one of {sorted(LED_FOR_STATE)}",
                                    missing="value")
        return self.set_led(LED_FOR_STATE[key])

    def read_state(self) -> MotorState:
        """Read the accelerometer, tilt angle and motor status."""
        return decode_state(self._transfer(state_request(), "read the accelerometer"))

    def close(self) -> None:
        """Release the device (pyusb frees it on garbage collection too)."""
        dispose = sys.modules.get("usb.util")
        if dispose is not None and hasattr(self.device, "_ctx"):
            try:
                dispose.dispose_resources(self.device)
            except Exception:  # closing never fails the caller
                pass


def find_motor(backend=None) -> KinectMotor:
    """The first Kinect v1 motor device on the USB bus.

    Parameters
    ----------
    backend : usb.backend.IBackend, optional
        pyusb backend (default: pyusb's automatic libusb1/libusb0/openusb choice).

    Raises
    ------
    DeviceUnavailable
        pyusb or libusb missing, no motor device, or no permission to open it,
        each with what to do.
    """
    usb_core = _import_usb()
    try:
        device = usb_core.find(idVendor=VENDOR_ID, idProduct=MOTOR_PRODUCT_ID, backend=backend)
    except usb_core.NoBackendError:
        raise DeviceUnavailable(no_backend_message(), missing="backend",
                                install="sudo apt install libusb-1.0-0") from None
    except usb_core.USBError as err:
        raise _usb_failure(err, "list USB devices") from None
    if device is None:
        others = []
        try:
            for pid, label in ((CAMERA_PRODUCT_ID, "a Kinect v1 camera"), (K4W_CAMERA_PRODUCT_ID,
                                                                            "a Kinect for Windows camera")):
                if usb_core.find(idVendor=VENDOR_ID, idProduct=pid, backend=backend) is not None:
                    others.append(label)
        except Exception:  # the extra hint is best effort
            pass
        hint = (f" ({' and '.join(others)} is present: models 1473 and Kinect for Windows have no separate "
                "motor device)") if others else (": is the Kinect plugged in and on its own power supply "
                                                 "(the USB port alone cannot power it)?")
        raise DeviceUnavailable("no Kinect motor found (VID 045E, PID 02B0)" + hint, missing="device")
    motor = KinectMotor(device)
    try:
        device.ctrl_transfer(*state_request()[:4], STATE_LENGTH, TIMEOUT_MS)  # opens it: permissions show here
    except usb_core.USBError as err:
        raise _usb_failure(err, "open the motor device") from None
    except NotImplementedError:
        raise DeviceUnavailable(permission_message(platform="win32"), missing="permission",
                                install="Zadig: libusbK") from None
    return motor


def list_kinect_usb(backend=None) -> list:
    """Kinect v1 USB devices present, as ``(product id, bus, address)``; never raises.

    Returns an empty list when pyusb or libusb is missing (``discover()`` says why).
    """
    try:
        usb_core = _import_usb()
        found = usb_core.find(find_all=True, idVendor=VENDOR_ID, backend=backend)
        return [(int(d.idProduct), getattr(d, "bus", None), getattr(d, "address", None)) for d in found]
    except Exception:
        return []
