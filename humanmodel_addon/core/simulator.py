"""A Kinect v1 simulator: synthetic participants with exact ground truth (the stages' yardstick).

One call, :func:`simulate_participant`, makes one participant the way the
dissertation's ten were captured (§6.2): a person of their own body shape and
clothes stands in the template's A-pose ~2.3-2.8 m in front of a Kinect v1,
which saves the color image, the depth image, the body (player) pixels, the
skeleton, the face-tracking parameters and its color-depth calibration.

What is simulated, and how
--------------------------
Body
    The template (MakeHuman's base mesh) reshaped by MakeHuman's macro targets
    (:mod:`.simulation.shape`: gender, age, muscle, weight, height,
    proportions) and scaled uniformly about the feet to a sampled stature
    (1.55-1.75 m women, 1.65-1.95 m men).
Clothes
    Per-vertex regions from the skinning weights and positions along the
    bones: shirt (torso and upper arms; short or long sleeves), trousers or
    shorts, skin, hair (top and back of the head), shoes. Each region has its
    own colour with a mild procedural texture (noise, optional stripes)
    evaluated on the rest-pose surface, so it sticks to the body. Clothing
    vertices are pushed out along their normals by a few millimetres of
    low-frequency noise (cloth bulges) and, with ``fold_near_armpit``, by a
    small bump on the torso side below that armpit (Fig. 5.10's cloth fold).
Pose
    The template's A-pose (its rest pose) with per-participant changes of
    arm abduction/flexion, elbow bend and leg abduction of a few degrees,
    posed through the template's own skinning weights; a small body turn.
Camera
    :mod:`.simulation.kinect`: Burrus's Kinect v1 calibration, no lens
    distortion. Color 640x480, rendered ``supersample`` x ``supersample``
    times per pixel and box-filtered, so the true alpha is the exact covered
    fraction of each pixel; Lambert shading; a background photograph (or a
    procedural room) with a patch coloured like the person's clothes.
    Depth 640x480 from the depth camera's pinhole over the person, a wall
    and the floor, with noise ``sigma = depth_noise_mm_at_1m * (z / 1 m)^2``
    (1.4 mm at 1 m, ~9 mm at 2.5 m), dropout in a band along depth edges,
    and 1 mm quantisation. The body mask is the person's depth pixels made
    ragged (random 1-2 px erosion/dilation along the edge).
Misregistration
    The capture reports Burrus's calibration but the color image is rendered
    with a slightly different true color camera (:class:`Misregistration`),
    so the body mask mapped to color with the reported calibration lands 2-6
    px to the right, more on the right (Fig. 5.4, corrected by eq. 5.1).
Skeleton and face
    The 20 Kinect joints of the posed rig with 1-3 cm Gaussian noise; face
    position (head centroid), scale (head height over the template's) and
    rotation from the posed head.

Ground truth (:class:`Truth`, written to ``<capture folder>/truth/``)
---------------------------------------------------------------------
``alpha.npy``            (H, W) float32 true alpha of the color image
``contour.npy``          (K, 2) float64 (x, y) sub-pixel 0.5 iso-line of the true alpha, from the head
                         toward the image's right (the person's left side first), closed, first point not repeated
``vertices_camera.npy``  (V, 3) float64 posed mesh vertices, metres, true COLOR camera frame
``joints.npy``           (20, 3) float64 true joints, metres, depth camera frame (``skeleton.JOINT_NAMES``)
``surface_color.png``    (H, W, 3) RGB true unshaded colour of every covered color pixel (mean over the
                         pixel's covered samples), 0 where the alpha is 0
``corners.json``         armpits and crotch: contour index and (x, y)
``participant.json``     shape sliders, stature, clothes, pose, camera placement, true and reported
                         calibration, the misregistration and noise settings, the seed
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from typing import Callable, Optional

import cv2
import numpy as np

from .capture import TRACKED, Calibration, Capture, Face, Intrinsics, Joints, load_capture, save_capture
from .errors import HumanModelError
from .mesh import vertex_normals
from .raster import quads_to_triangles, rasterize
from .simulation.kinect import (KINECT_SIZE, CameraPlacement, Misregistration, burrus_calibration,
                                camera_rotation, project, template_to_camera, true_calibration)
from .simulation.realism import (DEPTH_MODELS, STREAM, filter_downsample, paint_lookalikes, relight_background,
                                 sample_realism, sensor_depth)
from .simulation.shape import MacroSliders, detail_offsets, shape_offsets
from .simulation.truth import corner_points, iso_contour, start_at_head
from .skeleton import JOINT_NAMES
from .template import Template, evaluate_bone_rules, load_template, pose_transforms, skin

#: A background provider: (rng, width, height) -> (height, width, 3) uint8 RGB.
BackgroundProvider = Callable[[np.random.Generator, int, int], np.ndarray]

#: A target source: macro target name -> (indices, OBJ-frame offsets); see ``simulation.shape``.
TargetSource = Callable[[str], tuple]

TRUTH_FOLDER = "truth"

#: Clothing regions, by per-vertex label.
REGIONS = ("skin", "hair", "shirt", "trousers", "shoes")
SKIN, HAIR, SHIRT, TROUSERS, SHOES = range(len(REGIONS))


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


@dataclasses.dataclass(frozen=True)
class Truth:
    """Ground truth of one simulated capture (see the module docstring for units and frames)."""

    alpha: np.ndarray
    contour: np.ndarray
    vertices_camera: np.ndarray
    joints: np.ndarray
    surface_color: np.ndarray
    corners: dict
    participant: dict


# --------------------------------------------------------------------------------------------------
# participants


def participant_seeds(seed: int, count: int) -> list[int]:
    """The per-participant seeds of a population (``simulate.py --seed S --count N``)."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(int(seed)).spawn(int(count))]


@dataclasses.dataclass(frozen=True)
class Stratum:
    """One participant's place in a stratified population (:func:`population_strata`).

    Attributes
    ----------
    female : bool
    stature_quantile : float
        Where the stature lies in its sex's range (``stature_female_m`` or
        ``stature_male_m``), 0 = shortest, 1 = tallest.
    face_tracked : bool
        False: the capture has no face tracking.
    """

    female: bool
    stature_quantile: float
    face_tracked: bool


