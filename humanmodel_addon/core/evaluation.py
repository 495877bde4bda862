"""The dissertation's evaluation metrics.

- Contour difference *Diff* (§6.3.1, and *Diff_mc* of §6.3.2): the mean, over
  the pixels of the generated (or model) contour, of the Euclidean distance to
  the nearest pixel of the real contour. It is one-sided: generated → real.
- Texture false-positive and false-negative rates (§6.3.3), both divided by
  ``n_t``, the number of pixels inside the real contour.
- Alpha-matte SAD and MSE over the trimap's unknown region (technical notes §4.3).
- Corner-finding accuracy (§4.4.1) lives in :mod:`.evaluation_corners` and is
  re-exported here (``CornerMatch``, ``CornerAccuracy``, ``match_corners``,
  ``corner_accuracy``), so every metric can be imported from one place.

Pixel convention: OpenCV ``(x, y)``, origin top-left, y down; masks are
``(H, W) bool`` indexed ``[row, column]``.
"""
from __future__ import annotations

import re

import numpy as np
from scipy.spatial import cKDTree

from .errors import HumanModelError
from .evaluation_corners import CornerAccuracy, CornerMatch, corner_accuracy, match_corners  # noqa: F401 (re-exported)

#: Trimap value of the unknown region (0 = background, 255 = foreground).
TRIMAP_UNKNOWN = 128

#: SAD is reported divided by this, as alphamatting.com and the DIM code do (technical notes §4.3).
SAD_SCALE = 1000.0


def _points(xy, what: str) -> np.ndarray:
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise HumanModelError(f"{what}: expected (N, 2) (x, y) pixel coordinates, got shape {pts.shape}")
    if len(pts) == 0:
        raise HumanModelError(f"{what}: no contour pixels")
    if not np.all(np.isfinite(pts)):
        raise HumanModelError(f"{what}: coordinates must be finite")
    return pts


def _mask(mask, what: str, shape=None) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != np.bool_:
        raise HumanModelError(f"{what}: expected an (H, W) bool mask, got {m.shape} {m.dtype}")
    if shape is not None and m.shape != shape:
        raise HumanModelError(f"{what}: shape {m.shape} differs from {shape}")
    return m


def contour_diff(generated_xy, real_xy) -> float:
    """*Diff* of §6.3.1: mean distance from each generated-contour pixel to the nearest real-contour pixel.

    ``Diff_gc = (1/n) Σ_i d_gc^i`` with ``d_gc^i = min_j ‖p_gc^i − p_rc^j‖``
    (the dissertation's formula sums ``p_gc^i``, a typo for the distances it
    defines just before).

    Parameters
    ----------
    generated_xy : (N, 2) float or int
        Generated (or model) contour pixels, ``(x, y)``.
    real_xy : (M, 2) float or int
        Real (manually marked) contour pixels, ``(x, y)``.

    Returns
    -------
    float
        Pixels. Not symmetric: swapping the arguments measures the other way.
    """
    generated = _points(generated_xy, "generated contour")
    real = _points(real_xy, "real contour")
    distances, _ = cKDTree(real).query(generated, k=1)
    return float(distances.mean())


