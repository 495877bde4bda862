"""Measures of one result against a simulated capture's ground truth (pure: numpy and the core).

Used by the panel's Result section and the batch report; the same measures as
``make bench`` (core/evaluation.py). The true joints are compared as the
pipeline sees them (``core.simulator.true_joints_as_reported``).
"""
from __future__ import annotations

import pathlib

import numpy as np

from .evaluation import contour_diff
from .raster import quads_to_triangles
from .skeleton import JOINT_NAMES


def load_truth_if_any(folder):
    """The simulator's truth when ``folder`` has a ``truth/`` folder, else None."""
    from .simulator import TRUTH_FOLDER, load_truth

    if folder and (pathlib.Path(folder) / TRUTH_FOLDER / "participant.json").is_file():
        return load_truth(folder)
    return None


def rig_joints_camera(template, result) -> np.ndarray:
    """(20, 3) joints of the refit rig (rest pose) placed by the reshaping's similarity, color camera, metres.

    Without the ``repose`` option the reshaping fits the participant's limb
    angles into the rest shape, so the rest-pose rig is the one to compare.
    """
    joints = template.joint_positions(result.bone_heads, result.bone_tails)
    return result.reshape.placement.apply(joints)


def truth_joints_camera(truth, capture) -> np.ndarray:
    """(20, 3) true joints in the reported color camera frame, as the pipeline sees them, metres.

    See ``core.simulator.as_reported_camera``: the deliberate misregistration
    of the simulated capture is taken out, so the error is the rig's.
    """
    from .simulator import true_joints_as_reported

    return true_joints_as_reported(truth, capture)


def measure(template, result, capture, truth) -> dict:
    """Metrics of a result against the simulator's truth, as ``make bench`` measures them.

    ``silhouette_contour_diff_px`` (§6.3.1), ``model_contour_diff_px`` (§6.3.2:
    the model rendered in the capture camera, head, hands and feet left out)
    and the refit rig's joints against the true joints (metres); beside them the
    figures that cannot flatter (``core.evaluation``): the silhouette's largest
    gap and signed bias (px), the same-vertex 3D error (``vertex_mean_mm``,
    ``vertex_p95_mm``, ``head_vertex_mean_mm``) and the bone length error.
    """
    from .evaluation import (bone_length_errors, contour_gap, end_part_filter, model_contour_diff, model_coverage,
                             vertex_errors)
    from .reshaping import model_camera_vertices

    out: dict = {}
    if truth is None:
        return out
    if result.silhouette is not None:
        out["silhouette_contour_diff_px"] = float(contour_diff(result.contour, truth.contour))
        gap = contour_gap(result.contour, truth.contour)
        out["silhouette_max_gap_px"] = gap["max_gap"]
        out["silhouette_mean_signed_px"] = gap["mean_signed"]
    try:
        cam = model_camera_vertices(result.reshape, template, capture)  # posed when it was reposed
        tri = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
        cov = model_coverage(cam, tri, capture.calibration.color)
        out["model_contour_diff_px"] = float(model_contour_diff(cov, truth.contour,
                                                                exclude=end_part_filter(capture, truth.joints))["diff"])
        # the same vertex of the true body (one topology), as the bench's reshaping section measures it
        from .simulator import as_reported_camera

        parts = {"head": template.part_vertices("head")}
        ve = vertex_errors(cam, as_reported_camera(truth.vertices_camera, truth, capture), parts=parts)
        out["vertex_mean_mm"] = 1000 * ve["all"]["mean"]
        out["vertex_p95_mm"] = 1000 * ve["all"]["p95"]
        out["head_vertex_mean_mm"] = 1000 * ve["head"]["mean"]
    except Exception as err:  # a metric must not sink the result
        out["model_contour_diff_error"] = f"{type(err).__name__}: {err}"
    err = np.linalg.norm(rig_joints_camera(template, result)
                         - truth_joints_camera(truth, capture), axis=1)
    out["joint_error_rest_mean_m"] = float(np.mean(err))
    out["joint_error_rest_max_m"] = float(np.max(err))
    out["joint_error_rest_m"] = {n: float(e) for n, e in zip(JOINT_NAMES, err)}
    out["bone_length_error_mean_m"] = bone_length_errors(rig_joints_camera(template, result),
                                                         truth_joints_camera(truth, capture))["mean_abs"]
    return out