def population_strata(seed: int, count: int, params: SimulatorParams) -> list:
    """Sex, stature and face tracking per participant, spread over their ranges rather than drawn.

    Ten random draws can miss the tallest, the shortest or every capture
    without face tracking (seed 16 drew statures 1.55-2.13 m and no capture
    without a face), so a stratified population (``params.stratified``) fixes
    them per participant: the sexes alternate (``female_fraction`` is then
    ignored), each sex's statures are evenly spaced from the bottom to the top
    of its range in an order shuffled by ``seed``, and ``round(count *
    no_face_fraction)`` captures spread over the population lack face
    tracking. Everything else stays random per participant.

    Returns
    -------
    list of Stratum or None
        ``count`` entries; all None when ``params.stratified`` is False.
    """
    count = int(count)
    if not params.stratified:
        return [None] * count
    rng = np.random.default_rng([int(seed), 0x57A7])
    female = [i % 2 == 0 for i in range(count)]
    quantile = [0.0] * count
    for sex in (True, False):
        idx = [i for i in range(count) if female[i] == sex]
        for rank, i in zip(rng.permutation(len(idx)), idx):
            quantile[i] = float(rank) / max(len(idx) - 1, 1)
    k = int(math.floor(count * params.no_face_fraction + 0.5))
    faceless = {int((j + 0.5) * count / k) for j in range(k)} if k else set()
    return [Stratum(female[i], quantile[i], i not in faceless) for i in range(count)]


def _sample_participant(rng: np.random.Generator, params: SimulatorParams, stratum: Optional[Stratum] = None) -> dict:
    female = bool(rng.random() < params.female_fraction)
    if stratum is not None:
        female = stratum.female
    sliders = MacroSliders(
        gender=float(rng.uniform(0.0, 0.15) if female else rng.uniform(0.85, 1.0)),
        age=float(rng.uniform(0.5, 0.7)), muscle=float(rng.uniform(0.3, 0.8)),
        weight=float(rng.uniform(0.15, 0.95)), height=float(rng.uniform(0.35, 0.65)),
        proportions=float(rng.uniform(0.3, 1.0)), races=tuple(float(r) for r in rng.dirichlet([2.0, 2.0, 2.0])))
    stature_range = params.stature_female_m if female else params.stature_male_m
    stature = float(rng.uniform(*stature_range))
    if stratum is not None:
        stature = float(stature_range[0] + stratum.stature_quantile * (stature_range[1] - stature_range[0]))

    def colour(h_range, s_range, v_range):
        hsv = np.array([[[rng.uniform(*h_range), rng.uniform(*s_range), rng.uniform(*v_range)]]], np.float32)
        return [int(c) for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0] * 255]

    skin_tones = [[224, 187, 160], [198, 150, 118], [160, 112, 80], [110, 72, 50], [238, 203, 180]]
    hair = [[30, 22, 18], [70, 45, 30], [120, 85, 50], [190, 160, 110], [90, 90, 90]]
    trousers = [[45, 62, 110], [30, 30, 35], [150, 130, 95], [95, 95, 100], [60, 80, 60]]
    clothing = {
        "shirt": colour((0, 360), (0.2, 0.8), (0.35, 0.95)),
        "trousers": trousers[int(rng.integers(len(trousers)))],
        "skin": skin_tones[int(rng.integers(len(skin_tones)))],
        "hair": hair[int(rng.integers(len(hair)))],
        "shoes": [[35, 30, 30], [220, 220, 215], [90, 60, 40]][int(rng.integers(3))],
        "long_sleeves": bool(rng.random() < 0.4),
        "sleeve_end": float(rng.uniform(0.35, 0.7)),
        "shorts": bool(rng.random() < 0.2),
        "shorts_end": float(rng.uniform(0.45, 0.8)),
        "stripes": bool(rng.random() < 0.3),
        "stripe_period_m": float(rng.uniform(0.03, 0.08)),
        "hairline": float(rng.uniform(0.62, 0.78)),
        "waist": float(rng.uniform(0.55, 0.62)),
    }
    fold = params.fold_near_armpit
    if fold == "random":
        fold = [None, "left", "right"][int(rng.integers(3))]
    pose = {
        "upperarm_l": {"abduction_deg": float(rng.uniform(-1, 1) * params.arm_abduction_deg),
                       "flexion_deg": float(rng.uniform(-1, 1) * params.arm_flexion_deg)},
        "upperarm_r": {"abduction_deg": float(rng.uniform(-1, 1) * params.arm_abduction_deg),
                       "flexion_deg": float(rng.uniform(-1, 1) * params.arm_flexion_deg)},
        "lowerarm_l": {"abduction_deg": 0.0, "flexion_deg": float(rng.uniform(-1, 1) * params.elbow_deg)},
        "lowerarm_r": {"abduction_deg": 0.0, "flexion_deg": float(rng.uniform(-1, 1) * params.elbow_deg)},
        "thigh_l": {"abduction_deg": float(rng.uniform(-1, 1) * params.leg_abduction_deg), "flexion_deg": 0.0},
        "thigh_r": {"abduction_deg": float(rng.uniform(-1, 1) * params.leg_abduction_deg), "flexion_deg": 0.0},
        "body_yaw_deg": float(rng.uniform(-1, 1) * params.body_yaw_deg),
    }
    camera = {
        "distance_m": float(rng.uniform(*params.distance_m)),
        "height_m": float(rng.uniform(*params.camera_height_m)),
        "lateral_m": float(rng.uniform(-1, 1) * params.lateral_offset_m),
        "pitch_jitter_deg": float(rng.uniform(-1.5, 1.5)),
        "yaw_deg": float(rng.uniform(-1.5, 1.5)),
        "wall_behind_m": float(rng.uniform(0.8, 1.6)),
    }
    return {"female": female, "sliders": sliders.to_json(), "stature_m": stature, "clothing": clothing,
            "fold_near_armpit": fold, "pose": pose, "camera": camera,
            "joint_noise_sigma_m": float(rng.uniform(*params.joint_noise_m))}


