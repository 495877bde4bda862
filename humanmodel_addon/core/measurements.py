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

The camera's focal error: the silhouette stage measures how far the depth
image mapped to color lands from the color image, ``a + b x`` pixels (eq. 5.1);
the slope ``b`` is the color camera's focal-length error. The reshaping fits
the model to the color image, so across the view (the camera's x and y) the
model is ``1 - b`` times the person, while along it (depth, from the depth
camera) it is true. :func:`camera_stretch` is the template-space map that
undoes it; :func:`model_at_size` applies it before the scale. The slope is a
noisy, upward-biased estimate of the focal error (``PipelineParams.focal_correction``
says by how much), so the pipeline applies it only when asked.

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

import numpy as np
from scipy.spatial import ConvexHull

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


def camera_stretch(rotation: np.ndarray, shift_line: tuple | None) -> np.ndarray:
    """(3, 3) template-space map undoing the color camera's focal error across the view (module docstring).

    Parameters
    ----------
    rotation : (3, 3) float64
        The placement's rotation (template axes -> color camera axes).
    shift_line : (a, b) or None
        The silhouette stage's depth→color shift; None (or no slope): identity.

    Returns
    -------
    (3, 3) float64
        ``R^T diag(1/(1-b), 1/(1-b), 1) R``: stretches the two directions
        across the camera's view, keeps the one along it.
    """
    if shift_line is None or not np.isfinite(shift_line[1]) or abs(shift_line[1]) >= 0.2:
        return np.eye(3)
    r = np.asarray(rotation, np.float64)
    k = 1.0 / (1.0 - float(shift_line[1]))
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
