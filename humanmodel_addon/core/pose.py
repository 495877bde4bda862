"""Pose matching: is the tracked participant standing in the template's initial pose? (§5.2.2)

"Before running the MR system, we pre-compute the angle range of each tracked
bone by fitting it to the initial pose. When we start the system, the Kinect
tracks the participant in the scene and compares his/her tracked bones to the
pre-computed angles" (dissertation §5.2.2). :func:`pose_ranges` is the
pre-computation, :func:`match_pose` the comparison.

What is compared
----------------
Each tracked bone is a pair of Kinect joints (shoulder→elbow, elbow→wrist,
hip→knee, knee→ankle on both sides, and hip centre→shoulder centre for the
trunk). Its angle is measured in the *frontal plane* of an upright frame,
because the contour stages (§5.2-§5.3) see the person from the front: a bone
turned toward the camera changes nothing there, one swung sideways changes
the silhouette. The angle is the template metadata's ``abduction_deg``: from
straight down (straight up for the trunk), positive away from the midline.

Frames
------
Joints arrive in the depth camera frame (OpenCV: x right, y down, z forward).
:func:`camera_to_upright` turns them into the template's axes (metres, Z up,
facing -Y, the person's left on +X): a person facing the camera has their left
on the image's right, so camera +x is template +X, camera +y (down) is
template -Z and camera +z (away from the sensor) is template +Y. A camera
pitched down by ``pitch_deg`` (the Kinect's tilt, from its accelerometer) is
undone first, so "down" is the direction of gravity.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from .capture import NOT_TRACKED, TRACKED, Joints
from .errors import HumanModelError
from .skeleton import JOINT_NAMES

#: The tracked bones: name -> (start joint, end joint, side). Side +1 = the
#: person's left (template +X), -1 = right, 0 = on the midline (the trunk,
#: whose angle is measured from straight up, positive toward the person's left).
TRACKED_BONES = {
    "upperarm_l": ("ShoulderLeft", "ElbowLeft", 1),
    "lowerarm_l": ("ElbowLeft", "WristLeft", 1),
    "upperarm_r": ("ShoulderRight", "ElbowRight", -1),
    "lowerarm_r": ("ElbowRight", "WristRight", -1),
    "thigh_l": ("HipLeft", "KneeLeft", 1),
    "calf_l": ("KneeLeft", "AnkleLeft", 1),
    "thigh_r": ("HipRight", "KneeRight", -1),
    "calf_r": ("KneeRight", "AnkleRight", -1),
    "spine": ("HipCenter", "ShoulderCenter", 0),
}

#: Template axes from the OpenCV camera axes of a level camera facing the person
#: (the transpose of the simulator's ``LEVEL_VIEW``): X = x, Y = z, Z = -y.
_UPRIGHT_FROM_LEVEL_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclasses.dataclass(frozen=True)
class PoseParams:
    """Settings of the pose matcher.

    Attributes
    ----------
    tolerance_deg : float
        Half-width of each bone's accepted range around the initial pose's
        angle, for the participant's own version of the pose (the dissertation
        gives no number; the simulator varies the pose by up to 6°).
    joint_error_m : float
        Typical error of a tracked joint position (metres). Each bone's range
        is widened by the angle such an error at both ends subtends over the
        bone's frontal length, ``atan(sqrt(2) joint_error_m / length)``: about
        14° for a forearm, 10° for an upper arm, 6° for a thigh (3 cm: the simulator's largest joint noise). Arms swinging
        through the pose still match only briefly; the capture session's
        hold and stillness test reject them.
    bones : tuple of str
        Which :data:`TRACKED_BONES` are compared.
    min_frontal_fraction : float
        A bone whose projection on the frontal plane is shorter than this
        fraction of its 3D length points at the camera; its frontal angle is
        meaningless and the bone does not match.
    accept_inferred : bool
        Accept joints the tracker only inferred (occluded); ``False`` demands
        ``TRACKED`` for every joint of every compared bone.
    """

    tolerance_deg: float = 15.0
    joint_error_m: float = 0.03
    bones: tuple = tuple(TRACKED_BONES)
    min_frontal_fraction: float = 0.3
    accept_inferred: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.tolerance_deg) and 0 < self.tolerance_deg <= 90):
            raise HumanModelError(f"pose tolerance must be in (0, 90] degrees, got {self.tolerance_deg!r}")
        if not (math.isfinite(self.joint_error_m) and 0 <= self.joint_error_m < 0.5):
            raise HumanModelError(f"joint_error_m must be in [0, 0.5) metres, got {self.joint_error_m!r}")
        unknown = [b for b in self.bones if b not in TRACKED_BONES]
        if unknown or not self.bones:
            raise HumanModelError(f"unknown tracked bones {unknown}; expected a non-empty subset of "
                                  f"{list(TRACKED_BONES)}")
        if not 0 <= self.min_frontal_fraction < 1:
            raise HumanModelError(f"min_frontal_fraction must be in [0, 1), got {self.min_frontal_fraction!r}")
        object.__setattr__(self, "bones", tuple(self.bones))


@dataclasses.dataclass(frozen=True)
class BoneRange:
    """The accepted frontal-plane angle of one tracked bone.

    Attributes
    ----------
    name : str
        A :data:`TRACKED_BONES` key.
    start, end : str
        Its joints (``skeleton.JOINT_NAMES`` entries).
    side : int
        +1 left, -1 right, 0 midline.
    center_deg : float
        The initial pose's angle (degrees from straight down, straight up for
        the trunk; positive away from the midline, toward the left for the trunk).
    tolerance_deg : float
        Accepted: ``|angle - center_deg| <= tolerance_deg`` (the pose tolerance
        plus this bone's allowance for joint error).
    """

    name: str
    start: str
    end: str
    side: int
    center_deg: float
    tolerance_deg: float

    @property
    def low_deg(self) -> float:
        return self.center_deg - self.tolerance_deg

    @property
    def high_deg(self) -> float:
        return self.center_deg + self.tolerance_deg


@dataclasses.dataclass(frozen=True)
class PoseMatch:
    """Result of :func:`match_pose`.

    Attributes
    ----------
    matched : bool
        Every compared bone is tracked and inside its range; a forearm is
        also inside when it is in line with its own upper arm within the
        range's tolerance (a straight elbow).
    angles : dict of str to float
        Measured frontal angle per bone, degrees (NaN when not measurable).
    errors : dict of str to float
        ``angle - center_deg`` per bone, degrees (NaN when not measurable).
    worst : str or None
        The bone furthest outside its range (or first unmeasurable one); None when matched.
    missing : tuple of str
        Joints needed but not tracked.
    message : str
        What to do, for the participant ("raise your left arm ..."); empty when matched.
    """

    matched: bool
    angles: dict
    errors: dict
    worst: Optional[str]
    missing: tuple
    message: str


def _rotation_x(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def camera_to_upright(points, *, pitch_deg: float = 0.0) -> np.ndarray:
    """Depth-camera-frame points (or vectors) to the upright template axes.

    Parameters
    ----------
    points : (N, 3) float
        Metres, depth camera frame, OpenCV axes (x right, y down, z forward).
    pitch_deg : float
        The camera's downward pitch (positive = looking down), e.g. minus the
        Kinect's upward tilt from :func:`devices.kinect_v1_usb.tilt_from_accel`.

    Returns
    -------
    (N, 3) float64
        Template axes: X = the person's left (image right), Y = away from the
        camera, Z = up. Only the orientation changes; the origin stays at the camera.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise HumanModelError(f"camera_to_upright: expected (N, 3) points, got shape {p.shape}")
    # A camera pitched down by a sees level-camera vectors rotated by Rx(a) (x right, y down: +a turns
    # the view direction toward +y); undo that, then swap to template axes.
    undo_pitch = _rotation_x(math.radians(pitch_deg)).T
    return p @ (_UPRIGHT_FROM_LEVEL_CAMERA @ undo_pitch).T


def upright_to_camera(points, *, pitch_deg: float = 0.0) -> np.ndarray:
    """Inverse of :func:`camera_to_upright`: upright template axes to the depth camera's OpenCV axes.

    Parameters
    ----------
    points : (N, 3) float
        Metres, template axes (X = the person's left, Y = away from the camera, Z = up),
        origin at the camera.
    pitch_deg : float
        Downward pitch of the camera.

    Returns
    -------
    (N, 3) float64
        Depth camera frame (x right, y down, z forward).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise HumanModelError(f"upright_to_camera: expected (N, 3) points, got shape {p.shape}")
    return p @ (_rotation_x(math.radians(pitch_deg)) @ _UPRIGHT_FROM_LEVEL_CAMERA.T).T


#: The joints each limb bone moves, from its start joint down the chain.
_CHAINS = {
    "upperarm_l": ("ElbowLeft", "WristLeft", "HandLeft"), "lowerarm_l": ("WristLeft", "HandLeft"),
    "upperarm_r": ("ElbowRight", "WristRight", "HandRight"), "lowerarm_r": ("WristRight", "HandRight"),
    "thigh_l": ("KneeLeft", "AnkleLeft", "FootLeft"), "calf_l": ("AnkleLeft", "FootLeft"),
    "thigh_r": ("KneeRight", "AnkleRight", "FootRight"), "calf_r": ("AnkleRight", "FootRight"),
}


def swing_limbs(joint_positions, swings: dict) -> np.ndarray:
    """Swing limbs sideways in the frontal plane (for scripted participants and tests).

    Parameters
    ----------
    joint_positions : (20, 3) float
        Upright template axes (Z up, left = +X), metres.
    swings : dict of str to float
        Limb bone name (``upperarm_l``, ``lowerarm_r``, ``thigh_l``, ...) to
        degrees of extra abduction (positive = away from the midline: raising
        an arm sideways). Each rotates the bone's joint chain about its start
        joint, about the front-back (Y) axis; applied from the trunk outward.

    Returns
    -------
    (20, 3) float64
        The moved joints; bone lengths are unchanged.
    """
    p = np.array(joint_positions, dtype=np.float64)
    order = [b for b in ("upperarm_l", "upperarm_r", "thigh_l", "thigh_r", "lowerarm_l", "lowerarm_r",
                         "calf_l", "calf_r") if b in swings]
    unknown = set(swings) - set(_CHAINS)
    if unknown:
        raise HumanModelError(f"swing_limbs: unknown limbs {sorted(unknown)}; expected some of {sorted(_CHAINS)}")
    for bone in order:
        start, _, side = TRACKED_BONES[bone]
        a = math.radians(swings[bone]) * side
        # About +Y a positive angle turns -Z (down) toward -X; away from the midline on the left is +X.
        c, s = math.cos(-a), math.sin(-a)
        rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        pivot = p[JOINT_NAMES.index(start)]
        idx = [JOINT_NAMES.index(j) for j in _CHAINS[bone]]
        p[idx] = (p[idx] - pivot) @ rot.T + pivot
    return p


def frontal_angles(joint_positions, *, bones=tuple(TRACKED_BONES), upright: bool = True,
                   min_frontal_fraction: float = 0.0) -> dict:
    """Frontal-plane angle of each tracked bone.

    Parameters
    ----------
    joint_positions : (20, 3) float
        Joints on the common set (``skeleton.JOINT_NAMES``), metres, in the
        upright template axes (``upright=True``: Z up, left = +X) — use
        :func:`camera_to_upright` on camera-frame joints first.
    bones : sequence of str
        :data:`TRACKED_BONES` keys.
    upright : bool
        Must be True; present so a caller passing camera-frame joints by
        mistake has to say so (``False`` raises).
    min_frontal_fraction : float
        Bones whose frontal projection is shorter than this fraction of their
        length get NaN.

    Returns
    -------
    dict of str to float
        Degrees: from straight down for limbs (positive away from the
        midline), from straight up for the trunk (positive toward the
        person's left). NaN for a zero-length, non-finite or foreshortened bone.
    """
    if not upright:
        raise HumanModelError("frontal_angles needs joints in the upright template axes; "
                              "convert camera-frame joints with camera_to_upright()")
    p = np.asarray(joint_positions, dtype=np.float64)
    if p.shape != (len(JOINT_NAMES), 3):
        raise HumanModelError(f"frontal_angles: expected ({len(JOINT_NAMES)}, 3) joints, got {p.shape}")
    out = {}
    for name in bones:
        start, end, side = TRACKED_BONES[name]
        d = p[JOINT_NAMES.index(end)] - p[JOINT_NAMES.index(start)]
        length = float(np.linalg.norm(d))
        frontal = math.hypot(d[0], d[2])
        if not math.isfinite(length) or length == 0.0 or frontal < min_frontal_fraction * length:
            out[name] = math.nan
        elif side == 0:
            out[name] = math.degrees(math.atan2(d[0], d[2]))  # from up, toward +X
        else:
            out[name] = math.degrees(math.atan2(side * d[0], -d[2]))  # from down, away from the midline
    return out


def pose_ranges(template_joints, *, params: PoseParams = PoseParams()) -> tuple:
    """Pre-compute the accepted angle range of each tracked bone from the initial pose (§5.2.2).

    Parameters
    ----------
    template_joints : (20, 3) float
        The template's joints in its initial pose (``Template.joint_positions()``),
        metres, template frame (Z up, facing -Y, left on +X).
    params : PoseParams

    Returns
    -------
    tuple of BoneRange
        One per ``params.bones``, in that order.
    """
    p = np.asarray(template_joints, dtype=np.float64)
    angles = frontal_angles(p, bones=params.bones)
    bad = [n for n, a in angles.items() if not math.isfinite(a)]
    if bad:
        raise HumanModelError(f"the template's initial pose has degenerate bones {bad}: expected 20 distinct, "
                              "finite joints")
    out = []
    for n in params.bones:
        start, end, side = TRACKED_BONES[n]
        d = p[JOINT_NAMES.index(end)] - p[JOINT_NAMES.index(start)]
        frontal = math.hypot(d[0], d[2])
        allowance = math.degrees(math.atan2(math.sqrt(2.0) * params.joint_error_m, frontal))
        out.append(BoneRange(name=n, start=start, end=end, side=side, center_deg=angles[n],
                             tolerance_deg=float(params.tolerance_deg) + allowance))
    return tuple(out)


def template_pose_ranges(template, *, params: PoseParams = PoseParams()) -> tuple:
    """:func:`pose_ranges` of a :class:`template.Template`'s rest (initial) pose."""
    return pose_ranges(template.joint_positions(), params=params)


#: Forearm -> its upper arm: a forearm matches the template's forearm angle or, a straight elbow, its own
#: upper arm's (people told to hold the template's pose keep their elbows anywhere from straight to its bend).
_STRAIGHT_ELBOW = {"lowerarm_l": "upperarm_l", "lowerarm_r": "upperarm_r"}

#: Bones whose excess over their range is this close to the worst count as equally wrong (degrees).
_TIE_DEG = 2.0

_LIMB_WORDS = {"upperarm": "arm", "lowerarm": "forearm", "thigh": "leg", "calf": "lower leg"}


def _bone_words(name: str) -> str:
    """A tracked bone in the participant's words: "your left forearm", "your trunk"."""
    start, end, side = TRACKED_BONES[name]
    if side == 0:
        return "your trunk"
    return f"your {'left' if side > 0 else 'right'} {_LIMB_WORDS[name.rsplit('_', 1)[0]]}"


def _hint(r: BoneRange, error: float) -> str:
    if r.side == 0:
        lean = "left" if error > 0 else "right"  # positive = trunk leaning toward the person's left
        return f"stand upright: your trunk leans {abs(error):.0f}° to your {lean}"
    side = "left" if r.side > 0 else "right"
    part, _ = r.name.rsplit("_", 1)
    word = _LIMB_WORDS[part]
    if part in ("upperarm", "lowerarm"):
        verb = "lower" if error > 0 else "raise"
    else:
        verb = "bring in" if error > 0 else "move out"
    return (f"{verb} your {side} {word} by about {abs(error):.0f}° (it is {r.center_deg + error:.0f}° out from "
            f"straight down; the template's pose allows {r.low_deg:.0f}-{r.high_deg:.0f}°)")


def match_pose(joints: Optional[Joints], ranges, *, params: PoseParams = PoseParams(),
               pitch_deg: float = 0.0) -> PoseMatch:
    """Compare a tracked skeleton with the pre-computed ranges (§5.2.2).

    Parameters
    ----------
    joints : Joints or None
        The tracked skeleton, depth camera frame (x right, y down, z forward);
        None = nobody tracked.
    ranges : sequence of BoneRange
        From :func:`pose_ranges`.
    params : PoseParams
        Only ``min_frontal_fraction`` and ``accept_inferred`` are used here
        (the tolerance is already in ``ranges``).
    pitch_deg : float
        Downward pitch of the camera (see :func:`camera_to_upright`).

    Returns
    -------
    PoseMatch
    """
    names = tuple(r.name for r in ranges)
    nan = {n: math.nan for n in names}
    if not names:
        raise HumanModelError("match_pose: no bone ranges given; compute them with pose_ranges()")
    if joints is None:
        return PoseMatch(False, dict(nan), dict(nan), names[0], (), "nobody is tracked: step in front of the camera")
    ok_state = joints.states >= (1 if params.accept_inferred else TRACKED)
    needed = []
    for r in ranges:
        for j in (r.start, r.end):
            if j not in needed:
                needed.append(j)
    missing = tuple(j for j in needed if not ok_state[JOINT_NAMES.index(j)]
                    or not np.all(np.isfinite(joints.position(j))))
    positions = np.where(np.isfinite(joints.positions), joints.positions, 0.0)
    angles = frontal_angles(camera_to_upright(positions, pitch_deg=pitch_deg), bones=names,
                            min_frontal_fraction=params.min_frontal_fraction)
    errors, excess = {}, {}
    for r in ranges:
        if r.start in missing or r.end in missing:
            angles[r.name] = math.nan
    for r in ranges:
        a = angles[r.name]
        errors[r.name] = a - r.center_deg
        off = abs(errors[r.name])
        upper = angles.get(_STRAIGHT_ELBOW.get(r.name), math.nan)
        if math.isfinite(upper):
            # A straight elbow is accepted too: the forearm in line with the person's own upper arm
            # (the reshaping's repose, or its fit of the outline, takes the difference in bend out).
            off = min(off, abs(a - upper))
        excess[r.name] = math.inf if not math.isfinite(a) else off - r.tolerance_deg
    worst_excess = max(excess.values())
    # A swung upper arm carries the forearm with it: name the first bone (trunk outward) within
    # _TIE_DEG of the worst, so the hint says "arm" rather than "forearm".
    worst = next(n for n in names if excess[n] >= worst_excess - _TIE_DEG)
    if worst_excess <= 0:
        return PoseMatch(True, angles, errors, None, missing, "")
    if missing:
        states = {j: ("not tracked" if joints.state(j) == NOT_TRACKED else "only inferred") for j in missing}
        message = "cannot see " + ", ".join(f"{j} ({s})" for j, s in states.items()) + \
                  ": step fully into view, facing the camera"
    elif not math.isfinite(angles[worst]):
        message = f"{_bone_words(worst)} points at the camera: hold it sideways as the template shows"
    else:
        by_name = {r.name: r for r in ranges}
        # Every other limb out of its range too, worst first, so a refused capture says all that is wrong in one
        # message (a forearm carried off by its own upper arm is not named apart).
        listed = {worst}
        others = []
        for n in sorted(names, key=lambda n: -excess[n]):
            if n in listed or excess[n] <= 0 or not math.isfinite(angles[n]) or _STRAIGHT_ELBOW.get(n) in listed:
                continue
            listed.add(n)
            others.append(_hint(by_name[n], errors[n]))
        message = "; ".join([_hint(by_name[worst], errors[worst])] + [f"also {h}" for h in others])
    return PoseMatch(False, angles, errors, worst, missing, message)
