"""Joints from the body mask and depth alone, for devices without a skeleton tracker (issue 11).

Open Kinect drivers (libfreenect, a plain RGB-D camera, a recording without
skeleton) give depth and, at best, a body mask, but no Microsoft skeleton. The
pipeline needs the 20 common joints only to pose and place the template for a
person who stands in the template's initial pose (§5.2.2), so they can be
estimated from the template itself: the person's shape is the template's
joint layout, scaled to the measured stature, with each limb turned to lie
along the limb seen in the mask.

Method
------
1. **Cloud.** The largest connected part of ``body_index & depth > 0`` is
   back-projected with the depth intrinsics into metres, depth camera frame;
   pixels far behind or in front of the body (a ragged mask edge over the
   wall) are dropped by their distance from the median depth.
2. **Upright frame.** The cloud's first principal axis is the person's
   vertical (a person in the A-pose is much taller than wide); the camera's x
   axis made orthogonal to it is the person's left; together they give the
   template's axes (X left, Y away from the camera, Z up, as
   :func:`pose.camera_to_upright`). A vertical more than ``max_tilt_deg`` from
   the image's vertical is refused.
3. **Global fit.** Stature = top of the head to the lowest point; the
   template's joints are scaled by stature / template height, the feet put on
   the lowest point and the midline on the median lateral position of the
   trunk band; the pelvis joints are moved to the measured crotch height
   (the top of the gap between the legs), which proportions vary more than
   stature does.
4. **Limbs in the frontal plane.** Each frontal point (X, Z) goes to the
   nearest capsule of a bone of the current skeleton (distance to the
   segment minus the capsule's radius). Per limb, a line is fitted to the
   points of the upper bone and one to the points of the lower bone and
   extremity; the extremity (fingertips, the leg's lowest point) fixes the
   hand (or ankle and foot) by the template's distances from the tip, and
   the elbow (knee) is the template's elbow carried by the similarity that
   maps the template's shoulder-wrist (hip-ankle) chord onto the measured
   one, snapped onto the two fitted lines. Shoulders, hips and the trunk
   joints stay where the scaled template puts them, moved with the midline.
   Assignment and fitting alternate ``iterations`` times.
5. **Depth.** A joint lies inside the body: its depth is the median depth of
   the cloud within ``depth_radius_m`` (frontal distance) of it (for the
   arms, which slope toward the camera, a plane fitted there instead; the
   ankles are read on the calf just above, away from the foot) plus the
   template's offset from its own visible front surface at that joint (a
   front-view depth buffer of the template vertices, read the same way), scaled.

States: ``TRACKED`` for joints found from the mask's geometry (head,
elbows, wrists, hands, knees, ankles, feet), ``INFERRED`` for joints placed by
proportion (hip centre, spine, shoulder centre, shoulders, hips).

The person is taken to be near the initial pose, facing the camera. A limb
whose fitted frontal angle differs from the initial pose's by more than
``max_angle_deviation_deg`` (an arm held against the trunk, a raised arm),
or too few pixels of a limb, raises :class:`HumanModelError`.
"""
from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from .camera import back_project
from .capture import INFERRED, TRACKED, Capture, Joints
from .errors import HumanModelError
from .skeleton import JOINT_NAMES
from .template import Template, load_template