def _cooperative_pose(template: Template, heads: np.ndarray, tails: np.ndarray, targets: dict,
                      body_yaw_deg: float) -> dict:
    """The pose dict (as ``_sample_participant`` makes it) for absolute angles a cooperative person holds.

    ``targets`` (``realism.sample_realism``): each arm's angle from the body
    and elbow bend, each leg's angle from the vertical, the torso lean; the
    rest angles are measured on this body's rest pose, so the posed angles
    are the targets whatever the template's A-pose is.
    """
    def frontal_angle(bone):
        b = template.bone_index(bone)
        d = tails[b] - heads[b]
        return float(np.degrees(np.arctan2(abs(d[0]), -d[2])))

    def elbow(side):
        """The rest elbow's bend (degrees, 0 = straight) and its hinge axis (upper arm x forearm)."""
        u = tails[template.bone_index(f"upperarm_{side}")] - heads[template.bone_index(f"upperarm_{side}")]
        f = tails[template.bone_index(f"lowerarm_{side}")] - heads[template.bone_index(f"lowerarm_{side}")]
        cos = float(u @ f / (np.linalg.norm(u) * np.linalg.norm(f)))
        axis = np.cross(u, f)
        return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))), axis / max(float(np.linalg.norm(axis)), 1e-12)

    pose = {}
    for i, side in enumerate(("l", "r")):
        pose[f"upperarm_{side}"] = {"abduction_deg": targets["arm_from_body_deg"][i]
                                    - frontal_angle(f"upperarm_{side}"),
                                    "flexion_deg": targets.get("arm_forward_deg", (0.0, 0.0))[i]}
        # The elbow's bend is absolute (0 = straight), whatever the template's rest bend: turn about the hinge.
        rest_bend, hinge = elbow(side)
        pose[f"lowerarm_{side}"] = {"abduction_deg": targets["forearm_swing_deg"][i], "flexion_deg": 0.0,
                                    "hinge_deg": targets["elbow_bend_deg"][i] - rest_bend,
                                    "hinge_axis": hinge.tolist()}
        pose[f"thigh_{side}"] = {"abduction_deg": targets["leg_from_vertical_deg"][i]
                                 - frontal_angle(f"thigh_{side}"), "flexion_deg": 0.0}
    pose["torso_lean"] = {"forward_deg": targets["lean_forward_deg"], "side_deg": targets["lean_side_deg"]}
    pose["body_yaw_deg"] = body_yaw_deg
    return pose


def _sliders_from_json(d: dict) -> MacroSliders:
    return MacroSliders(**{k: v for k, v in d.items() if k != "races"},
                        races=tuple(d["races"][r] for r in ("african", "asian", "caucasian")))


# --------------------------------------------------------------------------------------------------
# geometry helpers