def contour_pixels(mask, *, neighbours: int = 4) -> np.ndarray:
    """Contour pixels of a region: region pixels with a neighbour outside it.

    Outside the image counts as outside the region, so region pixels on the
    image border are contour pixels. §6.3.2 extracts the model contour the
    same way ("non-black pixels that have black neighboring pixels").

    Parameters
    ----------
    mask : (H, W) bool
    neighbours : {4, 8}
        Which neighbours count.

    Returns
    -------
    (K, 2) int64
        ``(x, y)`` of the contour pixels, in row-major order.
    """
    m = _mask(mask, "mask")
    if neighbours not in (4, 8):
        raise HumanModelError(f"neighbours must be 4 or 8, got {neighbours!r}")
    padded = np.pad(m, 1, constant_values=False)
    H, W = m.shape
    outside = np.zeros_like(m)
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if neighbours == 8:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    for dy, dx in steps:
        outside |= ~padded[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
    rows, cols = np.nonzero(m & outside)
    return np.stack([cols, rows], axis=1).astype(np.int64)


def contour_diff_masks(generated_mask, real_mask, *, neighbours: int = 4) -> float:
    """*Diff* between the contours of two regions (see :func:`contour_diff`, :func:`contour_pixels`).

    Parameters
    ----------
    generated_mask, real_mask : (H, W) bool
        Inside of the generated (or rendered model) and real contours.
    neighbours : {4, 8}

    Returns
    -------
    float
        Pixels.
    """
    g = _mask(generated_mask, "generated mask")
    r = _mask(real_mask, "real mask", g.shape)
    if not g.any():
        raise HumanModelError("generated mask is empty: no contour to measure")
    if not r.any():
        raise HumanModelError("real mask is empty: no contour to measure against")
    return contour_diff(contour_pixels(g, neighbours=neighbours), contour_pixels(r, neighbours=neighbours))


def texture_false_rates(model_mask, true_mask, *, background_on_model_mask=None, texture_shown_mask=None) -> dict:
    """Texture false-positive and false-negative rates of §6.3.3.

    With ``n_t`` the number of texture pixels (pixels inside the real contour):

    - false positive rate = background pixels showing on the model / ``n_t``;
    - false negative rate = texture pixels not showing on the model / ``n_t``;
    - total false rate = their sum (Table 6.3).

    Both rates share the denominator ``n_t``; the false positive rate is not
    divided by the number of background pixels. (In Table 6.3, participant
    #3's total, 4.1342%, repeats its false negative rate instead of the sum
    5.7992%, and the mean total 5.8066% was averaged with that value; the
    mean of the sums is 5.9731%.)

    By default the model is rendered in the capture's color camera and its
    texture is the color image at the same pixel, so a model pixel shows
    background exactly where it lies outside the real contour, and a texture
    pixel shows exactly where the model covers it. When the texture lookup
    differs from the rendered position, pass the two masks explicitly.

    Parameters
    ----------
    model_mask : (H, W) bool
        Pixels covered by the rendered model.
    true_mask : (H, W) bool
        Pixels inside the real contour (the texture pixels); ``n_t = true_mask.sum()``.
    background_on_model_mask : (H, W) bool, optional
        Model pixels whose texture is background; only pixels inside
        ``model_mask`` count. Default ``model_mask & ~true_mask``.
    texture_shown_mask : (H, W) bool, optional
        Color-image pixels whose texture appears on the model. Default
        ``model_mask``.

    Returns
    -------
    dict
        ``false_positive_rate``, ``false_negative_rate``, ``total_false_rate``
        (fractions, not percent), ``false_positives``, ``false_negatives``
        (pixel counts) and ``n_t``.
    """
    model = _mask(model_mask, "model mask")
    true = _mask(true_mask, "true mask", model.shape)
    n_t = int(true.sum())
    if n_t == 0:
        raise HumanModelError("true mask is empty: n_t = 0 texture pixels inside the real contour")
    if background_on_model_mask is None:
        background = model & ~true
    else:
        background = _mask(background_on_model_mask, "background-on-model mask", model.shape) & model
    shown = model if texture_shown_mask is None else _mask(texture_shown_mask, "texture-shown mask", model.shape)
    fp = int(background.sum())
    fn = int((true & ~shown).sum())
    return {"false_positive_rate": fp / n_t, "false_negative_rate": fn / n_t, "total_false_rate": (fp + fn) / n_t,
            "false_positives": fp, "false_negatives": fn, "n_t": n_t}


def _alpha01(alpha, what: str) -> np.ndarray:
    a = np.asarray(alpha)
    if a.ndim != 2:
        raise HumanModelError(f"{what}: expected an (H, W) matte, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    if a.dtype.kind != "f":
        raise HumanModelError(f"{what}: expected uint8 (0..255) or float (0..1), got {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)) or a.min() < -1e-6 or a.max() > 1 + 1e-6:
        raise HumanModelError(f"{what}: float alpha must be finite and within [0, 1]")
    return np.clip(a, 0.0, 1.0)


def alpha_errors(alpha, true_alpha, trimap) -> dict:
    """SAD and MSE of an alpha matte over the trimap's unknown region (technical notes §4.3).

    Parameters
    ----------
    alpha, true_alpha : (H, W) float in [0, 1] or uint8 in [0, 255]
        Estimated and ground-truth mattes (uint8 is divided by 255).
    trimap : (H, W) uint8
        0 background, 128 unknown, 255 foreground; only unknown pixels count.

    Returns
    -------
    dict
        ``sad``: Σ |α − α*| / 1000 (alpha in [0, 1], reported in thousands as
        alphamatting.com does); ``mse``: Σ (α − α*)² / |U| (alpha in [0, 1]);
        ``n_unknown``: |U|.
    """
    a = _alpha01(alpha, "alpha")
    t = _alpha01(true_alpha, "true alpha")
    tri = np.asarray(trimap)
    if t.shape != a.shape or tri.shape != a.shape:
        raise HumanModelError(f"alpha {a.shape}, true alpha {t.shape} and trimap {tri.shape} must have one shape")
    unknown = tri == TRIMAP_UNKNOWN
    n = int(unknown.sum())
    if n == 0:
        raise HumanModelError(f"trimap has no unknown pixels (value {TRIMAP_UNKNOWN}): nothing to evaluate")
    diff = a[unknown] - t[unknown]
    return {"sad": float(np.abs(diff).sum() / SAD_SCALE), "mse": float((diff ** 2).sum() / n), "n_unknown": n}


def model_coverage(vertices_camera, triangles, intrinsics, *, supersample: int = 4) -> np.ndarray:
    """The model rendered white on black in a camera (§6.3.2), as a coverage matte.

    Parameters
    ----------
    vertices_camera : (V, 3) float64
        The model in the camera frame, metres (OpenCV axes).
    triangles : (T, 3) int
    intrinsics : capture.Intrinsics
        The camera (no distortion is applied).
    supersample : int
        Samples per pixel side; the coverage is the covered fraction.

    Returns
    -------
    (H, W) float64 in [0, 1]
    """
    from .camera import project_points
    from .raster import coverage

    v = np.asarray(vertices_camera, np.float64)
    xy = project_points(v, intrinsics.matrix())
    return coverage(xy, v[:, 2], triangles, width=intrinsics.width, height=intrinsics.height,
                    supersample=supersample)


def model_contour_diff(coverage, real_contour, *, exclude=None) -> dict:
    """Diff of §6.3.2: mean distance from the model's contour to the real contour.

    The model contour is the 0.5 iso-line of the rendered coverage (sub-pixel,
    like the simulator's real contour), so neither side carries the half-pixel
    bias of pixel centres.

    Parameters
    ----------
    coverage : (H, W) float
        :func:`model_coverage`.
    real_contour : (K, 2) float64
        The real (true) contour, ``(x, y)`` pixels.
    exclude : callable, optional
        ``exclude(points (N, 2)) -> (N,) bool``: model contour points not to
        count (the head, hands and feet, which §6.3 leaves out).

    Returns
    -------
    dict
        ``diff`` (px), ``points`` (model contour points counted).
    """
    from .simulation.truth import iso_contour

    pts = iso_contour(np.asarray(coverage, np.float64), level=0.5)
    if exclude is not None:
        pts = pts[~exclude(pts)]
    return {"diff": contour_diff(pts, real_contour), "points": int(len(pts))}


def end_part_filter(capture, joints=None):
    """A filter for :func:`model_contour_diff`: points on the head, hands or feet (left out by §6.3).

    The parts are cut by the segmentation's rule (§5.3.1.2) around the
    joints projected into the color image.

    Parameters
    ----------
    capture : Capture
        Its calibration projects the joints.
    joints : (20, 3) float64, optional
        Depth-camera-frame joints (default: the capture's own skeleton).

    Returns
    -------
    callable ``(N, 2) points -> (N,) bool``
    """
    from .camera import depth_points_to_color
    from .segmentation import SegmentationParams, end_part_masks, pixel_scale
    from .skeleton import JOINT_NAMES

    j = capture.joints.positions if joints is None else np.asarray(joints, np.float64)
    xy, z = depth_points_to_color(j, capture.calibration)
    joints_xy = {n: xy[i] for i, n in enumerate(JOINT_NAMES)}
    scale = pixel_scale(float(np.mean(z[[JOINT_NAMES.index("HipCenter"), JOINT_NAMES.index("ShoulderCenter")]])),
                        capture.calibration.color.fx)
    return lambda pts: end_part_masks(np.asarray(pts, np.float64), joints_xy, scale,
                                      SegmentationParams()).any(axis=0)


# --------------------------------------------------------------------------------------------------
# Metrics that cannot flatter (issue 16): same-vertex 3D error, chamfer, contour gap and bias, bone lengths


def _vertices(v, what: str) -> np.ndarray:
    p = np.asarray(v, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise HumanModelError(f"{what}: expected (N, 3) points, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise HumanModelError(f"{what}: coordinates must be finite")
    return p


def _mean_p95(d: np.ndarray) -> dict:
    return {"mean": float(np.mean(d)), "p95": float(np.percentile(d, 95)), "max": float(np.max(d))}


def vertex_errors(model_vertices, true_vertices, parts=None) -> dict:
    """Per-vertex 3D error against the true body, same vertex index (no nearest-point search).

    The template and the true body share one topology (MakeHuman's base
    mesh), so vertex ``i`` of the model should sit where vertex ``i`` of the
    truth is. Unlike a nearest-point distance this counts a vertex that slid
    along the surface.

    Parameters
    ----------
    model_vertices, true_vertices : (V, 3) float64
        One frame, one unit (the figures come back in that unit).
    parts : dict of str to (K,) int, optional
        Named vertex subsets (e.g. ``"head"``, ``"hands"``); each gets its own
        mean / p95 / max. ``"all"`` (every vertex) is always reported.

    Returns
    -------
    dict
        ``{"all": {"mean", "p95", "max"}, <part>: {...}, "distances": (V,) float64}``.
    """
    m = _vertices(model_vertices, "model vertices")
    t = _vertices(true_vertices, "true vertices")
    if m.shape != t.shape:
        raise HumanModelError(f"model has {len(m)} vertices, the truth {len(t)}: a same-vertex error needs one "
                              "topology")
    d = np.linalg.norm(m - t, axis=1)
    out = {"all": _mean_p95(d), "distances": d}
    for name, idx in (parts or {}).items():
        idx = np.asarray(idx, np.int64)
        if idx.size == 0:
            raise HumanModelError(f"vertex part {name!r} is empty")
        out[name] = _mean_p95(d[idx])
    return out


def chamfer(a, b) -> dict:
    """Nearest-point distances both ways between two point sets (the chamfer distance's two halves).

    Parameters
    ----------
    a, b : (N, 3) and (M, 3) float64
        E.g. the model's and the true body's vertices.

    Returns
    -------
    dict
        ``a_to_b`` and ``b_to_a``: ``{"mean", "p95", "max"}`` of each point's
        distance to the nearest point of the other set; ``mean``: the average
        of the two means (the symmetric chamfer distance).
    """
    pa = _vertices(a, "first point set")
    pb = _vertices(b, "second point set")
    ab, _ = cKDTree(pb).query(pa)
    ba, _ = cKDTree(pa).query(pb)
    out = {"a_to_b": _mean_p95(ab), "b_to_a": _mean_p95(ba)}
    out["mean"] = 0.5 * (out["a_to_b"]["mean"] + out["b_to_a"]["mean"])
    return out


def inside_polygon(points_xy, polygon_xy) -> np.ndarray:
    """Even-odd test: which points lie inside a closed polygon.

    Parameters
    ----------
    points_xy : (N, 2) float
    polygon_xy : (K, 2) float
        Closed loop (last vertex connects to the first; not repeated).

    Returns
    -------
    (N,) bool
    """
    p = _points(points_xy, "points")
    poly = _points(polygon_xy, "polygon")
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    inside = np.zeros(len(p), bool)
    for start in range(0, len(p), 512):  # bounded memory: 512 x K crossings at a time
        px, py = p[start:start + 512, 0:1], p[start:start + 512, 1:2]
        straddle = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside[start:start + 512] = np.sum(straddle & (px < x_cross), axis=1) % 2 == 1
    return inside


def contour_gap(generated_xy, real_xy) -> dict:
    """The largest gap and the signed bias of a contour against the real one, beside the mean Diff.

    - ``max_gap``: the largest distance from a real-contour point to the
      nearest generated-contour point (truth -> contour, the one-sided
      Hausdorff distance): a hand cut off at the wrist shows here, however
      good the mean is.
    - ``mean_signed``: the mean over the generated points of their distance
      to the real contour, negative where the point lies inside the real
      contour (the contour shrinks), positive outside.
    - ``diff``: :func:`contour_diff` (generated -> real), for reference.

    Parameters
    ----------
    generated_xy : (N, 2) float
        Generated contour points, ``(x, y)`` pixels.
    real_xy : (M, 2) float
        The real contour as a closed loop (its order defines the inside).

    Returns
    -------
    dict
        ``max_gap``, ``mean_signed``, ``diff`` (pixels), ``inside_fraction``
        (share of generated points inside the real contour).
    """
    gen = _points(generated_xy, "generated contour")
    real = _points(real_xy, "real contour")
    d_gen, _ = cKDTree(real).query(gen)
    d_real, _ = cKDTree(gen).query(real)
    inside = inside_polygon(gen, real)
    signed = np.where(inside, -d_gen, d_gen)
    return {"max_gap": float(d_real.max()), "mean_signed": float(signed.mean()), "diff": float(d_gen.mean()),
            "inside_fraction": float(inside.mean())}


def bone_length_errors(joints, true_joints, *, names=None, parents=None) -> dict:
    """Bone lengths of a rig's joints against the true ones (independent of where the rig is placed).

    Parameters
    ----------
    joints, true_joints : (J, 3) float64
        One unit; any frames (lengths do not depend on them).
    names : sequence of str, optional
        Joint names in row order (default ``skeleton.JOINT_NAMES``).
    parents : dict, optional
        Joint name -> parent name or None (default ``skeleton.JOINT_PARENTS``).

    Returns
    -------
    dict
        ``per_bone``: ``"Parent-Child"`` -> signed length error (model - truth);
        ``mean_abs``, ``max_abs``: of the absolute errors; ``mean_relative``:
        mean of |error| / true length.
    """
    from .skeleton import JOINT_NAMES, JOINT_PARENTS

    names = list(JOINT_NAMES if names is None else names)
    parents = JOINT_PARENTS if parents is None else parents
    j = _vertices(joints, "joints")
    t = _vertices(true_joints, "true joints")
    if j.shape != t.shape or len(j) != len(names):
        raise HumanModelError(f"joints {j.shape} and true joints {t.shape} must both have {len(names)} rows")
    per_bone, rel = {}, []
    for child, parent in parents.items():
        if parent is None:
            continue
        c, p = names.index(child), names.index(parent)
        true_len = float(np.linalg.norm(t[c] - t[p]))
        err = float(np.linalg.norm(j[c] - j[p])) - true_len
        per_bone[f"{parent}-{child}"] = err
        if true_len > 0:
            rel.append(abs(err) / true_len)
    errs = np.abs(np.array(list(per_bone.values())))
    return {"per_bone": per_bone, "mean_abs": float(errs.mean()), "max_abs": float(errs.max()),
            "mean_relative": float(np.mean(rel)) if rel else float("nan")}


def fractional_alpha_per_contour_point(alpha, contour_xy) -> float:
    """Edge softness of a matte: pixels with 0 < alpha < 1, per point of its 0.5 contour.

    A box-filtered render has fewer than one fractional pixel per contour
    point; a camera (a wider pixel filter, defocus) has more.

    Parameters
    ----------
    alpha : (H, W) float in [0, 1]
    contour_xy : (K, 2) float

    Returns
    -------
    float
    """
    a = _alpha01(alpha, "alpha")
    c = _points(contour_xy, "contour")
    return float(((a > 0) & (a < 1)).sum() / len(c))


#: An internal name in a message: a snake_case identifier (``left_wrist_to_left_ankle``, ``hand_l``) that is
#: not a file name (``body_index.png`` names the user's file and is allowed).
_INTERNAL_NAME = re.compile(r"(?<![\w./\\-])[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)+(?![\w.]*\.[A-Za-z]{2,4}\b)(?![\w(])")
#: Other marks of an internal error leaking into a message.
_INTERNAL_MARKS = ("Traceback", "array(", "self.", "None", "nan", "dtype", ".py")


def refusal_clarity(error) -> tuple[bool, str]:
    """Whether an error refusing a capture is a clear message about the capture.

    Clear means: a ``HumanModelError`` (not an internal exception), with a
    message of at least a few words, that names no internal identifier
    (no snake_case name such as ``left_wrist_to_left_ankle`` that is not a
    file name) and carries no trace of code (``Traceback``, ``array(``,
    ``dtype``, ``.py``, ``None``, ``nan``...).

    Parameters
    ----------
    error : BaseException or None
        What the pipeline raised (None: it did not refuse).

    Returns
    -------
    (bool, str)
        Clear or not, and why not (empty when clear).
    """
    if error is None:
        return False, "not refused: the capture was accepted"
    if not isinstance(error, HumanModelError):
        return False, f"internal error {type(error).__name__}"
    msg = str(error)
    if len(msg.split()) < 4:
        return False, "message too short to say what was wrong"
    names = _INTERNAL_NAME.findall(msg)
    if names:
        return False, f"names internal identifiers: {', '.join(sorted(set(names)))}"
    marks = [m for m in _INTERNAL_MARKS if m in msg]
    if marks:
        return False, f"carries code: {', '.join(marks)}"
    return True, ""