_J = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Capsules of the frontal body model: name -> (start joint, end joint, radius as a fraction of the
#: template's stature). The radii are the template's limb half-widths seen from the front; the
#: hand and head capsules run past their end joints to the fingertips and the top of the head
#: (see :func:`_template_model`).
_CAPSULES = (
    ("trunk", "HipCenter", "ShoulderCenter", 0.085),
    ("head", "ShoulderCenter", "Head", 0.05),
    ("upperarm_l", "ShoulderLeft", "ElbowLeft", 0.026),
    ("forearm_l", "ElbowLeft", "WristLeft", 0.021),
    ("hand_l", "WristLeft", "HandLeft", 0.024),
    ("upperarm_r", "ShoulderRight", "ElbowRight", 0.026),
    ("forearm_r", "ElbowRight", "WristRight", 0.021),
    ("hand_r", "WristRight", "HandRight", 0.024),
    ("thigh_l", "HipLeft", "KneeLeft", 0.045),
    ("calf_l", "KneeLeft", "AnkleLeft", 0.03),
    ("foot_l", "AnkleLeft", "FootLeft", 0.03),
    ("thigh_r", "HipRight", "KneeRight", 0.045),
    ("calf_r", "KneeRight", "AnkleRight", 0.03),
    ("foot_r", "AnkleRight", "FootRight", 0.03),
)
_CAPSULE_INDEX = {c[0]: i for i, c in enumerate(_CAPSULES)}

#: Where a joint's depth is read when not at the joint itself: joint -> (neighbour, fraction of the way
#: toward it, frontal). The ankles are read on the calf, above the foot, whose top the camera sees from
#: above (a frontal view of the template does not), so the foot would pull the reading toward the camera.
_DEPTH_ANCHORS = {"AnkleLeft": ("KneeLeft", 0.3), "AnkleRight": ("KneeRight", 0.3)}

#: Half-width of the midline strip searched for the crotch, as a fraction of the stature.
CROTCH_STRIP = 0.012

#: Joints whose depth is read with a fitted plane (the arms, which slope toward the camera); the
#: others use the median depth around them (a plane over the crotch or the belly extrapolates badly).
_PLANE_JOINTS = frozenset(f"{n}{side}" for n in ("Elbow", "Wrist", "Hand") for side in ("Left", "Right"))

#: Joints placed from the mask's geometry (the rest are placed by the template's proportions).
GEOMETRY_JOINTS = ("Head", "ElbowLeft", "WristLeft", "HandLeft", "ElbowRight", "WristRight", "HandRight",
                   "KneeLeft", "AnkleLeft", "FootLeft", "KneeRight", "AnkleRight", "FootRight")


@dataclasses.dataclass(frozen=True)
class SkeletonEstimateParams:
    """Settings of the skeleton estimate (the dissertation has none: it used the Kinect SDK's tracker).

    Attributes
    ----------
    max_points : int
        The cloud is thinned to about this many points (a regular pixel
        stride) before fitting; more costs time, not accuracy.
    min_pixels : int
        Fewest body-mask pixels with depth accepted as a person.
    depth_gate_m : float
        Cloud points farther than this from the median depth are dropped
        (mask pixels over the wall or the floor).
    max_tilt_deg : float
        Largest angle between the person's vertical and the image's.
    iterations : int
        Rounds of capsule assignment and limb fitting.
    min_limb_points : int
        Fewest cloud points a limb bone must receive.
    max_angle_deviation_deg : float
        Largest difference between a fitted limb's frontal angle and the
        initial pose's (the pose matcher accepts ±15° plus joint error).
    tip_percentile : float
        Percentile of the projection along the limb taken as its extremity
        (robust to a few stray pixels).
    depth_radius_m : float
        Frontal radius, at the template's stature, of the neighbourhood whose
        median depth places a joint.
    """

    max_points: int = 6000
    min_pixels: int = 400
    depth_gate_m: float = 0.8
    max_tilt_deg: float = 25.0
    iterations: int = 3
    min_limb_points: int = 8
    max_angle_deviation_deg: float = 30.0
    tip_percentile: float = 99.5
    depth_radius_m: float = 0.05

    def __post_init__(self):
        if int(self.max_points) < 200:
            raise HumanModelError(f"max_points must be at least 200, got {self.max_points!r}")
        if int(self.iterations) < 1:
            raise HumanModelError(f"iterations must be at least 1, got {self.iterations!r}")
        if not 50.0 <= float(self.tip_percentile) <= 100.0:
            raise HumanModelError(f"tip_percentile must be in [50, 100], got {self.tip_percentile!r}")
        for name in ("depth_gate_m", "depth_radius_m", "max_tilt_deg", "max_angle_deviation_deg"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise HumanModelError(f"{name} must be a finite positive number, got {getattr(self, name)!r}")


# --------------------------------------------------------------------------------------------------
# the template's frontal model


@dataclasses.dataclass(frozen=True)
class _TemplateModel:
    """What the estimate takes from the template (template space, metres, Z up, feet at Z = 0)."""

    joints: np.ndarray  # (20, 3)
    stature: float  # top of the head above the soles
    sole: float  # lowest vertex Z
    hand_tip: np.ndarray  # (2,) frontal distance from HandLeft/HandRight to the fingertips along the forearm
    depth_offset: np.ndarray  # (20,) joint Y minus the median front-surface Y around it
    crotch: float  # height of the top of the gap between the legs above the soles


def _frontal(p: np.ndarray) -> np.ndarray:
    """Template/upright points (..., 3) to frontal-plane points (..., 2): (X, Z)."""
    return p[..., [0, 2]]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _front_buffer(points: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Front-most Y per frontal grid cell: (cell centres (C, 2) X Z, their smallest Y (C,))."""
    xz = _frontal(points)
    ij = np.floor(xz / cell).astype(np.int64)
    key = ij[:, 0] * 100003 + ij[:, 1]
    uniq, inverse = np.unique(key, return_inverse=True)
    ymin = np.full(len(uniq), np.inf)
    np.minimum.at(ymin, inverse, points[:, 1])
    centres = np.zeros((len(uniq), 2))
    np.add.at(centres, inverse, xz)
    centres /= np.bincount(inverse)[:, None]
    return centres, ymin


#: Template models by template identity; the template is kept so its id stays unique.
_MODELS: dict[int, tuple[Template, _TemplateModel]] = {}


def _template_model(template: Template) -> _TemplateModel:
    hit = _MODELS.get(id(template))
    if hit is None or hit[0] is not template:
        if len(_MODELS) >= 4:
            _MODELS.clear()
        hit = _MODELS[id(template)] = (template, _build_template_model(template))
    return hit[1]


def _build_template_model(template: Template) -> _TemplateModel:
    v = template.vertices
    joints = template.joint_positions()
    sole = float(v[:, 2].min())
    stature = float(v[:, 2].max() - sole)
    tips = []
    for side, hand in (("hand_l", "HandLeft"), ("hand_r", "HandRight")):
        elbow = "ElbowLeft" if side.endswith("l") else "ElbowRight"
        d = _unit(_frontal(joints[_J[hand]] - joints[_J[elbow]]))
        proj = (_frontal(v[template.part_vertices(side)]) - _frontal(joints[_J[hand]])) @ d
        tips.append(float(proj.max()))
    centres, ymin = _front_buffer(v, 0.015)
    radius = SkeletonEstimateParams().depth_radius_m
    anchors = _depth_anchors(_frontal(joints))
    offsets = np.array([p[1] - _surface_depth(centres, ymin, a, radius, plane=n in _PLANE_JOINTS)
                        for n, p, a in zip(JOINT_NAMES, joints, anchors)])
    crotch = _crotch_height(_frontal(v) - [0.0, sole], 0.0, stature)
    return _TemplateModel(joints=joints, stature=stature, sole=sole, hand_tip=np.array(tips),
                          depth_offset=offsets, crotch=float("nan") if crotch is None else crotch)


# --------------------------------------------------------------------------------------------------
# geometry helpers


def _crotch_height(xz: np.ndarray, mid_x: float, stature: float) -> float | None:
    """Height of the crotch: the lowest point on the midline above knee height (None if there is none).

    ``xz`` are frontal points with the soles at Z = 0. The midline strip is
    narrower than the gap between the knees in the initial pose, so the first
    body point met going up it is the crotch.
    """
    strip = (np.abs(xz[:, 0] - mid_x) < CROTCH_STRIP * stature) & (xz[:, 1] > 0.3 * stature) \
        & (xz[:, 1] < 0.65 * stature)
    if strip.sum() < 3:
        return None
    return float(np.percentile(xz[strip, 1], 2.0))


def _depth_anchors(joints2: np.ndarray) -> np.ndarray:
    """Frontal points (20, 2) where each joint's depth is read (:data:`_DEPTH_ANCHORS`)."""
    out = joints2.copy()
    for name, (toward, f) in _DEPTH_ANCHORS.items():
        out[_J[name]] = (1 - f) * joints2[_J[name]] + f * joints2[_J[toward]]
    return out


def _surface_depth(xz: np.ndarray, y: np.ndarray, at: np.ndarray, radius: float, *, plane: bool) -> float:
    """Depth Y of the visible surface at frontal point ``at`` from the points within ``radius``.

    With ``plane``, a plane fitted to them, evaluated at ``at``, not their median, so that a limb sloping toward the camera (the forearm
    in the A-pose) or a neighbourhood cut off at a limb's end gives the depth at
    ``at`` itself. Fewer than 6 points: their median.
    """
    d = np.linalg.norm(xz - at, axis=1)
    near = d < radius
    if not plane and near.sum() >= 3:
        return float(np.median(y[near]))
    if near.sum() < 6:
        near = d <= np.partition(d, min(5, len(d) - 1))[min(5, len(d) - 1)]
        return float(np.median(y[near]))
    a = np.column_stack([np.ones(int(near.sum())), xz[near] - at])
    coef, *_ = np.linalg.lstsq(a, y[near], rcond=None)
    # A plane too steep to trust (a few points on a silhouette edge) falls back to the median.
    if not np.all(np.isfinite(coef)) or np.abs(coef[1:]).max() > 5.0:
        return float(np.median(y[near]))
    return float(coef[0])


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of (N, 2) points to the segments a→b, (S, 2) each: (N, S)."""
    ab = b - a
    t = np.einsum("nsk,sk->ns", points[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(axis=1), 1e-12)
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2)


def _line_fit(points: np.ndarray, toward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through (N, 2) points: (centroid, unit direction with direction·toward > 0)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    d = vt[0]
    return c, (d if d @ toward >= 0 else -d)


def _closest_on_line(p: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    return c + ((p - c) @ d) * d


def _similarity_2d(src_a, src_b, dst_a, dst_b, p):
    """Carry ``p`` by the 2D similarity mapping segment src_a→src_b onto dst_a→dst_b."""
    s = complex(*(src_b - src_a))
    t = complex(*(dst_b - dst_a))
    z = (complex(*(p - src_a)) * t / s) if abs(s) > 1e-12 else 0j
    return dst_a + np.array([z.real, z.imag])


def _frontal_angle(v: np.ndarray, side: float) -> float:
    """Frontal angle of a limb vector (X, Z): degrees from straight down, positive away from the midline."""
    return math.degrees(math.atan2(side * v[0], -v[1]))


# --------------------------------------------------------------------------------------------------
# the estimate


def _body_cloud(capture: Capture, params: SkeletonEstimateParams) -> np.ndarray:
    if capture.body_index is None:
        raise HumanModelError("cannot estimate a skeleton: the capture has no body mask (body_index); a "
                              "person's pixels over the depth image are needed")
    if capture.calibration is None:
        raise HumanModelError("cannot estimate a skeleton: the capture has no calibration; the depth "
                              "intrinsics are needed to turn depth pixels into 3D points")
    mask = (capture.body_index & (capture.depth > 0)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count <= 1 or stats[1:, cv2.CC_STAT_AREA].max() < params.min_pixels:
        found = int(stats[1:, cv2.CC_STAT_AREA].max()) if count > 1 else 0
        raise HumanModelError(f"cannot estimate a skeleton: the body mask has {found} connected pixels with "
                              f"depth; a person needs at least {params.min_pixels}")
    keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    ys, xs = np.nonzero(labels == keep)
    stride = max(1, int(math.ceil(math.sqrt(len(xs) / params.max_points))))
    pick = (xs % stride == 0) & (ys % stride == 0)
    xs, ys = xs[pick], ys[pick]
    z = capture.depth[ys, xs].astype(np.float64) * 1e-3
    k = capture.calibration.depth
    near = np.abs(z - np.median(z)) < params.depth_gate_m
    xs, ys, z = xs[near], ys[near], z[near]
    # Back-projection through the depth camera's pinhole (x right, y down, z forward).
    return back_project(np.stack([xs, ys], axis=1), z, k.matrix())


def _upright_frame(cloud: np.ndarray, params: SkeletonEstimateParams) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), rotation (3, 3)) with upright = rotation @ (camera - origin); rows X left, Y away, Z up."""
    origin = cloud.mean(axis=0)
    _, _, vt = np.linalg.svd(cloud - origin, full_matrices=False)
    up = vt[0] if vt[0][1] < 0 else -vt[0]  # camera y points down
    tilt = math.degrees(math.acos(min(1.0, -up[1])))
    if tilt > params.max_tilt_deg:
        raise HumanModelError(f"cannot estimate a skeleton: the body's long axis is {tilt:.0f}° from the image's "
                              f"vertical (at most {params.max_tilt_deg:.0f}° accepted); the person should stand "
                              "upright, facing the camera, in the initial pose")
    left = np.array([1.0, 0.0, 0.0]) - up[0] * up
    left /= np.linalg.norm(left)
    away = np.cross(up, left)  # Z x X = Y
    return origin, np.stack([left, away, up])


def estimate_joints(capture: Capture, *, params: SkeletonEstimateParams = SkeletonEstimateParams(),
                    template: Template | None = None) -> Joints:
    """Estimate the 20 common joints of a person near the initial pose from the body mask and depth.

    Parameters
    ----------
    capture : Capture
        Needs ``body_index`` ((h, w) bool over the depth image), ``depth``
        ((h, w) uint16 mm) and ``calibration`` (its depth intrinsics); its
        ``joints``, if any, are ignored.
    params : SkeletonEstimateParams
    template : Template, optional
        Whose joint layout and initial pose are fitted; default the shipped one.

    Returns
    -------
    Joints
        Positions (20, 3) float64, metres, depth camera frame (x right, y down,
        z forward), ``skeleton.JOINT_NAMES`` order; states ``TRACKED`` for
        :data:`GEOMETRY_JOINTS`, ``INFERRED`` for the rest.

    Raises
    ------
    HumanModelError
        No body mask or calibration, too few person pixels, a person not
        upright, or a limb too far from the initial pose.
    """
    template = load_template() if template is None else template
    model = _template_model(template)
    cloud = _body_cloud(capture, params)
    origin, rot = _upright_frame(cloud, params)
    up = (cloud - origin) @ rot.T  # upright points (N, 3)
    q = _frontal(up)  # frontal points (N, 2): X left, Z up

    # ---- global fit (step 3): scale by stature, feet on the lowest point, midline on the trunk band
    bottom, top = float(q[:, 1].min()), float(q[:, 1].max())
    s = (top - bottom) / model.stature
    tj = model.joints.copy()
    tj[:, 2] -= model.sole
    band = (q[:, 1] > bottom + s * tj[_J["HipCenter"], 2]) & (q[:, 1] < bottom + s * tj[_J["Spine"], 2] + 0.1 * s)
    if band.sum() < params.min_limb_points:
        raise HumanModelError("cannot estimate a skeleton: no body pixels at the trunk's height")
    mid_x = float(np.median(q[band, 0]))
    joints2 = s * _frontal(tj) + np.array([mid_x, bottom])  # (20, 2) current frontal joints
    # The pelvis height varies with the body's proportions more than stature says: read it at the crotch.
    crotch = _crotch_height(q - [0.0, bottom], mid_x, top - bottom)
    if crotch is not None and np.isfinite(model.crotch):
        shift = crotch - s * model.crotch
        if abs(shift) < 0.06 * s * model.stature:
            joints2[[_J["HipCenter"], _J["HipLeft"], _J["HipRight"]], 1] += shift
    initial = joints2.copy()

    a_idx = np.array([_J[c[1]] for c in _CAPSULES])
    b_idx = np.array([_J[c[2]] for c in _CAPSULES])
    radii = s * model.stature * np.array([c[3] for c in _CAPSULES])
    head_top = np.array([0.0, top])

    def capsule_ends(j2):
        a, b = j2[a_idx].copy(), j2[b_idx].copy()
        b[_CAPSULE_INDEX["head"]] = [j2[_J["Head"], 0], top]
        for side, hand, wrist, k in (("hand_l", "HandLeft", "WristLeft", 0), ("hand_r", "HandRight", "WristRight", 1)):
            d = _unit(j2[_J[hand]] - j2[_J[wrist]])
            b[_CAPSULE_INDEX[side]] = j2[_J[hand]] + s * model.hand_tip[k] * d
        return a, b

    sides = (("l", "Left", 1.0), ("r", "Right", -1.0))
    for _ in range(params.iterations):
        a, b = capsule_ends(joints2)
        owner = np.argmin(_segment_distance(q, a, b) - radii[None], axis=1)

        def pts(*names):
            sel = np.isin(owner, [_CAPSULE_INDEX[n] for n in names])
            return q[sel]

        new = joints2.copy()
        # head: top of the head-capsule points, their median lateral position
        head_pts = pts("head")
        head_pts = head_pts[head_pts[:, 1] > top - 0.12 * s * model.stature]
        if len(head_pts) >= params.min_limb_points:
            new[_J["Head"]] = [np.median(head_pts[:, 0]),
                               top - s * (model.stature - (tj[_J["Head"], 2]))]
        for c, side_name, sign in sides:
            # ---- arm: upper arm line, forearm + hand line, fingertips
            S, E, W, H = (_J[f"{n}{side_name}"] for n in ("Shoulder", "Elbow", "Wrist", "Hand"))
            upper, lower = pts(f"upperarm_{c}"), pts(f"forearm_{c}", f"hand_{c}")
            if min(len(upper), len(lower)) < params.min_limb_points:
                raise HumanModelError(f"cannot estimate a skeleton: the {'left' if sign > 0 else 'right'} arm is "
                                      "not apart from the body in the mask; the person should stand in the initial "
                                      "pose (arms held away from the trunk)")
            c1, d1 = _line_fit(upper, joints2[E] - joints2[S])
            c2, d2 = _line_fit(lower, joints2[H] - joints2[E])
            t_tip = np.percentile((lower - c2) @ d2, params.tip_percentile)
            tip = c2 + t_tip * d2
            k = 0 if sign > 0 else 1
            t_s, t_e, t_w, t_h = (s * _frontal(tj[i]) for i in (S, E, W, H))
            t_tip2 = t_h + s * model.hand_tip[k] * _unit(t_h - t_e)
            # The template's arm carried onto the measured shoulder→fingertips chord gives the elbow,
            # snapped onto the two fitted lines; its forearm carried onto elbow→fingertips then gives
            # the wrist and hand (the bend and the hand's own angle come from the template).
            elbow = _similarity_2d(t_s, t_tip2, new[S], tip, t_e)
            elbow = 0.5 * (_closest_on_line(elbow, c1, d1) + _closest_on_line(elbow, c2, d2))
            wrist = _similarity_2d(t_e, t_tip2, elbow, tip, t_w)
            hand = _similarity_2d(t_e, t_tip2, elbow, tip, t_h)
            new[E], new[W], new[H] = elbow, wrist, hand
            # ---- leg: thigh line, calf line, the leg's lowest point
            Hp, K, A, F = (_J[f"{n}{side_name}"] for n in ("Hip", "Knee", "Ankle", "Foot"))
            thigh, calf, foot = pts(f"thigh_{c}"), pts(f"calf_{c}"), pts(f"foot_{c}")
            if min(len(thigh), len(calf)) < params.min_limb_points:
                raise HumanModelError(f"cannot estimate a skeleton: the {'left' if sign > 0 else 'right'} leg was "
                                      "not found in the mask; the whole person, feet included, must be in view")
            c3, d3 = _line_fit(thigh, joints2[K] - joints2[Hp])
            c4, d4 = _line_fit(calf, joints2[A] - joints2[K])
            leg_low = np.concatenate([calf, foot]) if len(foot) else calf
            sole = float(np.percentile(leg_low[:, 1], 100.0 - params.tip_percentile))

            def on_calf(z):
                return c4 + ((z - c4[1]) / d4[1]) * d4 if abs(d4[1]) > 1e-6 else np.array([c4[0], z])

            ankle = on_calf(sole + s * tj[A, 2])
            foot_x = float(np.median(foot[:, 0])) if len(foot) >= params.min_limb_points else ankle[0]
            foot_pt = np.array([foot_x, sole + s * tj[F, 2]])
            knee = _similarity_2d(s * _frontal(tj[Hp]), s * _frontal(tj[A]), new[Hp], ankle, s * _frontal(tj[K]))
            knee = 0.5 * (_closest_on_line(knee, c3, d3) + _closest_on_line(knee, c4, d4))
            new[K], new[A], new[F] = knee, ankle, foot_pt
        joints2 = new

    # ---- the pose check: fitted limbs against the initial pose's frontal angles
    for c, side_name, sign in sides:
        for start, end, bone in (("Shoulder", "Elbow", "upper arm"), ("Elbow", "Wrist", "forearm"),
                                 ("Hip", "Knee", "thigh"), ("Knee", "Ankle", "calf")):
            i, j = _J[start + side_name], _J[end + side_name]
            got = _frontal_angle(joints2[j] - joints2[i], sign)
            want = _frontal_angle(initial[j] - initial[i], sign)
            if abs(got - want) > params.max_angle_deviation_deg:
                raise HumanModelError(
                    f"cannot estimate a skeleton: the {'left' if sign > 0 else 'right'} {bone} is at {got:.0f}° from "
                    f"straight down, the initial pose has {want:.0f}° (at most {params.max_angle_deviation_deg:.0f}° "
                    "apart accepted); the person should stand in the initial pose")

    # ---- depth (step 5): local median depth of the visible surface + the template's inward offset
    radius = params.depth_radius_m * s
    anchors = _depth_anchors(joints2)
    depth_y = np.array([_surface_depth(q, up[:, 1], a, radius, plane=n in _PLANE_JOINTS)
                        for n, a in zip(JOINT_NAMES, anchors)]) + s * model.depth_offset
    upright = np.stack([joints2[:, 0], depth_y, joints2[:, 1]], axis=1)
    positions = upright @ rot + origin
    states = np.full(len(JOINT_NAMES), INFERRED, np.int8)
    states[[_J[n] for n in GEOMETRY_JOINTS]] = TRACKED
    return Joints(positions=positions, states=states)


def with_estimated_skeleton(capture: Capture, *, force: bool = False,
                            params: SkeletonEstimateParams = SkeletonEstimateParams(),
                            template: Template | None = None) -> Capture:
    """The capture with estimated joints when it has none (or always, with ``force``).

    A capture that already has joints is returned unchanged unless ``force``;
    otherwise a copy (``dataclasses.replace``) with :func:`estimate_joints`'s
    joints and a ``"skeleton"`` timestamp equal to the depth frame's (when it has one).
    """
    if capture.joints is not None and not force:
        return capture
    joints = estimate_joints(capture, params=params, template=template)
    stamps = dict(capture.timestamps)
    if "depth" in stamps:
        stamps["skeleton"] = stamps["depth"]
    return dataclasses.replace(capture, joints=joints, timestamps=stamps)
