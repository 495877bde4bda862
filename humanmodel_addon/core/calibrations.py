"""Nominal calibrations of the supported sensors: one table per device, keyed by driver and image sizes.

A capture that does not carry its own calibration (an SDK recording, a
libfreenect recording, a live device whose driver reports none) gets the
nominal one for its device, driver and image sizes from
:func:`nominal_calibration`. Every calibration here is for images stored
*un-mirrored* (the capture rule, see :mod:`.importers`): the person's left on
the image's right, OpenCV camera axes (x right, y down, z forward), and
``P_color = rotation @ P_depth + translation`` (metres).

Sources (facts and constants only)
----------------------------------
- **Kinect v1, Microsoft SDK 1.x**: the SDK's nominal focal lengths
  (``NUI_CAMERA_DEPTH_NOMINAL_FOCAL_LENGTH_IN_PIXELS`` 285.63 px at 320x240,
  i.e. 571.26 px at 640x480; ``NUI_CAMERA_COLOR_NOMINAL_FOCAL_LENGTH_IN_PIXELS``
  531.15 px at 640x480, i.e. 1062.3 px at 1280x960), principal points at the
  image centres, no distortion, parallel cameras about 2.5 cm apart with the
  color camera on the depth camera's right as the sensor sees (ROS's
  ``openni_launch`` places ``camera_rgb_frame`` 2.5 cm from
  ``camera_depth_frame`` along the sensor's right).
- **Kinect v1, libfreenect**: Nicolas Burrus's calibration (technical notes
  §5.2), with its lens distortion, for unregistered depth; depth the driver
  registers to color (``DEPTH_REGISTERED``) shares the ROS/TUM default color
  intrinsics (525 px).
- **Kinect v2**: libfreenect2's default camera parameters (IR fx 365.456 px,
  cx 254.878, cy 205.395 at 512x424; color fx 1081.37 px, cx 959.5, cy 539.5
  at 1920x1080) and its registration's 52 mm depth-to-color shift along x;
  depth registered to the 1920x1080 color (libfreenect2's "bigdepth", the SDK's
  ``MapDepthFrameToColorSpace``) shares the color intrinsics.
- **Azure Kinect**: every unit has a factory calibration the driver reports
  (``k4a_device_get_calibration``); there is no nominal one, so
  :func:`nominal_calibration` refuses and the device/importer pass the
  factory calibration instead.
"""
from __future__ import annotations

import numpy as np

from .capture import Calibration, Intrinsics
from .errors import HumanModelError


def _centred(f: float, width: int, height: int) -> Intrinsics:
    return Intrinsics(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height)


def _parallel(color: Intrinsics, depth: Intrinsics, tx: float) -> Calibration:
    return Calibration(color=color, depth=depth, rotation=np.eye(3), translation=np.array([tx, 0.0, 0.0]))


#: Kinect v1 SDK nominal focal lengths at 640x480 (pixels; they scale with the image width).
KINECT_V1_SDK_DEPTH_F = 571.26
KINECT_V1_SDK_COLOR_F = 531.15
#: Kinect v1 depth→color translation along x (metres): the color camera 2.5 cm to the depth camera's right.
KINECT_V1_BASELINE_X = -0.025

#: Kinect v1 calibration by Nicolas Burrus (technical notes §5.2), for unregistered libfreenect depth.
KINECT_V1_BURRUS = Calibration(
    color=Intrinsics(fx=529.21508098293293, fy=525.56393630057437, cx=328.94272028759258, cy=267.48068171871557,
                     width=640, height=480,
                     distortion=(0.26451622333009589, -0.83990749424620825, -0.0019922302173693159,
                                 0.0014371995932897616, 0.91192465078713847)),
    depth=Intrinsics(fx=594.21434211923247, fy=591.04053696870778, cx=339.30780975300314, cy=242.73913761751615,
                     width=640, height=480,
                     distortion=(-0.26386489753128833, 0.99966832163729757, -0.0007627586214361,
                                 0.0050350940090814, -1.3053628089976321)),
    rotation=np.array([[0.99984628826577793, 0.0012635359098409581, -0.017487233004436643],
                       [-0.0014779096108364480, 0.99992385683542895, -0.012251380107679535],
                       [0.017470421412464927, 0.012275341476520762, 0.99977202419716948]]),
    translation=np.array([0.019985242312092553, -0.00074423738761617583, -0.010916736334336222]),
)

#: Nominal Kinect v1 color intrinsics (ROS/TUM default); depth registered to color shares them.
KINECT_V1_NOMINAL_RGB = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)

