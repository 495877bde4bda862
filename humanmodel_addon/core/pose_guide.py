"""The pose guide of §6.1: where the template stands in the live color image.

The dissertation renders the human template, flat and semi-transparent, "at
the location where the participant is supposed to stand" in its initial pose,
added to the video (see :func:`capture_session.overlay`). This module makes that
template's coverage mask for a sensor at a given height and tilt, the person
standing on the floor a given distance in front of it, facing it.

Frames: template space (metres, Z up, facing -Y); the color camera (OpenCV
axes). With zero tilt the camera's optical axis is horizontal.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .camera import FRONT_VIEW_ROTATION, project_points
from .capture import Intrinsics
from .errors import HumanModelError
from .raster import coverage, quads_to_triangles
from .template import Template


@dataclasses.dataclass(frozen=True)
class GuideParams:
    """Where the participant should stand.

    Attributes
    ----------
    distance_m : float
        From the sensor to the person (2.5 m: the whole body in the Kinect v1's
        43.5° vertical field of view, as in the dissertation's captures).
    sensor_height_m : float
        Height of the sensor above the floor.
    tilt_deg : float
        Sensor pitch, positive looking up (the Kinect v1 motor reports it).
    supersample : int
        Samples per pixel side of the coverage (anti-aliased edges).
    """

    distance_m: float = 2.5
    sensor_height_m: float = 0.9
    tilt_deg: float = 0.0
    supersample: int = 2


def guide_camera_points(template: Template, params: GuideParams = GuideParams()) -> np.ndarray:
    """The template's vertices in the color camera frame where the participant should stand, (V, 3)."""
    if params.distance_m <= 0.5:
        raise HumanModelError(f"the guide distance must exceed 0.5 m, got {params.distance_m}")
    v = template.vertices
    centre_x = 0.5 * (v[:, 0].min() + v[:, 0].max())
    # Sensor at (centre_x, -distance, sensor_height) in template space, looking along +Y.
    eye = np.array([centre_x, v[:, 1].mean() - params.distance_m, params.sensor_height_m])
    t = np.radians(params.tilt_deg)
    # Tilting up turns the optical axis (camera z) toward +Z: rotate about the camera's x axis.
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(t), np.sin(t)], [0.0, -np.sin(t), np.cos(t)]])
    r = pitch @ FRONT_VIEW_ROTATION
    return (v - eye) @ r.T


def guide_mask(template: Template, color: Intrinsics, params: GuideParams = GuideParams()) -> np.ndarray:
    """Coverage of the template standing at the guide position, (H, W) float32 in [0, 1].

    Parameters
    ----------
    template : Template
        In its initial pose (its rest pose).
    color : Intrinsics
        The live color camera.
    """
    p = guide_camera_points(template, params)
    if np.any(p[:, 2] <= 0.05):
        raise HumanModelError("the guide template is behind the sensor; check the distance and tilt")
    xy = project_points(p, color.matrix())
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    return coverage(xy, p[:, 2], tris, width=color.width, height=color.height,
                    supersample=params.supersample).astype(np.float32)
