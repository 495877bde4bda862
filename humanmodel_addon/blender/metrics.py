"""Measures of one result against a simulated capture's ground truth (pure: numpy, cv2, core).

Used by the panel's Result section and the batch report. Frames: the truth
joints are in the depth camera frame; they are brought to the color camera
frame with the capture's calibration, the frame the placement was fitted in.
"""
from __future__ import annotations

import pathlib

import cv2
import numpy as np

from ..core.evaluation import contour_diff, contour_diff_masks
from ..core.raster import quads_to_triangles, rasterize
from ..core.reshaping import color_frame_joints, repose_rotations
from ..core.skeleton import JOINT_NAMES
from ..core.template import pose_transforms


def load_truth_if_any(folder):
    """The simulator's truth when ``folder`` has a ``truth/`` folder, else None."""
    from ..core.simulator import TRUTH_FOLDER, load_truth

    if folder and (pathlib.Path(folder) / TRUTH_FOLDER / "participant.json").is_file():
        return load_truth(folder)
    return None


def rig_joints_camera(template, result, capture, *, posed: bool) -> np.ndarray:
    """(20, 3) joints of the refit rig in the color camera frame, metres.

    ``posed=False``: the rest-pose rig placed by the reshaping's similarity.
    ``posed=True``: additionally the limbs turned to the capture's skeleton
    (``reshaping.repose_rotations`` about the refit bone heads), as the rig
    would be posed to follow the person.
    """
    joints = template.joint_positions(result.bone_heads, result.bone_tails)
    if posed:
        placement = result.reshape.placement
        rot = repose_rotations(template, color_frame_joints(capture), placement)
        transforms = pose_transforms(template, rot, heads=result.bone_heads)
        h = np.column_stack([joints, np.ones(len(joints))])
        joints = np.einsum("nij,nj->ni", transforms[template.kinect_bones], h)[:, :3]
    return result.reshape.placement.apply(joints)


def truth_joints_camera(truth, capture) -> np.ndarray:
    """(20, 3) true joints in the reported color camera frame, as the pipeline sees them, metres.

    See ``core.simulator.as_reported_camera``: the deliberate misregistration
    of the simulated capture is taken out, so the error is the rig's.
    """
    from ..core.simulator import true_joints_as_reported

    return true_joints_as_reported(truth, capture)


def model_mask(template, result, capture) -> np.ndarray:
    """(H, W) bool silhouette of the placed model in the color image."""
    cam = result.reshape.placement.apply(result.vertices)
    k = capture.calibration.color
    xy, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k.matrix(),
                              np.asarray(k.distortion, np.float64))
    tri = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    r = rasterize(xy.reshape(-1, 2), cam[:, 2], tri, width=k.width, height=k.height)
    return r.triangle >= 0


def measure(template, result, capture, truth) -> dict:
    """Metrics of a result: contour Diff (px) of the silhouette and of the model, joint errors (m)."""
    out: dict = {}
    if truth is None:
        return out
    if result.silhouette is not None:
        out["silhouette_contour_diff_px"] = float(contour_diff(result.contour, truth.contour))
    try:
        out["model_contour_diff_px"] = float(contour_diff_masks(model_mask(template, result, capture),
                                                                np.asarray(truth.alpha) >= 0.5))
    except Exception as err:  # a metric must not sink the result
        out["model_contour_diff_error"] = f"{type(err).__name__}: {err}"
    true_j = truth_joints_camera(truth, capture)
    for label, posed in (("rest", False), ("posed", True)):
        try:
            err = np.linalg.norm(rig_joints_camera(template, result, capture, posed=posed) - true_j, axis=1)
        except Exception as e:  # e.g. an untracked limb joint
            out[f"joint_error_{label}_error"] = f"{type(e).__name__}: {e}"
            continue
        out[f"joint_error_{label}_mean_m"] = float(np.mean(err))
        out[f"joint_error_{label}_max_m"] = float(np.max(err))
        out[f"joint_error_{label}_m"] = {n: float(e) for n, e in zip(JOINT_NAMES, err)}
    return out