#: The TUM RGB-D benchmark's three Kinect v1 units (sequences ``freiburg1``-``3``): color intrinsics at 640x480;
#: the dataset registers depth to them. fr1's values are from memory in the technical notes (§5.2), fr2's and
#: fr3's verified.
KINECT_V1_TUM = {
    "fr1": Intrinsics(fx=517.3, fy=516.5, cx=318.6, cy=255.3, width=640, height=480,
                      distortion=(0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "fr2": Intrinsics(fx=520.9, fy=521.0, cx=325.1, cy=249.7, width=640, height=480,
                      distortion=(0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "fr3": Intrinsics(fx=535.4, fy=539.2, cx=320.1, cy=247.6, width=640, height=480),
}

_V1_DEPTH = _centred(KINECT_V1_SDK_DEPTH_F, 640, 480)

#: The Kinect v1 table: (driver, depth (w, h), color (w, h)) -> Calibration.
KINECT_V1 = {
    ("sdk", (640, 480), (640, 480)): _parallel(_centred(KINECT_V1_SDK_COLOR_F, 640, 480), _V1_DEPTH,
                                               KINECT_V1_BASELINE_X),
    ("sdk", (640, 480), (1280, 960)): _parallel(_centred(2.0 * KINECT_V1_SDK_COLOR_F, 1280, 960), _V1_DEPTH,
                                                KINECT_V1_BASELINE_X),
    ("sdk", (320, 240), (640, 480)): _parallel(_centred(KINECT_V1_SDK_COLOR_F, 640, 480),
                                               _centred(KINECT_V1_SDK_DEPTH_F / 2.0, 320, 240), KINECT_V1_BASELINE_X),
    ("libfreenect", (640, 480), (640, 480)): KINECT_V1_BURRUS,
    ("libfreenect-registered", (640, 480), (640, 480)): Calibration.registered(KINECT_V1_NOMINAL_RGB),
}

KINECT_V2_COLOR = Intrinsics(fx=1081.37, fy=1081.37, cx=959.5, cy=539.5, width=1920, height=1080)
KINECT_V2_DEPTH = Intrinsics(fx=365.456, fy=365.456, cx=254.878, cy=205.395, width=512, height=424)
#: Kinect v2 depth→color translation along x (metres), libfreenect2's registration shift, un-mirrored.
KINECT_V2_BASELINE_X = -0.052

#: The Kinect v2 table: (driver, depth (w, h), color (w, h)) -> Calibration. The SDK and libfreenect2
#: deliver the same sensor's images, so both drivers share it.
KINECT_V2 = {
    (driver, (512, 424), (1920, 1080)): _parallel(KINECT_V2_COLOR, KINECT_V2_DEPTH, KINECT_V2_BASELINE_X)
    for driver in ("sdk", "libfreenect2")
}
KINECT_V2.update({(driver, (1920, 1080), (1920, 1080)): Calibration.registered(KINECT_V2_COLOR)
                  for driver in ("sdk-registered", "libfreenect2-registered")})

#: Every device's table, by the device names captures use.
NOMINAL_CALIBRATIONS = {"kinect-v1": KINECT_V1, "kinect-v2": KINECT_V2}


def nominal_calibration(device: str, driver: str, depth_size, color_size) -> Calibration:
    """The nominal calibration of a device, driver and pair of image sizes.

    Parameters
    ----------
    device : str
        ``"kinect-v1"`` or ``"kinect-v2"`` (``"azure-kinect"`` has only factory calibrations).
    driver : str
        ``"sdk"``, ``"libfreenect"``, ``"libfreenect-registered"`` (Kinect v1);
        ``"sdk"``, ``"libfreenect2"``, ``"sdk-registered"``, ``"libfreenect2-registered"`` (Kinect v2).
    depth_size, color_size : (int, int)
        ``(width, height)`` of the depth and color images.

    Returns
    -------
    Calibration
        For un-mirrored images (see the module docstring).

    Raises
    ------
    HumanModelError
        An unknown device, or sizes the device's table has no entry for (the
        message lists the ones it has).
    """
    if device in ("azure-kinect", "azure"):
        raise HumanModelError("an Azure Kinect has no nominal calibration: each unit is calibrated at the factory; "
                              "pass the calibration its driver reports (k4a_device_get_calibration / pyk4a's "
                              "calibration, or the recording's)")
    table = NOMINAL_CALIBRATIONS.get(device)
    if table is None:
        raise HumanModelError(f"no nominal calibration for device {device!r}; known devices: "
                              f"{', '.join(sorted(NOMINAL_CALIBRATIONS))} (pass a calibration for other sensors)")
    key = (driver, tuple(int(v) for v in depth_size), tuple(int(v) for v in color_size))
    if key not in table:
        known = "; ".join(f"{d}: depth {dw}x{dh} with color {cw}x{ch}" for d, (dw, dh), (cw, ch) in table)
        raise HumanModelError(f"no nominal {device} calibration for {driver} depth {key[1][0]}x{key[1][1]} with color "
                              f"{key[2][0]}x{key[2][1]}; the table has {known} — pass the capture's own calibration")
    return table[key]
