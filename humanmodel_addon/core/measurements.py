"""The participant's real size and body measurements, defined once on the template.

Real size
---------
The reshaping decodes the body in the template's object space: the placement
(a similarity fitted to the sensor's skeleton) divides the participant's size
out. :func:`model_at_size` puts it back: the body and its rig scaled by the
placement's scale (template units -> metres of the camera), standing on the
floor (the lowest foot vertex at Z = 0 of the floor frame: the template's own
object space, or the armature's space the caller names), or at the template's
size with ``keep_template_size``.

The camera's focal error: the reshaping fits the model to the color image
through the capture's (reported) color intrinsics. When the color camera's
true focal length is shorter than reported, ``f_reported = (1 + s) f_true``,
the model is ``1 / (1 + s)`` times the person across the view (the camera's x
and y) and true along it (depth, from the depth camera).
:func:`color_focal_error` measures ``s`` from the capture: the depth image's
body outline, mapped into the color image with the reported calibration,
is the color outline scaled by ``1 + s`` about the color principal point and
shifted (eq. 5.1's misregistration, here in both directions); the depth
camera's own intrinsics are taken as true. :func:`camera_stretch` is the
template-space map that undoes it; :func:`model_at_size` applies it before
the scale (``PipelineParams.focal_correction``).

Measurements
------------
Like the bone rules, every measurement is a rule over the template's vertices,
derived from the template deterministically (:func:`derive_measures`, from its
bone heads and skinning weights) and recomputed on any body of the same
topology (:func:`measure_body`):

``height``          lowest to highest vertex along Z (rest pose, standing)
``shoulder_width``  between the two shoulder landmarks (the top of the shoulder above each upper arm's head)
``chest``           tape girth of the torso loop midway between the upper arm heads and the top of spine_03
``waist``           the smallest tape girth of the torso loops between the top of spine_01 and spine_03's head
``hip``             the largest tape girth of the loops around pelvis and thighs between the crotch and the pelvis head
``arm_length``      the left shoulder landmark to the left wrist landmark (nearest vertex to the hand's head)
``inseam``          the crotch landmark (lowest midline vertex between the thighs) to the floor

A tape girth is the perimeter of the convex hull of the loop's vertices in the
loop's own plane (a tape pulled round the body bridges hollows), so it does
not depend on the loop's vertex order.

Frames: template object space, metres, Z up, facing -Y; results in metres
(``*_cm`` helpers for display).
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, cKDTree

from .camera import back_project, depth_points_to_color
from .contour import contour_normals
from .errors import HumanModelError

#: Measurement names, in display order.
MEASUREMENT_NAMES = ("height", "shoulder_width", "chest", "waist", "hip", "arm_length", "inseam")

#: Bones whose vertices make up the torso loops (arms, legs and head excluded).
TORSO_BONES = ("pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r")
#: Bones whose vertices make up the hip loop (the buttocks hang on the thighs' weights).
HIP_BONES = ("pelvis", "spine_01", "thigh_l", "thigh_r")

#: Half-thickness of a loop's band, metres.
BAND_M = 0.006


@dataclasses.dataclass(frozen=True)
class BodyMeasures:
    """The template's measurement rules (vertex loops and landmarks).

    Attributes
    ----------
    loops : dict of str to (n,) int64
        ``chest``, ``waist``, ``hip``: the vertices whose tape girth is measured.
    landmarks : dict of str to int
        ``shoulder_l``, ``shoulder_r``, ``wrist_l``, ``crotch``: vertex indices.
    foot_vertices : (m,) int64
        The feet's vertices (the floor is under the lowest of them).
    """

    loops: dict
    landmarks: dict
    foot_vertices: np.ndarray


@dataclasses.dataclass(frozen=True)
class SizedModel:
    """The body and rig at the size written to the scene.

    Attributes
    ----------
    vertices : (V, 3) float64
        Body, template object space scaled by ``scale``, lifted onto the floor.
    bone_heads, bone_tails : (B, 3) float64
        The rig from the template's bone rules over ``vertices``.
    scale : float
        The scale applied to the decoded body (1 with ``keep_template_size``).
    real_scale : float
        The participant's size over the template's (the placement's scale), applied or not.
    lift : float
        The Z translation applied after scaling (floor frame's Z).
    """

    vertices: np.ndarray
    bone_heads: np.ndarray
    bone_tails: np.ndarray
    scale: float
    real_scale: float
    lift: float


def _bone_set(template, names) -> np.ndarray:
    """Vertices whose heaviest bone is one of ``names`` (names the template lacks are skipped)."""
    w = template.weight_matrix()
    dom = np.argmax(w, axis=1)
    ids = [template.bone_index(n) for n in names if n in template.bone_names]
    return np.nonzero(np.isin(dom, ids))[0]


def _band(vertices: np.ndarray, candidates: np.ndarray, z: float) -> np.ndarray:
    return candidates[np.abs(vertices[candidates, 2] - z) < BAND_M]


def tape_girth(points: np.ndarray) -> float:
    """Perimeter of the convex hull of ``points`` (n, 3) in their own best-fit plane, metres."""
    p = np.asarray(points, np.float64)
    if len(p) < 3:
        raise HumanModelError(f"a girth needs at least 3 vertices, got {len(p)}")
    c = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    q = c @ vt[:2].T
    hull = ConvexHull(q)
    ring = q[hull.vertices]
    return float(np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum())


def derive_measures(template) -> BodyMeasures:
    """The measurement rules of ``template`` (see the module docstring); deterministic.

    Raises
    ------
    HumanModelError
        When the template lacks the bones the rules are defined on.
    """
    need = ("pelvis", "spine_01", "spine_03", "upperarm_l", "upperarm_r", "hand_l", "thigh_l", "thigh_r",
            "foot_l", "foot_r")
    missing = [n for n in need if n not in template.bone_names]
    if missing:
        raise HumanModelError(f"body measurements need the template's bones {', '.join(missing)}; "
                              "this template has none of that name")
    v = template.vertices
    head = lambda n: template.bone_heads[template.bone_index(n)]  # noqa: E731
    tail = lambda n: template.bone_tails[template.bone_index(n)]  # noqa: E731
    torso = _bone_set(template, TORSO_BONES)
    hips = _bone_set(template, HIP_BONES)

    def shoulder(side):
        h = head(f"upperarm_{side}")
        near = np.nonzero(np.hypot(v[:, 0] - h[0], v[:, 1] - h[1]) < 0.03)[0]
        near = near[v[near, 2] < h[2] + 0.15]
        return int(near[np.argmax(v[near, 2])])

    wrist = int(np.argmin(np.linalg.norm(v - head("hand_l"), axis=1)))
    legs = _bone_set(template, ("thigh_l", "thigh_r", "pelvis"))
    mid = legs[(np.abs(v[legs, 0]) < 0.01) & (v[legs, 2] < head("pelvis")[2])]
    if len(mid) == 0:
        raise HumanModelError("the template has no midline vertex below the pelvis to measure the inseam from")
    crotch = int(mid[np.argmin(v[mid, 2])])

    z_chest = 0.5 * (head("upperarm_l")[2] + tail("spine_03")[2])
    levels = np.arange(tail("spine_01")[2], head("spine_03")[2], 0.005)
    waist = min((_band(v, torso, z) for z in levels), key=lambda b: tape_girth(v[b]) if len(b) >= 3 else np.inf)
    levels = np.arange(v[crotch, 2] + 0.02, head("pelvis")[2], 0.005)
    hip = max((_band(v, hips, z) for z in levels), key=lambda b: tape_girth(v[b]) if len(b) >= 3 else 0.0)
    loops = {"chest": _band(v, torso, z_chest), "waist": waist, "hip": hip}
    for name, loop in loops.items():
        if len(loop) < 3:
            raise HumanModelError(f"the template has no {name} loop (too few torso vertices at its level)")
    return BodyMeasures(loops={k: np.asarray(b, np.int64) for k, b in loops.items()},
                        landmarks={"shoulder_l": shoulder("l"), "shoulder_r": shoulder("r"), "wrist_l": wrist,
                                   "crotch": crotch},
                        foot_vertices=foot_vertices(template))


def measure_body(measures: BodyMeasures, vertices: np.ndarray) -> dict:
    """Every measurement of a body with the template's topology, metres (module docstring).

    Parameters
    ----------
    measures : BodyMeasures
    vertices : (V, 3) float64
        Rest pose, standing along Z, in metres (e.g. :attr:`SizedModel.vertices`).

    Returns
    -------
    dict of str to float
        Keys :data:`MEASUREMENT_NAMES`.
    """
    v = np.asarray(vertices, np.float64)
    lm = measures.landmarks
    floor = float(v[measures.foot_vertices, 2].min())
    out = {"height": float(v[:, 2].max() - floor),
           "shoulder_width": float(np.linalg.norm(v[lm["shoulder_l"]] - v[lm["shoulder_r"]])),
           "arm_length": float(np.linalg.norm(v[lm["shoulder_l"]] - v[lm["wrist_l"]])),
           "inseam": float(v[lm["crotch"], 2] - floor)}
    for name, loop in measures.loops.items():
        out[name] = tape_girth(v[loop])
    return {k: out[k] for k in MEASUREMENT_NAMES}


def in_cm(measurements: dict) -> dict:
    """The same measurements in centimetres, rounded to 0.1 cm (for display)."""
    return {k: round(100.0 * float(m), 1) for k, m in measurements.items()}


def foot_vertices(template) -> np.ndarray | None:
    """The vertices of the template's feet (bones ``foot_l``, ``foot_r``), None if it has neither."""
    parts = [template.part_vertices(n) for n in ("foot_l", "foot_r") if n in template.bone_names]
    parts = [p for p in parts if len(p)]
    return np.unique(np.concatenate(parts)).astype(np.int64) if parts else None


#: Iterations of the focal-error fit (closest points recomputed after undoing the estimate so far).
FOCAL_FIT_ROUNDS = 6
#: Outline points whose normal gap to the color outline exceeds this (color pixels) are left out (cut hands,
#: a foot merged with the floor).
FOCAL_FIT_MAX_GAP_PX = 6.0
#: Fewest outline points the fit needs, and the largest error it accepts (beyond it the outlines disagree).
FOCAL_FIT_MIN_POINTS = 200
FOCAL_FIT_MAX_ERROR = 0.1


def color_focal_error(capture, contour: np.ndarray) -> float | None:
    """The color camera's relative focal-length error ``s`` (``f_reported = (1 + s) f_true``), measured.

    The outline of the depth image's person (``body_index`` with depth), each
    boundary pixel back-projected at the depth of the nearest pixel well inside
    the person (an edge pixel's own depth is a flying pixel) and projected
    into the color image with the reported calibration, lands at
    ``c + (1 + s)(p - c) + t`` for its point ``p`` of the color outline
    (``c`` the color principal point, ``t`` the misregistration's shift), plus
    a constant step ``e`` along the outline's normal (the depth mask's edge
    lies inside or outside the color one by the same amount everywhere).
    ``s``, ``t`` and ``e`` are fitted by robust (Huber) least squares on the
    normal gaps, and the closest points found again after undoing the
    estimate, :data:`FOCAL_FIT_ROUNDS` times (one round underestimates ``s``
    by a fifth: the 4-6 px shift pairs points with the wrong side of the
    hollows).

    Parameters
    ----------
    capture : Capture
        Needs ``depth``, ``body_index`` and a ``calibration`` (the color
        intrinsics the reshaping used); the depth outline is mapped by the
        capture's per-pixel ``depth_to_color`` when it has one.
    contour : (K, 2) float64
        The color outline the model was fitted to, ``(x, y)`` color pixels,
        closed, oriented as :func:`.contour.order_contour` leaves it.

    Returns
    -------
    float or None
        ``s``; None when the capture lacks what the fit needs or the two
        outlines do not agree well enough to tell (fewer than
        :data:`FOCAL_FIT_MIN_POINTS` points within :data:`FOCAL_FIT_MAX_GAP_PX`,
        or ``|s|`` of :data:`FOCAL_FIT_MAX_ERROR` or more).
    """
    cal = capture.calibration
    if capture.depth is None or capture.body_index is None or cal is None or len(contour) < FOCAL_FIT_MIN_POINTS:
        return None
    mask = np.asarray(capture.body_index, bool) & (capture.depth > 0)
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if count < 2:
        return None
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    mask = labels == int(np.argmax(sizes))
    outlines, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    edge = max(outlines, key=cv2.contourArea).reshape(-1, 2)
    inner = ndimage.binary_erosion(mask, iterations=3)
    if not inner.any():
        return None
    if capture.depth_to_color is not None:   # the device's own mapping, as the silhouette stage uses it
        q = np.asarray(capture.depth_to_color, np.float64)[edge[:, 1], edge[:, 0]]
        q = q[np.all(np.isfinite(q), axis=1)]
    else:
        _, (iy, ix) = ndimage.distance_transform_edt(~inner, return_indices=True)
        z = capture.depth[iy[edge[:, 1], edge[:, 0]], ix[edge[:, 1], edge[:, 0]]] / 1000.0
        q, _ = depth_points_to_color(back_project(edge.astype(np.float64), z, cal.depth.matrix(),
                                                  cal.depth.distortion), cal)
    p_all = np.asarray(contour, np.float64)
    n_all = contour_normals(p_all)
    tree = cKDTree(p_all)
    c = np.array([cal.color.cx, cal.color.cy])
    s, t, e = 0.0, np.zeros(2), 0.0
    for _ in range(FOCAL_FIT_ROUNDS):
        back = c + (q - c - t) / (1.0 + s)
        _, j = tree.query(back)
        p, n = p_all[j], n_all[j]
        gap = np.sum((back - p) * n, axis=1)
        keep = np.abs(gap - e) < FOCAL_FIT_MAX_GAP_PX
        if keep.sum() < FOCAL_FIT_MIN_POINTS:
            return None
        a = np.column_stack([np.sum((p - c) * n, axis=1), n, np.ones(len(gap))])[keep]
        g, w = gap[keep], np.ones(int(keep.sum()))
        for _ in range(8):  # Huber weights at one robust sigma
            x = np.linalg.lstsq(a * w[:, None], g * w, rcond=None)[0]
            r = g - a @ x
            sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-6)
            w = np.sqrt(np.minimum(1.0, sigma / np.maximum(np.abs(r), 1e-12)))
        # the round's (ds, dt) is relative to the outline already undone: compose with the estimate so far
        t = t + (1.0 + s) * x[1:3]
        s = (1.0 + s) * (1.0 + x[0]) - 1.0
        e = float(x[3])
    return float(s) if np.isfinite(s) and abs(s) < FOCAL_FIT_MAX_ERROR else None


def camera_stretch(rotation: np.ndarray, focal_error: float | None) -> np.ndarray:
    """(3, 3) template-space map undoing the color camera's focal error across the view (module docstring).

    Parameters
    ----------
    rotation : (3, 3) float64
        The placement's rotation (template axes -> color camera axes).
    focal_error : float or None
        :func:`color_focal_error`'s ``s``; None: identity.

    Returns
    -------
    (3, 3) float64
        ``R^T diag(1 + s, 1 + s, 1) R``: stretches the two directions across
        the camera's view, keeps the one along it.
    """
    if focal_error is None or not np.isfinite(focal_error) or abs(focal_error) >= FOCAL_FIT_MAX_ERROR:
        return np.eye(3)
    r = np.asarray(rotation, np.float64)
    k = 1.0 + float(focal_error)
    return r.T @ np.diag([k, k, 1.0]) @ r


def model_at_size(template, vertices: np.ndarray, real_scale: float, *, feet: np.ndarray | None = None,
                  keep_template_size: bool = False, body_to_floor: np.ndarray | None = None,
                  stretch: np.ndarray | None = None) -> SizedModel:
    """The decoded body at the participant's real size (or the template's), feet on the floor.

    Parameters
    ----------
    template : Template
    vertices : (V, 3) float64
        The decoded body, template object space (``PipelineResult.vertices``).
    real_scale : float
        The placement's scale (``ReshapeResult.placement.scale``): participant over template.
    feet : (m,) int, optional
        The vertices the body stands on (:func:`foot_vertices`); default every vertex.
    keep_template_size : bool
        Keep the template's size (scale 1); the body is still lifted onto the floor.
    body_to_floor : (4, 4) float64, optional
        Body space -> the frame whose Z = 0 is the floor (the armature's space
        in Blender); default identity (the template's own space).
    stretch : (3, 3) float64, optional
        :func:`camera_stretch` (``PipelineResult.stretch``), applied with the
        real size (not with ``keep_template_size``); default identity.

    Returns
    -------
    SizedModel
    """
    from .template import evaluate_bone_rules

    if not np.isfinite(real_scale) or real_scale <= 0:
        raise HumanModelError(f"the participant's scale {real_scale} is not a positive number; build again")
    s = 1.0 if keep_template_size else float(real_scale)
    v = s * np.asarray(vertices, np.float64)
    if stretch is not None and not keep_template_size:
        v = v @ np.asarray(stretch, np.float64).T
    m = np.eye(4) if body_to_floor is None else np.asarray(body_to_floor, np.float64)
    sole = v if feet is None else v[np.asarray(feet, np.int64)]
    lift = -float((sole @ m[:3, :3].T + m[:3, 3])[:, 2].min())
    # a translation by `lift` along the floor frame's Z, expressed in body space
    v = v + lift * np.linalg.solve(m[:3, :3], np.array([0.0, 0.0, 1.0]))
    heads, tails = evaluate_bone_rules(template, v)
    return SizedModel(vertices=v, bone_heads=heads, bone_tails=tails, scale=s, real_scale=float(real_scale),
                      lift=lift)
