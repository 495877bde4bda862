"""Kinect v1 motor, LED and accelerometer: the control transfers byte for byte, through pyusb with a fake backend."""
import array
import errno
import struct

import numpy as np
import pytest
import usb.core as usb_core  # pyusb is a pinned test dependency (scripts/requirements-dev*.txt)
from usb.backend import IBackend

from humanmodel_addon.devices import kinect_v1_usb as kusb
from humanmodel_addon.devices.base import DeviceUnavailable


class _Descriptor:
    def __init__(self, vid, pid, address):
        self.bLength, self.bDescriptorType, self.bcdUSB = 18, 1, 0x0200
        self.bDeviceClass = self.bDeviceSubClass = self.bDeviceProtocol = 0
        self.bMaxPacketSize0, self.idVendor, self.idProduct, self.bcdDevice = 64, vid, pid, 0x0100
        self.iManufacturer = self.iProduct = self.iSerialNumber = 0
        self.bNumConfigurations, self.address, self.bus = 1, address, 1
        self.port_number, self.port_numbers, self.speed = 1, (1,), 2


class FakeBackend(IBackend):
    """A pyusb backend with a Kinect motor on it: records every control transfer, answers state reads."""

    def __init__(self, products=(kusb.MOTOR_PRODUCT_ID,), *, deny=False, state=bytes(10)):
        self.devices = [_Descriptor(kusb.VENDOR_ID, pid, i + 2) for i, pid in enumerate(products)]
        self.deny = deny
        self.state = state
        self.transfers = []

    def enumerate_devices(self):
        return iter(self.devices)

    def get_device_descriptor(self, dev):
        return dev

    def open_device(self, dev):
        if self.deny:
            raise usb_core.USBError("Access denied (insufficient permissions)", -3, errno.EACCES)
        return dev

    def close_device(self, dev_handle):
        pass

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        self.transfers.append((bmRequestType, bRequest, wValue, wIndex, bytes(data) if data is not None else b"",
                               len(data) if data is not None else 0))
        if bmRequestType & 0x80:
            n = min(len(data), len(self.state))
            data[:n] = array.array("B", self.state[:n])
            return n
        return len(data) if data is not None else 0


def _motor(**kw):
    backend = FakeBackend(**kw)
    motor = kusb.find_motor(backend=backend)
    backend.transfers.clear()  # find_motor reads the state once to check access
    return motor, backend


def test_devices_usb_tilt_bytes():
    motor, backend = _motor()
    assert motor.set_tilt(10.0) == 10.0
    assert motor.set_tilt(-5.5) == -5.5
    assert motor.set_tilt(45.0) == 27.0  # the product's limit, inside the protocol's 31
    assert motor.set_tilt(-90.0) == -27.0
    assert backend.transfers == [
        (0x40, 0x31, 20, 0, b"", 0),
        (0x40, 0x31, 0xFFF5, 0, b"", 0),  # -11 half-degrees as int16 two's complement
        (0x40, 0x31, 54, 0, b"", 0),
        (0x40, 0x31, (-54) & 0xFFFF, 0, b"", 0),
    ]
    assert struct.unpack("<h", struct.pack("<H", backend.transfers[1][2]))[0] == -11


def test_devices_usb_led_bytes_and_session_mirror():
    motor, backend = _motor()
    for code in kusb.Led:
        motor.set_led(code)
    motor.set_led("blink_green")
    assert motor.show_session_state("adjusting") is kusb.Led.YELLOW
    assert motor.show_session_state("holding") is kusb.Led.RED
    assert motor.show_session_state("captured") is kusb.Led.GREEN
    assert [t[:4] for t in backend.transfers] == (
        [(0x40, 0x06, v, 0) for v in (0, 1, 2, 3, 4, 6)] + [(0x40, 0x06, 4, 0)]
        + [(0x40, 0x06, 3, 0), (0x40, 0x06, 2, 0), (0x40, 0x06, 1, 0)])
    assert all(t[5] == 0 for t in backend.transfers)
    with pytest.raises(DeviceUnavailable, match="unknown LED code"):
        motor.set_led(5)
    with pytest.raises(DeviceUnavailable, match="unknown capture state"):
        motor.show_session_state("dancing")


