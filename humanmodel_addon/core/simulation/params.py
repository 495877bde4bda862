"""The simulator's settings: the tuning population's defaults and the evaluation preset."""
from __future__ import annotations

import dataclasses
from typing import Optional

from ..errors import HumanModelError
from .kinect import Misregistration
from .realism import DEPTH_MODELS


@dataclasses.dataclass(frozen=True)
class SimulatorParams:
    """Settings of the simulator (defaults reproduce the benchmark population).

    Attributes
    ----------
    supersample : int
        Color samples per pixel side (the true alpha has ``supersample**2 + 1`` levels).
    distance_m : (float, float)
        Range of the person's distance from the depth camera (dissertation setup).
    camera_height_m : (float, float)
        Range of the sensor's height above the floor.
    lateral_offset_m : float
        The person stands up to this far left or right of the optical axis.
    body_yaw_deg : float
        The person is turned by up to this much about the vertical.
    female_fraction : float
        Probability that a participant is female (2 of 10 in §6.2).
    stature_female_m, stature_male_m : (float, float)
        Ranges of the standing height.
    arm_abduction_deg, arm_flexion_deg, elbow_deg, leg_abduction_deg : float
        Largest change of each A-pose angle (degrees), so the pose matcher still accepts it.
    misregistration : Misregistration
        Error of the reported calibration (Fig. 5.4).
    depth_noise_mm_at_1m : float
        Depth noise sigma at 1 m; it grows with the square of the distance.
    edge_hole_band_px, edge_hole_rate : int, float
        Width of the band along depth edges with dropout, and the dropout probability in it.
    mask_ragged_px : int
        Largest erosion/dilation of the body mask's edge.
    joint_noise_m : (float, float)
        Range of the per-participant joint noise sigma.
    color_noise : float
        Sensor noise sigma on the 0..255 scale.
    cloth_bulge_m : float
        Largest outward displacement of clothing by low-frequency noise.
    fold_near_armpit : {None, "left", "right", "random"}
        A cloth fold on the torso side below that armpit ("random": a side or none, by seed).
    fold_amplitude_m : float
        Height of the fold bump.
    pixel_filter_px : float
        0: each pixel is the box-filtered mean of its samples. Otherwise the
        width (pixels) of a Blackman-Harris pixel filter (``simulation.realism``): softer, camera-like edges.
    light_jitter : bool
        Per-participant key light direction and strength, ambient, tint and uneven background light.
    lookalike_behind_limbs : bool
        Skin- and clothing-coloured background patches right behind the hands and arms.
    depth_model : {"simple", "kinect_v1", "kinect_v2", "azure", "mixed"}
        "simple": Gaussian noise ~ z^2, 1 mm steps, edge dropout; the others: ``realism.sensor_depth``
        ("mixed": v1 for 60 % of the participants, v2 and Azure for 20 % each).
    misregistration_jitter : bool
        Draw the misregistration per participant (2-6 px across the person for Kinect v1, less for v2 / Azure).
    measure_weight : float
        Largest |weight| of MakeHuman's measurement targets (limb lengths, girths; ``realism.MEASURE_TARGETS``).
    local_shape_m : float
        Largest amplitude of smooth random offsets along the normals (shapes beyond the targets).
    head_scale : (float, float)
        Range of the head's scale relative to the body's (about the neck).
    no_face_fraction : float
        Share of captures without face tracking.
    pose_model : {"a_pose", "cooperative"}
        "a_pose": the template's A-pose with the small changes above; "cooperative": absolute angles a
        cooperative person holds (``arm_angle_deg`` from the body, ``elbow_bend_deg``, ``leg_angle_deg``
        from the vertical, a torso lean up to ``torso_lean_deg``). ``elbow_bend_deg`` is the elbow's
        absolute bend (0 = straight), whatever the template's rest bend.
    stratified : bool
        Sex, stature and face tracking spread over the population rather than drawn
        (:func:`population_strata`; a population of ten then spans the whole stature range).
    """

    supersample: int = 4
    distance_m: tuple = (2.3, 2.8)
    camera_height_m: tuple = (0.8, 1.0)
    lateral_offset_m: float = 0.12
    body_yaw_deg: float = 4.0
    female_fraction: float = 0.25
    stature_female_m: tuple = (1.55, 1.75)
    stature_male_m: tuple = (1.65, 1.95)
    arm_abduction_deg: float = 6.0
    arm_flexion_deg: float = 4.0
    elbow_deg: float = 6.0
    leg_abduction_deg: float = 3.0
    misregistration: Misregistration = Misregistration()
    depth_noise_mm_at_1m: float = 1.4
    edge_hole_band_px: int = 3
    edge_hole_rate: float = 0.5
    mask_ragged_px: int = 2
    joint_noise_m: tuple = (0.01, 0.03)
    color_noise: float = 2.0
    cloth_bulge_m: float = 0.006
    fold_near_armpit: Optional[str] = "random"
    fold_amplitude_m: float = 0.015
    pixel_filter_px: float = 0.0
    light_jitter: bool = False
    lookalike_behind_limbs: bool = False
    depth_model: str = "simple"
    misregistration_jitter: bool = False
    measure_weight: float = 0.0
    local_shape_m: float = 0.0
    head_scale: tuple = (1.0, 1.0)
    no_face_fraction: float = 0.0
    pose_model: str = "a_pose"
    arm_angle_deg: tuple = (20.0, 60.0)
    elbow_bend_deg: tuple = (0.0, 50.0)
    leg_angle_deg: tuple = (2.0, 12.0)
    torso_lean_deg: float = 4.0
    stratified: bool = False

    def __post_init__(self):
        if self.fold_near_armpit not in (None, "left", "right", "random"):
            raise HumanModelError(f"fold_near_armpit must be None, 'left', 'right' or 'random', "
                                  f"got {self.fold_near_armpit!r}")
        if not 1 <= int(self.supersample) <= 8:
            raise HumanModelError(f"supersample must be 1..8, got {self.supersample}")
        if self.depth_model not in ("simple", "mixed") + DEPTH_MODELS:
            raise HumanModelError(f"depth_model must be 'simple', 'mixed' or one of {DEPTH_MODELS}, "
                                  f"got {self.depth_model!r}")
        if self.pose_model not in ("a_pose", "cooperative"):
            raise HumanModelError(f"pose_model must be 'a_pose' or 'cooperative', got {self.pose_model!r}")


def evaluation_params() -> SimulatorParams:
    """The evaluation population's settings: a room as a Kinect sees it (issue 16).

    Differs from the defaults (the tuning population every threshold was
    chosen on) in the generator itself, not only in the seeds: a camera-like
    pixel filter, varying light, look-alike colours behind the hands and arms,
    Kinect v1 / v2 / Azure depth as the sensors make it, a misregistration per
    participant, statures 1.40-2.30 m, body shapes from MakeHuman's
    measurement targets plus smooth local offsets, heads not to the body's
    scale, some captures without face tracking, and the poses a cooperative
    person holds.
    """
    return SimulatorParams(
        pixel_filter_px=1.5, light_jitter=True, lookalike_behind_limbs=True, depth_model="mixed",
        misregistration_jitter=True, measure_weight=0.7, local_shape_m=0.012, head_scale=(0.88, 1.15),
        no_face_fraction=0.25, pose_model="cooperative", female_fraction=0.5,
        stature_female_m=(1.40, 1.95), stature_male_m=(1.55, 2.30), body_yaw_deg=6.0, stratified=True)