def _rotation(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * kx + (1 - np.cos(angle_rad)) * kx @ kx


def _smooth_noise(points: np.ndarray, rng: np.random.Generator, *, wavelength_m: float, terms: int = 6) -> np.ndarray:
    """Low-frequency noise in [-1, 1] over 3D points: a sum of random plane waves."""
    out = np.zeros(len(points))
    for _ in range(terms):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        k = 2 * np.pi / (wavelength_m * rng.uniform(0.7, 1.4))
        out += np.sin(k * points @ d + rng.uniform(0, 2 * np.pi))
    return out / np.sqrt(terms * 0.5) / 2.0


def _bone_of_vertex(template: Template) -> np.ndarray:
    w = template.weight_matrix()
    return np.argmax(w, axis=1)


def _along_bone(points: np.ndarray, head: np.ndarray, tail: np.ndarray) -> np.ndarray:
    d = tail - head
    return ((points - head) @ d) / (d @ d)


def clothing_regions(template: Template, rest: np.ndarray, heads: np.ndarray, tails: np.ndarray,
                     clothing: dict) -> np.ndarray:
    """Per-vertex clothing region (index into ``REGIONS``).

    Parameters
    ----------
    rest : (V, 3) float64
        The participant's rest-pose vertices, template frame.
    heads, tails : (B, 3) float64
        Their bone ends (``evaluate_bone_rules``).
    clothing : dict
        ``long_sleeves``, ``sleeve_end`` (fraction of the upper arm), ``shorts``,
        ``shorts_end`` (fraction of the thigh), ``hairline`` (fraction of the head
        height), ``waist`` (fraction of the stature).

    Returns
    -------
    (V,) int8
    """
    names = template.bone_names
    bone = _bone_of_vertex(template)
    name_of = np.array(names)[bone]
    region = np.full(len(rest), SKIN, np.int8)
    z = rest[:, 2]
    stature = z.max() - z.min()
    torso = np.isin(name_of, ["pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r", "Root"])
    waist_z = z.min() + clothing["waist"] * stature
    region[torso & (z >= waist_z)] = SHIRT
    region[torso & (z < waist_z)] = TROUSERS
    for side in ("l", "r"):
        ua = name_of == f"upperarm_{side}"
        b = names.index(f"upperarm_{side}")
        t = _along_bone(rest[ua], heads[b], tails[b])
        region[np.flatnonzero(ua)[bool(clothing["long_sleeves"]) | (t <= clothing["sleeve_end"])]] = SHIRT
        if clothing["long_sleeves"]:
            region[name_of == f"lowerarm_{side}"] = SHIRT
        th = name_of == f"thigh_{side}"
        b = names.index(f"thigh_{side}")
        t = _along_bone(rest[th], heads[b], tails[b])
        region[np.flatnonzero(th)[(not clothing["shorts"]) | (t <= clothing["shorts_end"])]] = TROUSERS
        if not clothing["shorts"]:
            region[name_of == f"calf_{side}"] = TROUSERS
        region[np.isin(name_of, [f"foot_{side}", f"ball_{side}"])] = SHOES
    head = name_of == "head"
    hz = z[head]
    h0, h1 = hz.min(), hz.max()
    centre_y = rest[head, 1].mean()
    hairline = h0 + clothing["hairline"] * (h1 - h0)
    hair = head & ((z >= hairline) | ((rest[:, 1] > centre_y + 0.02) & (z >= h0 + 0.45 * (h1 - h0))))
    region[hair] = HAIR
    return region


# --------------------------------------------------------------------------------------------------
# rendering helpers


def procedural_background(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A textured room without photographs: a shaded wall, furniture-like blocks, noise.

    Used when no photograph provider is given (the committed sample, ``make demo``).

    Returns
    -------
    (height, width, 3) uint8 RGB
    """
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = rng.uniform(120, 220, 3).astype(np.float32)
    img = base * (0.85 + 0.15 * (xx / width))[..., None] * (0.9 + 0.1 * (1 - yy / height))[..., None]
    for _ in range(int(rng.integers(6, 12))):
        x0, y0 = int(rng.integers(0, width)), int(rng.integers(0, height))
        w, h = int(rng.integers(30, width // 2)), int(rng.integers(30, height // 2))
        img[y0:y0 + h, x0:x0 + w] = rng.uniform(20, 240, 3)
    for s in (3, 11, 40):
        small = rng.normal(0, 1, (height // s + 2, width // s + 2, 3)).astype(np.float32)
        img += 10 * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    return np.clip(img, 0, 255).astype(np.uint8)


def _lookalike_patch(bg: np.ndarray, rng: np.random.Generator, colour, near_xy, size) -> np.ndarray:
    """Paint a textured patch of a colour close to the person's next to them (a hard case for matting)."""
    out = bg.astype(np.float32)
    H, W = bg.shape[:2]
    w, h = int(size[0]), int(size[1])
    x0 = int(np.clip(near_xy[0], 0, W - 1))
    y0 = int(np.clip(near_xy[1], 0, H - 1))
    x1, y1 = min(W, x0 + w), min(H, y0 + h)
    if x1 <= x0 or y1 <= y0:
        return bg
    c = np.asarray(colour, np.float32) + rng.normal(0, 8, 3)
    patch = c + rng.normal(0, 6, (y1 - y0, x1 - x0, 3))
    out[y0:y1, x0:x1] = patch
    return np.clip(out, 0, 255).astype(np.uint8)


def _albedo(region: np.ndarray, rest_pos: np.ndarray, clothing: dict, rng: np.random.Generator) -> np.ndarray:
    """Unshaded RGB (0..255 float) at surface points with their region and rest-pose position."""
    palette = np.array([clothing["skin"], clothing["hair"], clothing["shirt"], clothing["trousers"],
                        clothing["shoes"]], np.float64)
    col = palette[region]
    # Mild texture: fine and coarse noise on the rest surface (moves with the body), stripes on shirts.
    seed = rng.integers(1 << 31)
    fine = _smooth_noise(rest_pos, np.random.default_rng(seed), wavelength_m=0.015, terms=4)
    coarse = _smooth_noise(rest_pos, np.random.default_rng(seed + 1), wavelength_m=0.12, terms=4)
    factor = 1.0 + 0.05 * fine + 0.06 * coarse
    if clothing["stripes"]:
        stripe = np.sin(2 * np.pi * rest_pos[:, 2] / clothing["stripe_period_m"]) > 0.3
        factor = np.where((region == SHIRT) & stripe, factor * 0.7, factor)
    hair = region == HAIR
    factor = np.where(hair, factor * (1 + 0.15 * fine), factor)
    return np.clip(col * factor[:, None], 0, 255)


def _ragged(mask: np.ndarray, rng: np.random.Generator, px: int) -> np.ndarray:
    """Erode or dilate a mask's edge by up to ``px`` pixels, varying slowly along it, plus speckle."""
    if px <= 0:
        return mask.copy()
    h, w = mask.shape
    m8 = mask.astype(np.uint8)
    field = cv2.resize(rng.normal(0, 1, (h // 12 + 2, w // 12 + 2)).astype(np.float32), (w, h),
                       interpolation=cv2.INTER_CUBIC)
    out = mask.copy()
    for r in range(1, px + 1):
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        dil = cv2.dilate(m8, k).astype(bool)
        ero = cv2.erode(m8, k).astype(bool)
        out = np.where(field > 0.4 * r, dil, out)
        out = np.where(field < -0.4 * r, ero, out)
    edge = cv2.dilate(m8, np.ones((3, 3), np.uint8)).astype(bool) & ~cv2.erode(m8, np.ones((3, 3), np.uint8)).astype(bool)
    flip = edge & (rng.random(mask.shape) < 0.15)
    return out ^ flip


def _euler_pitch_yaw_roll(m: np.ndarray) -> np.ndarray:
    """(pitch, yaw, roll) degrees of ``m = Rz(roll) Ry(yaw) Rx(pitch)``."""
    yaw = np.arcsin(np.clip(-m[2, 0], -1, 1))
    pitch = np.arctan2(m[2, 1], m[2, 2])
    roll = np.arctan2(m[1, 0], m[0, 0])
    return np.degrees([pitch, yaw, roll])


def _calibration_json(cal: Calibration) -> dict:
    def k(i):
        return {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height,
                "distortion": list(i.distortion)}
    return {"color": k(cal.color), "depth": k(cal.depth), "rotation": cal.rotation.tolist(),
            "translation": cal.translation.tolist()}


# --------------------------------------------------------------------------------------------------
# the simulator


def simulate_participant(seed: int, *, params: SimulatorParams = SimulatorParams(),
                         background: Optional[BackgroundProvider] = None, targets: Optional[TargetSource] = None,
                         template: Optional[Template] = None, pose_targets: Optional[dict] = None,
                         camera: Optional[dict] = None, fit_in_frame: bool = True,
                         stratum: Optional[Stratum] = None) -> tuple[Capture, Truth]:
    """Simulate one Kinect v1 capture of a participant, with its ground truth.

    Parameters
    ----------
    seed : int
        Everything about the participant and the capture follows from it.
    params : SimulatorParams
    background : callable, optional
        ``(rng, width, height) -> (height, width, 3) uint8`` RGB photograph
        provider; default :func:`procedural_background`.
    targets : callable, optional
        MakeHuman macro targets (``simulation.shape.WheelTargets``). Without
        them the body keeps the template's shape (only the stature scale and
        clothes vary) and ``participant.json`` says so.
    template : Template, optional
        Default: the shipped template.
    pose_targets : dict, optional
        Absolute pose angles (as ``realism.sample_realism`` draws them for the
        cooperative pose model, plus optional ``arm_forward_deg``: [left,
        right]) instead of the sampled pose: the must-refuse captures (arms
        down, hands together).
    camera : dict, optional
        Entries replacing the sampled camera placement (``distance_m``,
        ``lateral_m``, ``height_m``, ...).
    fit_in_frame : bool
        Back off until the whole person is in both images (default). False
        keeps the camera where it is: a person cut by the image border.
    stratum : Stratum, optional
        Sex, stature and face tracking fixed by the population
        (:func:`population_strata`) instead of drawn.

    Returns
    -------
    capture : Capture
        Color, depth, body index, noisy joints and face, the *reported* calibration.
    truth : Truth
    """
    rng = np.random.default_rng(int(seed))
    template = load_template() if template is None else template
    background = procedural_background if background is None else background
    part = _sample_participant(rng, params, stratum)
    part["seed"] = int(seed)
    real = sample_realism(np.random.default_rng([int(seed), STREAM]), params)
    if stratum is not None:
        real["face_tracked"] = stratum.face_tracked
    if pose_targets is not None:
        real["pose_targets"] = dict(pose_targets)
    if camera is not None:
        part["camera"].update(camera)
    part["realism"] = real
    W, H = KINECT_SIZE

    # ---- body shape (MakeHuman macros), stature, clothes, bulges, fold
    rest = template.vertices.copy()
    if targets is not None:
        rest = rest + shape_offsets(_sliders_from_json(part["sliders"]), targets, template.n_vertices)
        part["shape_source"] = "makehuman macro targets"
        if "measure_targets" in real:
            rest = rest + detail_offsets(real["measure_targets"], targets, template.n_vertices)
            part["shape_source"] += " + measurement targets"
    else:
        part["shape_source"] = "template shape only (no MakeHuman targets given)"
    rest[:, 2] -= rest[:, 2].min()
    part["height_before_scale_m"] = float(rest[:, 2].max())
    rest *= part["stature_m"] / rest[:, 2].max()
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    if "head_scale" in real:  # a head not to the body's scale, grown or shrunk about the neck
        w_head = template.weight_matrix()[:, template.bone_index("head")]
        h0, _ = evaluate_bone_rules(template, rest)
        neck = h0[template.bone_index("head")]
        rest = rest + (real["head_scale"] - 1.0) * w_head[:, None] * (rest - neck)
    if "local_shape" in real:  # smooth bumps and hollows beyond the targets (not on hands and fingers)
        ls = real["local_shape"]
        w = template.weight_matrix()
        hands = np.zeros(template.n_vertices)
        for side in ("l", "r"):
            for b in template.descendants(template.bone_index(f"hand_{side}")):
                hands += w[:, b]
        bumps = ls["amplitude_m"] * _smooth_noise(rest, np.random.default_rng(ls["seed"]),
                                                  wavelength_m=ls["wavelength_m"])
        rest = rest + ((1.0 - np.clip(hands, 0, 1)) * bumps)[:, None] * vertex_normals(rest, tris)
    heads, tails = evaluate_bone_rules(template, rest)
    region = clothing_regions(template, rest, heads, tails, part["clothing"])
    normals = vertex_normals(rest, tris)
    clothed = np.isin(region, [SHIRT, TROUSERS])
    bulge = params.cloth_bulge_m * (0.5 + 0.5 * _smooth_noise(rest, rng, wavelength_m=0.25))
    shaped = rest + (clothed * bulge)[:, None] * normals
    fold_info = None
    if part["fold_near_armpit"]:
        side = 1.0 if part["fold_near_armpit"] == "left" else -1.0
        bone_name = np.array(template.bone_names)[_bone_of_vertex(template)]
        torso = np.isin(bone_name, ["spine_01", "spine_02", "spine_03", "pelvis"]) & (side * rest[:, 0] > 0)
        shoulder = heads[template.bone_index("upperarm_l" if side > 0 else "upperarm_r")]
        zc = shoulder[2] - 0.16 * part["stature_m"] / 1.75
        band = torso & (np.abs(rest[:, 2] - zc) < 0.02)
        xc = rest[band, 0][np.argmax(side * rest[band, 0])]
        centre = np.array([xc, rest[band, 1][np.argmax(side * rest[band, 0])], zc])
        d2 = ((rest - centre) ** 2).sum(axis=1)
        bump = params.fold_amplitude_m * np.exp(-d2 / (2 * 0.03 ** 2)) * torso
        shaped[:, 0] += side * bump
        fold_info = {"side": part["fold_near_armpit"], "centre_rest_m": centre.tolist(),
                     "amplitude_m": params.fold_amplitude_m, "radius_m": 0.03}
    part["fold"] = fold_info
    heads, tails = evaluate_bone_rules(template, shaped)

    # ---- pose (A-pose + small changes), body turn
    if "pose_targets" in real:
        part["pose"] = _cooperative_pose(template, heads, tails, real["pose_targets"], part["pose"]["body_yaw_deg"])
    rotations = {}
    for bone_name, angles in part["pose"].items():
        if bone_name == "torso_lean":
            rotations["spine_01"] = (_rotation([0, 1, 0], np.radians(angles["side_deg"]))
                                     @ _rotation([1, 0, 0], -np.radians(angles["forward_deg"])))
            continue
        if bone_name == "body_yaw_deg":
            continue
        s = 1.0 if bone_name.endswith("_l") else -1.0
        r = np.eye(3)
        if "hinge_deg" in angles:  # the elbow's bend, about its hinge (upper arm x forearm), positive = more bent
            r = _rotation(angles["hinge_axis"], np.radians(angles["hinge_deg"]))
        r = _rotation([0, 1, 0], -s * np.radians(angles["abduction_deg"])) @ r  # away from the midline
        r = _rotation([1, 0, 0], -np.radians(angles["flexion_deg"])) @ r  # forward (toward -Y)
        rotations[bone_name] = r
    T = pose_transforms(template, rotations, heads=heads)
    posed = skin(template, T, vertices=shaped)
    posed_heads = np.einsum("bij,bj->bi", T[:, :3, :3], heads) + T[:, :3, 3]
    posed_tails = np.einsum("bij,bj->bi", T[:, :3, :3], tails) + T[:, :3, 3]
    joints_world = template.joint_positions(posed_heads, posed_tails)
    yaw = _rotation([0, 0, 1], np.radians(part["pose"]["body_yaw_deg"]))
    pelvis = posed_heads[template.bone_index("pelvis")] * np.array([1, 1, 0])
    place = lambda p: (p - pelvis) @ yaw.T  # noqa: E731  person centred on the origin, feet on the floor
    posed, joints_world = place(posed), place(joints_world)

    # ---- camera placement: aim at mid-body, back off until the whole person fits both images
    cam = part["camera"]
    reported = burrus_calibration()
    mis = (Misregistration(real["misregistration"]["shift_px"], real["misregistration"]["scale"],
                           tuple(real["misregistration"]["translation_error"]))
           if "misregistration" in real else params.misregistration)
    true_cal = true_calibration(reported, mis)
    distance = cam["distance_m"]
    for _ in range(30):
        mid = 0.5 * part["stature_m"]
        pitch = np.degrees(np.arctan2(cam["height_m"] - mid, distance)) + cam["pitch_jitter_deg"]
        placement = CameraPlacement(position=(cam["lateral_m"], -distance, cam["height_m"]), pitch_deg=float(pitch),
                                    yaw_deg=cam["yaw_deg"])
        p_depth = template_to_camera(posed, placement)
        p_color = p_depth @ true_cal.rotation.T + true_cal.translation
        ok = True
        for pts, k in ((p_depth, true_cal.depth), (p_color, true_cal.color)):
            xy = project(pts, k)
            if xy[:, 0].min() < 12 or xy[:, 1].min() < 12 or xy[:, 0].max() > k.width - 13 \
                    or xy[:, 1].max() > k.height - 13:
                ok = False
        if ok or not fit_in_frame:
            break
        distance += 0.05
    part["camera"]["distance_used_m"] = float(distance)
    part["camera"]["placement"] = {"position": list(placement.position), "pitch_deg": placement.pitch_deg,
                                   "yaw_deg": placement.yaw_deg, "roll_deg": placement.roll_deg}
    r_cam = camera_rotation(placement)

    # ---- color: supersampled render, Lambert shading over a photograph
    s = params.supersample
    xy_c = project(p_color, true_cal.color)
    rc = rasterize(xy_c, p_color[:, 2], tris, width=W, height=H, supersample=s)
    hit = rc.covered
    rest_at = rc.interpolate(rest)[hit]
    corner = rc.triangles[rc.triangle[hit], np.argmax(rc.barycentric[hit], axis=1)]
    albedo_s = _albedo(region[corner], rest_at, part["clothing"], rng)
    n_cam = vertex_normals(p_color, tris)
    n_s = rc.interpolate(n_cam)[hit]
    n_s /= np.maximum(np.linalg.norm(n_s, axis=1, keepdims=True), 1e-9)
    view = -rc.interpolate(p_color)[hit]
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    n_s = np.where(((n_s * view).sum(axis=1) < 0)[:, None], -n_s, n_s)
    lighting = real.get("lighting")
    light = np.array([0.3, -0.6, -0.75]) if lighting is None else np.asarray(lighting["direction"])
    light /= np.linalg.norm(light)
    if lighting is None:
        shade = 0.5 + 0.5 * np.clip(n_s @ light, 0, 1)
    else:
        light = r_cam @ light  # the light's direction is given in the room (template axes)
        shade = lighting["ambient"] + lighting["key"] * np.clip(n_s @ light, 0, 1)
    shaded = np.zeros(hit.shape + (3,))
    shaded[hit] = albedo_s * shade[:, None]
    albedo_full = np.zeros(hit.shape + (3,))
    albedo_full[hit] = albedo_s
    if params.pixel_filter_px > 0:
        def to_pixels(v):
            return filter_downsample(v, s, params.pixel_filter_px)
    else:
        to_pixels = rc.downsample
    alpha = to_pixels(hit.astype(np.float64))
    alpha = np.where(alpha > 1 - 1e-9, 1.0, np.where(alpha < 1e-9, 0.0, alpha))
    fg_sum = to_pixels(shaded)  # filtered over samples, uncovered counted as 0
    if lighting is not None:
        fg_sum = fg_sum * np.asarray(lighting["tint"])
    bg = background(rng, W, H)
    if bg.shape != (H, W, 3) or bg.dtype != np.uint8:
        raise HumanModelError(f"background provider returned {bg.shape} {bg.dtype}; expected ({H}, {W}, 3) uint8")
    # Colours close to the person's next to them: a patch like the trousers beside a leg, one like the shirt.
    ys, xs = np.nonzero(alpha > 0)
    bg = _lookalike_patch(bg, rng, part["clothing"]["trousers"], (xs.max() + rng.integers(3, 25), ys.max() - 160),
                          (rng.integers(40, 90), rng.integers(60, 140)))
    bg = _lookalike_patch(bg, rng, part["clothing"]["shirt"], (xs.min() - rng.integers(60, 110), ys.min() + 80),
                          (rng.integers(40, 80), rng.integers(50, 110)))
    if lighting is not None:
        bg = relight_background(bg, lighting)
    if "lookalike" in real:
        j_col = project(template_to_camera(joints_world, placement) @ true_cal.rotation.T + true_cal.translation,
                        true_cal.color)
        ix = {n: JOINT_NAMES.index(n) for n in ("HandLeft", "HandRight", "ShoulderLeft", "ElbowLeft",
                                                  "ShoulderRight", "ElbowRight")}
        hands_xy = j_col[[ix["HandLeft"], ix["HandRight"]]]
        arms_xy = 0.5 * (j_col[[ix["ShoulderLeft"], ix["ShoulderRight"]]] + j_col[[ix["ElbowLeft"], ix["ElbowRight"]]])
        bg = paint_lookalikes(bg, real["lookalike"], part["clothing"], hands_xy, arms_xy)
    color = fg_sum + (1.0 - alpha)[..., None] * bg.astype(np.float64)
    color += rng.normal(0, params.color_noise, color.shape)
    color = np.clip(np.round(color), 0, 255).astype(np.uint8)
    with np.errstate(invalid="ignore", divide="ignore"):
        surface = to_pixels(albedo_full) / alpha[..., None]
    surface_color = np.where(alpha[..., None] > 0, np.clip(np.round(surface), 0, 255), 0).astype(np.uint8)

    # ---- depth: person over a wall and the floor, Kinect-like noise, edge holes, 1 mm steps
    kd = true_cal.depth
    rd = rasterize(project(p_depth, kd), p_depth[:, 2], tris, width=W, height=H, supersample=1)
    person_px = rd.covered
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(xx - kd.cx) / kd.fx, (yy - kd.cy) / kd.fy, np.ones_like(xx)], axis=-1)
    rays_w = rays @ r_cam  # camera -> template axes (r_cam maps template -> camera)
    origin = np.asarray(placement.position)
    wall_y = cam["wall_behind_m"]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = (wall_y - origin[1]) / rays_w[..., 1]
        t_floor = -origin[2] / rays_w[..., 2]
    t_wall = np.where(t_wall > 0, t_wall, np.inf)
    t_floor = np.where(t_floor > 0, t_floor, np.inf)
    z_bg = np.minimum(t_wall, t_floor)  # rays have camera z = 1, so t is the camera depth
    z_true = np.where(person_px, rd.depth, z_bg)
    if "depth_model" in real:
        depth = sensor_depth(z_true, person_px, real["depth_model"], np.random.default_rng([int(seed), STREAM, 1]),
                             fx=kd.fx)
    z = z_true + rng.normal(0, 1, z_true.shape) * params.depth_noise_mm_at_1m * 1e-3 * z_true ** 2  # sigma ~ z^2
    depth_mm = np.round(z * 1000.0)
    valid = np.isfinite(depth_mm) & (depth_mm > 400) & (depth_mm < 8000)
    zf = np.where(np.isfinite(z_true), z_true, 10.0).astype(np.float32)
    jump = (cv2.dilate(zf, np.ones((3, 3), np.uint8)) - cv2.erode(zf, np.ones((3, 3), np.uint8))) > 0.1
    band = cv2.dilate(jump.astype(np.uint8), np.ones((params.edge_hole_band_px,) * 2, np.uint8)).astype(bool)
    holes = band & (rng.random(z.shape) < params.edge_hole_rate)
    if "depth_model" not in real:
        depth = np.where(valid & ~holes, depth_mm, 0).astype(np.uint16)
    body_index = _ragged(person_px, rng, params.mask_ragged_px) & (depth > 0)

    # ---- skeleton and face
    joints_depth = template_to_camera(joints_world, placement)
    noisy = joints_depth + rng.normal(0, part["joint_noise_sigma_m"], joints_depth.shape)
    joints = Joints(positions=noisy, states=np.full(len(JOINT_NAMES), TRACKED, np.int8))
    head_w = template.weight_matrix()[:, template.bone_index("head")] >= 0.5
    head_centre = template_to_camera(posed[head_w].mean(axis=0, keepdims=True), placement)[0]
    scale = float(np.ptp(shaped[head_w, 2]) / np.ptp(template.vertices[head_w, 2]))
    # Head orientation relative to squarely facing a level camera (Rz(roll) Ry(yaw) Rx(pitch)).
    from .simulation.kinect import LEVEL_VIEW
    m = r_cam @ yaw @ LEVEL_VIEW.T
    face = Face(position=head_centre + rng.normal(0, 0.005, 3), scale=scale * float(np.exp(rng.normal(0, 0.02))),
                rotation=_euler_pitch_yaw_roll(m) + rng.normal(0, 1.5, 3))

    device = {"kinect_v2": "simulator-kinect-v2", "azure": "simulator-azure"}.get(real.get("depth_model"),
                                                                                   "simulator-kinect-v1")
    capture = Capture(color=color, depth=depth, body_index=body_index, joints=joints, calibration=reported,
                      face=face if real["face_tracked"] else None,
                      timestamps={"color": 0.0, "depth": 0.0, "skeleton": 0.0}, device=device, source="")

    # ---- ground truth
    contour = iso_contour(alpha, level=0.5)
    j_color = project(joints_depth @ true_cal.rotation.T + true_cal.translation, true_cal.color)
    contour = start_at_head(contour, j_color[JOINT_NAMES.index("Head")])
    try:
        corners = corner_points(contour, {n: j_color[JOINT_NAMES.index(n)] for n in
                                          ("HandLeft", "FootLeft", "FootRight", "HandRight")})
    except HumanModelError as err:
        if fit_in_frame and pose_targets is None:
            raise
        corners = {}  # a must-refuse capture (hands on the body, cut off): no armpits or crotch to mark
        part["corners_missing"] = str(err)
    part["height_m"] = float(np.ptp(posed[:, 2]))
    part["calibration_true"] = _calibration_json(true_cal)
    part["calibration_reported"] = _calibration_json(reported)
    part["misregistration"] = dataclasses.asdict(mis)
    part["noise"] = {"depth_sigma_mm": f"{params.depth_noise_mm_at_1m} * (z / 1 m)^2",
                     "edge_hole_band_px": params.edge_hole_band_px, "edge_hole_rate": params.edge_hole_rate,
                     "mask_ragged_px": params.mask_ragged_px, "color_noise": params.color_noise,
                     "depth_quantisation_mm": 1}
    part["supersample"] = s
    part["pixel_filter_px"] = params.pixel_filter_px
    truth = Truth(alpha=alpha.astype(np.float32), contour=contour, vertices_camera=p_color,
                  joints=joints_depth, surface_color=surface_color, corners=corners, participant=part)
    return capture, truth


# --------------------------------------------------------------------------------------------------
# on disk


def write_participant(folder, capture: Capture, truth: Truth, *, overwrite: bool = False,
                      compact: bool = False) -> pathlib.Path:
    """Write a capture folder (``capture.save_capture``) with its ``truth/`` folder inside.

    With ``compact=True`` (the committed sample) the alpha is stored as
    ``truth/alpha.png``, 16-bit, ``round(alpha * 65535)``, instead of
    ``alpha.npy``; :func:`load_truth` snaps it back to the exact multiples of
    ``1 / supersample**2`` the renderer produces, so both read identically.

    Returns
    -------
    pathlib.Path
        The capture folder.
    """
    folder = pathlib.Path(folder)
    save_capture(capture, folder, overwrite=overwrite)
    t = folder / TRUTH_FOLDER
    t.mkdir()
    if compact:
        ok, buf = cv2.imencode(".png", np.round(truth.alpha.astype(np.float64) * 65535).astype(np.uint16))
        if not ok:
            raise HumanModelError(f"{t}: could not encode alpha.png")
        (t / "alpha.png").write_bytes(buf.tobytes())
    else:
        np.save(t / "alpha.npy", truth.alpha.astype(np.float32), allow_pickle=False)
    np.save(t / "contour.npy", truth.contour.astype(np.float64), allow_pickle=False)
    np.save(t / "vertices_camera.npy", truth.vertices_camera.astype(np.float64), allow_pickle=False)
    np.save(t / "joints.npy", truth.joints.astype(np.float64), allow_pickle=False)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(truth.surface_color, cv2.COLOR_RGB2BGR))
    if not ok:
        raise HumanModelError(f"{t}: could not encode surface_color.png")
    (t / "surface_color.png").write_bytes(buf.tobytes())
    (t / "corners.json").write_text(json.dumps(truth.corners, indent=2) + "\n")
    (t / "participant.json").write_text(json.dumps(truth.participant, indent=2) + "\n")
    return folder


def load_truth(folder) -> Truth:
    """Read the ``truth/`` folder of a simulated capture folder (or the ``truth`` folder itself)."""
    folder = pathlib.Path(folder)
    t = folder if (folder / "participant.json").is_file() else folder / TRUTH_FOLDER
    if not (t / "participant.json").is_file():
        raise HumanModelError(f"{folder}: no simulator ground truth (expected {TRUTH_FOLDER}/participant.json)")
    try:
        arrays = {n: np.load(t / f"{n}.npy", allow_pickle=False)
                  for n in ("contour", "vertices_camera", "joints")}
        participant = json.loads((t / "participant.json").read_text())
        if (t / "alpha.npy").is_file():
            arrays["alpha"] = np.load(t / "alpha.npy", allow_pickle=False)
        else:
            coded = cv2.imread(str(t / "alpha.png"), cv2.IMREAD_UNCHANGED)
            if coded is None or coded.dtype != np.uint16:
                raise HumanModelError(f"{t}: expected alpha.npy or a 16-bit alpha.png")
            levels = int(participant.get("supersample", 1)) ** 2
            arrays["alpha"] = (np.round(coded / 65535.0 * levels) / levels).astype(np.float32)
        raw = cv2.imread(str(t / "surface_color.png"), cv2.IMREAD_COLOR)
        if raw is None:
            raise HumanModelError(f"{t / 'surface_color.png'}: missing or not an image")
        corners = json.loads((t / "corners.json").read_text())
    except (OSError, ValueError) as err:
        raise HumanModelError(f"{t}: unreadable ground truth ({err})") from None
    return Truth(surface_color=cv2.cvtColor(raw, cv2.COLOR_BGR2RGB), corners=corners, participant=participant,
                 **arrays)


def load_participant(folder) -> tuple[Capture, Truth]:
    """A simulated capture folder and its ground truth."""
    return load_capture(folder), load_truth(folder)


def simulate_population(seed: int, count: int, *, params: SimulatorParams = SimulatorParams(),
                        background: Optional[BackgroundProvider] = None, targets: Optional[TargetSource] = None,
                        template: Optional[Template] = None) -> list[tuple[Capture, Truth]]:
    """``count`` participants from the seeds of :func:`participant_seeds`."""
    template = load_template() if template is None else template
    return [simulate_participant(s, params=params, background=background, targets=targets, template=template,
                                 stratum=st)
            for s, st in zip(participant_seeds(seed, count), population_strata(seed, count, params))]


def measure_misregistration(capture: Capture, truth: Truth) -> dict:
    """How far the body mask, mapped to color with the reported calibration, lands from the true silhouette.

    Every body-mask depth pixel is mapped to the color image with the
    capture's (reported) calibration and the SDK-style mapping
    (``simulation.kinect.depth_to_color_pixels``). Per color row, the
    leftmost and rightmost mapped columns are compared with the leftmost and
    rightmost columns of the true silhouette (``alpha >= 0.5``).

    Returns
    -------
    dict
        ``left_px``, ``right_px``: median column offset (mapped - true) of the
        left and right outer edges (positive = shifted right, as in Fig. 5.4);
        ``rows``: rows compared.
    """
    from .simulation.kinect import depth_to_color_pixels

    uv = depth_to_color_pixels(np.where(capture.body_index, capture.depth, 0).astype(np.uint16),
                               capture.calibration)
    pts = uv[capture.body_index & (capture.depth > 0)]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    H, W = truth.alpha.shape
    rows = np.clip(np.round(pts[:, 1]).astype(int), 0, H - 1)
    lo = np.full(H, np.inf)
    hi = np.full(H, -np.inf)
    np.minimum.at(lo, rows, pts[:, 0])
    np.maximum.at(hi, rows, pts[:, 0])
    fg = truth.alpha >= 0.5
    has = fg.any(axis=1)
    cols = np.arange(W)
    t_lo = np.where(has, np.where(fg, cols, W).min(axis=1), np.nan)
    t_hi = np.where(has, np.where(fg, cols, -1).max(axis=1), np.nan)
    ok = has & np.isfinite(lo) & np.isfinite(hi)
    return {"left_px": float(np.median(lo[ok] - t_lo[ok])), "right_px": float(np.median(hi[ok] - t_hi[ok])),
            "rows": int(ok.sum())}


def rendering_calibration(truth: Truth) -> Calibration:
    """The calibration the simulator really rendered with (the capture reports a slightly wrong one)."""
    d = truth.participant["calibration_true"]

    def k(i):
        return Intrinsics(fx=i["fx"], fy=i["fy"], cx=i["cx"], cy=i["cy"], width=i["width"], height=i["height"],
                          distortion=tuple(i["distortion"]))

    return Calibration(color=k(d["color"]), depth=k(d["depth"]), rotation=np.asarray(d["rotation"], np.float64),
                       translation=np.asarray(d["translation"], np.float64))


def as_reported_camera(points_color: np.ndarray, truth: Truth, capture: Capture) -> np.ndarray:
    """True color-camera points as the pipeline sees them: same pixel and depth under the reported camera.

    The pipeline reads the image with the capture's (reported) color
    intrinsics; the simulator rendered it with the true ones (the
    misregistration of Fig. 5.4). A model that fits the image therefore sits,
    in 3D, where the reported camera puts those pixels. Comparing a model
    with the truth in 3D maps each true point to that place, so the error
    measures shape and rig, not the deliberate calibration error.

    Parameters
    ----------
    points_color : (N, 3) float64
        Points in the TRUE color camera frame (e.g. ``truth.vertices_camera``).
    """
    p = np.asarray(points_color, np.float64)
    uv = p @ rendering_calibration(truth).color.matrix().T
    ray = (uv / uv[:, 2:3]) @ np.linalg.inv(capture.calibration.color.matrix()).T
    return ray * p[:, 2:3]


def true_joints_as_reported(truth: Truth, capture: Capture) -> np.ndarray:
    """(20, 3) true joints in the reported color camera frame (see :func:`as_reported_camera`)."""
    cal = rendering_calibration(truth)
    color = np.asarray(truth.joints) @ cal.rotation.T + cal.translation
    return as_reported_camera(color, truth, capture)
