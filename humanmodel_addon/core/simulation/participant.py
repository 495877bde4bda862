"""One simulated capture, stage by stage: who, body, pose, camera, color, depth, tracking, truth."""
from __future__ import annotations

import dataclasses
from typing import Callable, Optional

import numpy as np

from ..camera import project_points
from ..capture import Capture
from ..capture_folder import calibration_to_json
from ..errors import HumanModelError
from ..skeleton import JOINT_NAMES
from ..template import Template, load_template
from .body import shape_body
from .color import BackgroundProvider, procedural_background, render_color
from .depth import render_depth
from .kinect import place_camera
from .params import SimulatorParams
from .population import Stratum, participant_seeds, population_strata, sample_participant
from .pose import pose_body
from .realism import STREAM, sample_realism
from .tracking import track
from .truth import Truth, corner_points, iso_contour, start_at_head

#: A target source: macro target name -> (indices, OBJ-frame offsets); see ``simulation.shape``.
TargetSource = Callable[[str], tuple]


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
    part = sample_participant(rng, params, stratum)
    part["seed"] = int(seed)
    real = sample_realism(np.random.default_rng([int(seed), STREAM]), params)
    if stratum is not None:
        real["face_tracked"] = stratum.face_tracked
    if pose_targets is not None:
        real["pose_targets"] = dict(pose_targets)
    if camera is not None:
        part["camera"].update(camera)
    part["realism"] = real

    body = shape_body(template, part, real, params, targets, rng)
    posed = pose_body(template, body, part, real)
    view = place_camera(posed.vertices, part, real, params.misregistration, fit_in_frame=fit_in_frame)
    color, alpha, surface_color = render_color(body, view, posed.joints, part, real, params, background, rng)
    depth, body_index = render_depth(body.triangles, view, part, real, params, seed, rng)
    joints_depth, joints, face = track(template, body, posed, view, part, rng)

    device = {"kinect_v2": "simulator-kinect-v2", "azure": "simulator-azure"}.get(real.get("depth_model"),
                                                                                   "simulator-kinect-v1")
    capture = Capture(color=color, depth=depth, body_index=body_index, joints=joints, calibration=view.reported,
                      face=face if real["face_tracked"] else None,
                      timestamps={"color": 0.0, "depth": 0.0, "skeleton": 0.0}, device=device, source="")

    # ---- ground truth
    contour = iso_contour(alpha, level=0.5)
    true_cal = view.true
    j_color = project_points(joints_depth @ true_cal.rotation.T + true_cal.translation, true_cal.color.matrix())
    contour = start_at_head(contour, j_color[JOINT_NAMES.index("Head")])
    try:
        corners = corner_points(contour, {n: j_color[JOINT_NAMES.index(n)] for n in
                                          ("HandLeft", "FootLeft", "FootRight", "HandRight")})
    except HumanModelError as err:
        if fit_in_frame and pose_targets is None:
            raise
        corners = {}  # a must-refuse capture (hands on the body, cut off): no armpits or crotch to mark
        part["corners_missing"] = str(err)
    part["height_m"] = float(np.ptp(posed.vertices[:, 2]))
    part["calibration_true"] = calibration_to_json(true_cal)
    part["calibration_reported"] = calibration_to_json(view.reported)
    part["misregistration"] = dataclasses.asdict(view.misregistration)
    part["noise"] = {"depth_sigma_mm": f"{params.depth_noise_mm_at_1m} * (z / 1 m)^2",
                     "edge_hole_band_px": params.edge_hole_band_px, "edge_hole_rate": params.edge_hole_rate,
                     "mask_ragged_px": params.mask_ragged_px, "color_noise": params.color_noise,
                     "depth_quantisation_mm": 1}
    part["supersample"] = params.supersample
    part["pixel_filter_px"] = params.pixel_filter_px
    truth = Truth(alpha=alpha.astype(np.float32), contour=contour, vertices_camera=view.points_color,
                  joints=joints_depth, surface_color=surface_color, corners=corners, participant=part)
    return capture, truth


def simulate_population(seed: int, count: int, *, params: SimulatorParams = SimulatorParams(),
                        background: Optional[BackgroundProvider] = None, targets: Optional[TargetSource] = None,
                        template: Optional[Template] = None) -> list[tuple[Capture, Truth]]:
    """``count`` participants from the seeds of :func:`participant_seeds`."""
    template = load_template() if template is None else template
    return [simulate_participant(s, params=params, background=background, targets=targets, template=template,
                                 stratum=st)
            for s, st in zip(participant_seeds(seed, count), population_strata(seed, count, params))]