def test_devices_usb_state_read_and_decode():
    # accel x = -12, y = 819 (1 g), z = -300; tilt -15 half-degrees; status 4 (moving)
    reply = bytes([0, 0]) + struct.pack(">hhh", -12, 819, -300) + struct.pack("b", -15) + bytes([4])
    motor, backend = _motor(state=reply)
    state = motor.read_state()
    assert backend.transfers == [(0xC0, 0x32, 0, 0, bytes(10), 10)]
    assert state.accel_counts == (-12, 819, -300)
    assert np.allclose(state.accel, np.array([-12, 819, -300]) / 819 * 9.80665)
    assert state.accel[1] == pytest.approx(9.80665)
    assert state.tilt_deg == -7.5 and state.status == 4 and state.status_name == "moving"
    with pytest.raises(DeviceUnavailable, match="10"):
        kusb.decode_state(bytes(5))


def test_devices_usb_tilt_from_accel():
    g = kusb.GRAVITY
    assert kusb.tilt_from_accel([0.0, -g, 0.0]) == pytest.approx(0.0)
    th = np.radians(20.0)
    assert kusb.tilt_from_accel([0.0, -g * np.cos(th), -g * np.sin(th)]) == pytest.approx(20.0)
    assert kusb.tilt_from_accel([0.0, -g * np.cos(th), g * np.sin(th)]) == pytest.approx(-20.0)
    with pytest.raises(DeviceUnavailable):
        kusb.tilt_from_accel([0.0, 0.0, 0.0])


def test_devices_usb_no_motor_gives_clear_message():
    with pytest.raises(DeviceUnavailable, match=r"no Kinect motor found \(VID 045E, PID 02B0\)") as info:
        kusb.find_motor(backend=FakeBackend(products=()))
    assert info.value.missing == "device" and "power" in str(info.value)
    # a Kinect for Windows camera but no motor device: say why
    with pytest.raises(DeviceUnavailable, match="no separate motor device"):
        kusb.find_motor(backend=FakeBackend(products=(kusb.K4W_CAMERA_PRODUCT_ID,)))


def test_devices_usb_default_backend_never_tracebacks():
    # this machine has no Kinect (and possibly no libusb): either way a DeviceUnavailable with the ids
    with pytest.raises(DeviceUnavailable, match=r"no Kinect motor found \(VID 045E, PID 02B0\)"):
        kusb.find_motor()
    assert isinstance(kusb.list_kinect_usb(), list)


def test_devices_usb_permission_failure_names_the_fix(monkeypatch):
    monkeypatch.setattr(kusb.sys, "platform", "linux")
    with pytest.raises(DeviceUnavailable) as info:
        kusb.find_motor(backend=FakeBackend(deny=True))
    text = str(info.value)
    assert info.value.missing == "permission"
    assert 'SUBSYSTEM=="usb", ATTR{idVendor}=="045e", ATTR{idProduct}=="02b0", MODE="0666"' in text
    assert "udevadm" in text and "/etc/udev/rules.d/" in text
    monkeypatch.setattr(kusb.sys, "platform", "win32")
    with pytest.raises(DeviceUnavailable, match="Zadig") as info:
        kusb.find_motor(backend=FakeBackend(deny=True))
    assert "libusbK" in str(info.value)


def test_devices_usb_unplugged_mid_session():
    motor, backend = _motor()

    def gone(*args):
        raise usb_core.USBError("No such device (it may have been disconnected)", -4, errno.ENODEV)

    backend.ctrl_transfer = gone
    with pytest.raises(DeviceUnavailable, match="unplugged"):
        motor.set_tilt(5)
    assert kusb.list_kinect_usb(backend=FakeBackend(products=(0x02AE, 0x02B0))) == [(0x02AE, 1, 2), (0x02B0, 1, 3)]
