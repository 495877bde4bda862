"""The stages in order, as a generator of progress steps.

``run_steps`` yields a :class:`Progress` after each stage so a modal operator
can redraw, show status text and cancel between stages; it returns the
:class:`PipelineResult`. :func:`run` drives it synchronously (tests, the batch
script, Blender's background mode).

Stages (``STAGES``, one entry each; ARCHITECTURE.md has their inputs and
outputs): capture (scaled to the work budget, its plausibility checked) →
prepare (the template's anchors, encoding and UV layout, cached) → pose (the
pose gate) → repair (a body mask and skeleton estimated where the capture has
none) → silhouette (§5.2.2) → the reshaping (``reshaping.py``): segmentation
(§5.3.1) → end parts → matching (§3.4) → targets → decoding (§3.5) → front
surface → texture (§5.2, §6.3.3) → rig (bone ends recomputed from the
template's rules over the new vertices). ``PipelineResult.timings`` has the
seconds of each.
"""
from __future__ import annotations

import dataclasses
import pathlib
import time
from typing import TYPE_CHECKING, Callable, Generator, Optional

import numpy as np

from .anchors import Anchors, anchors_for
from .blas_threads import one_blas_thread
from .capture import Capture, rescale_pixels
from .errors import HumanModelError
from .mean_value import Encoding
from .measurements import (BodyMeasures, camera_stretch, color_focal_error, derive_measures, measure_body,
                           model_at_size)
from .plausibility import PlausibilityParams, check_capture
from .pose import PoseParams, match_pose, template_pose_ranges
from . import memory, reshaping
from .reshaping import ReshapeParams, ReshapeResult, template_encoding
from .rough_mask import check_person_in_color_view
from .silhouette import Silhouette, SilhouetteParams, extract_silhouette, rough_silhouette
from .texture import TextureParams, TextureResult, bake_side, make_texture, uv_layout
from .template import SHIPPED_ANCHORS, SHIPPED_TEMPLATE, Template, evaluate_bone_rules, load_template
from .work_budget import WorkBudget, working_capture

if TYPE_CHECKING:  # imported where it is used: only the shipped template has one
    from .body_prior import ShapeSpace

# A run touches a few hundred megabytes of new arrays: none of them stalls on the kernel's huge-page
# compaction (memory.py; the first Build of a process ran 0.4-0.9 s faster without).
memory.avoid_hugepage_stalls()

#: Stage names in order, with the status text shown while each runs.
STAGES = (
    ("capture", "Checking the capture (its size and plausibility)"),
    ("prepare", "Preparing the template (anchors, encoding, UV layout)"),
    ("pose", "Checking the pose"),
    ("repair", "Completing the capture (a body mask or skeleton it lacks)"),
    ("silhouette", "Extracting the silhouette (trimap, matting, contour)"),
    ("segmentation", "Placing the template and segmenting the contour"),
    ("end_parts", "Refitting the head, hands and feet to the depth image and the outline"),
    ("matching", "Matching the template's anchors to the contour"),
    ("targets", "Placing the anchor targets"),
    ("decoding", "Decoding the shape (mean-value deformation)"),
    ("front_surface", "Putting the body's front on the depth image"),
    ("texture", "Projecting and baking the texture"),
    ("rig", "Fitting the rig to the new body"),
)

#: The reshaping's stages (``reshaping.py``), whose seconds ``ReshapeResult.timings`` keeps.
RESHAPE_STAGES = ("segmentation", "end_parts", "matching", "targets", "decoding", "front_surface")


#: The color image size the template's UV layout is prepared for (Kinect v1's, the sample's), (H, W).
KINECT_V1_COLOR_SHAPE = (480, 640)


@dataclasses.dataclass(frozen=True)
class PipelineParams:
    """Parameters of every stage, with the dissertation's defaults.

    ``pose`` and ``pose_gate``: the capture's skeleton is compared with the
    template's initial pose (:func:`check_pose`, the same test as live
    capture) before any stage runs; ``pose_gate=False`` skips it (a contour
    an artist corrected, research runs).

    ``focal_correction``: the real size also undoes the color camera's
    focal-length error, measured by fitting the depth image's outline mapped
    into the color image to the contour (``measurements.color_focal_error``,
    ``measurements.camera_stretch``). The reported focal length of a Kinect's
    color camera is often ~2 % long, which makes the model ~2 % small across
    the view: the whole height shortfall of the tuning population (-27 mm
    signed without it). False keeps the model at the size the color image
    gives.

    ``texture``: the texture stage's options (retouching, fill, visibility);
    ``texture_size`` the atlas side it delivers.
    """

    silhouette: SilhouetteParams = SilhouetteParams()
    reshape: ReshapeParams = ReshapeParams()
    texture: TextureParams = TextureParams()
    texture_size: int = 2048
    seed: int = 0
    pose: PoseParams = PoseParams()
    pose_gate: bool = True
    budget: WorkBudget = WorkBudget()
    plausibility: PlausibilityParams = PlausibilityParams()
    focal_correction: bool = True


@dataclasses.dataclass(frozen=True)
class Progress:
    """One step of the pipeline: which stage finished, how far along, what comes next."""

    stage: str
    fraction: float
    message: str
    seconds: float


@dataclasses.dataclass(frozen=True)
class PipelineResult:
    """Everything the pipeline produced for one capture.

    Attributes
    ----------
    vertices : (V, 3) float64
        The participant's shape, template object space, rest pose.
    bone_heads, bone_tails : (B, 3) float64
        The rig recomputed from the template's bone rules over ``vertices``.
    silhouette : Silhouette or None
        None when a contour was given (e.g. the simulator's true contour).
    contour : (K, 2) float64
        The contour the model was fitted to.
    reshape : ReshapeResult
    texture : TextureResult or None
        The texture stage's result, None if skipped.
    timings : dict of str to float
        Seconds per stage (``STAGES``' names, in order; they sum to the run's time).
    warnings : list of str
    capture : Capture or None
        The capture as the stages saw it: at its working resolution
        (``work_budget``), with repairs (``plausibility``) and estimated
        pieces; ``contour`` and the silhouette are in its color pixels.
    scale : float
        The participant's size over the template's (the placement's scale):
        what *Apply* multiplies ``vertices`` by to write the participant at real
        size (``measurements.model_at_size``).
    measurements : dict of str to float or None
        The body measurements of the real-size body, metres
        (``measurements.MEASUREMENT_NAMES``); None when the template has no
        measurement rules.
    stretch : (3, 3) float64 or None
        What the real size applies with ``scale``: the color camera's focal
        error (``focal_error``) undone across the view
        (``measurements.camera_stretch``; identity when it was not measured).
    focal_error : float or None
        The color camera's relative focal-length error, measured
        (``measurements.color_focal_error``); None when not measured (no depth
        or body index, a per-pixel depth→color map, outlines that disagree, or
        ``PipelineParams.focal_correction`` off).
    """

    vertices: np.ndarray
    bone_heads: np.ndarray
    bone_tails: np.ndarray
    silhouette: Optional[Silhouette]
    contour: np.ndarray
    reshape: ReshapeResult
    texture: Optional[TextureResult]
    timings: dict
    warnings: list
    capture: Optional[Capture] = None
    scale: float = 1.0
    measurements: Optional[dict] = None
    stretch: Optional[np.ndarray] = None
    focal_error: Optional[float] = None


@dataclasses.dataclass
class PreparedTemplate:
    """A template with its anchors and encoding, ready for any number of captures.

    ``cache_dir`` is where its template-only data (encoding, UV layout) is kept
    on disk; None keeps the UV layout in memory only.
    ``measures`` are its body-measurement rules (``measurements.derive_measures``),
    None for a template without the bones they are defined on; ``shape_space``
    the shipped template's body-shape space (``body_prior``), None for others.
    """

    template: Template
    anchors: Anchors
    encoding: Encoding
    cache_dir: Optional[pathlib.Path] = None
    measures: Optional[BodyMeasures] = None
    shape_space: Optional[ShapeSpace] = None


def prepared_uv_layout(template: Template, params: PipelineParams, cache_dir=None):
    """The template's UV layout raster at the side the texture stage bakes a Kinect v1 color image (640×480) at
    (``texture.bake_side`` of ``params``), from the cache folder or made and cached there."""
    return uv_layout(template.face_vertex_counts, template.face_vertices, template.face_uvs,
                     size=bake_side(params.texture_size, KINECT_V1_COLOR_SHAPE, params.texture),
                     cache_dir=None if cache_dir is None else pathlib.Path(cache_dir))


def prepare_template(template: Template | None = None, *, cache_dir: str | pathlib.Path | None = None,
                     anchors_path: str | pathlib.Path | None = None,
                     params: PipelineParams = PipelineParams(), texture_layout: bool = True) -> PreparedTemplate:
    """Load (or take) a template and its cached anchors, mean-value encoding and UV layout.

    The shipped template's anchors come with it; its encoding and its UV
    layout at the side a 640×480 image is baked at (``texture.bake_side``;
    seconds each to compute) are cached
    under ``cache_dir`` on first use, keyed by a hash of the mesh and anchors
    (the layout by a hash of the faces and UVs), so a capture's run does no
    template work. ``texture_layout=False`` leaves the layout to the first
    texture stage.
    """
    if template is None:
        template = load_template(SHIPPED_TEMPLATE)
        anchors_path = anchors_path or SHIPPED_ANCHORS
    elif anchors_path is None and cache_dir is not None:
        anchors_path = pathlib.Path(cache_dir) / "anchors.npz"
    anchors = anchors_for(template, cache_path=anchors_path)
    shape_space = None
    if params.reshape.body_prior:  # the shipped template's (committed beside it); None for another mesh
        from .body_prior import shipped_shape_space

        shape_space = shipped_shape_space(template)
    encoding = template_encoding(template, anchors, cache_dir=cache_dir, params=params.reshape.mean_value)
    cache_dir = None if cache_dir is None else pathlib.Path(cache_dir)
    if texture_layout:
        prepared_uv_layout(template, params, cache_dir)
    try:
        measures = derive_measures(template)
    except HumanModelError:
        measures = None   # a template without the bones the measurements are defined on: no measurements
    return PreparedTemplate(template, anchors, encoding, cache_dir=cache_dir, measures=measures,
                            shape_space=shape_space)


def check_pose(capture: Capture, template: Template, *, params: PoseParams = PoseParams()) -> None:
    """Refuse a capture whose skeleton is not in the template's initial pose (§5.2.2).

    The same comparison as live capture (:func:`pose.match_pose` against the
    template's :func:`pose.template_pose_ranges`), so an imported or saved
    capture meets the rule the capture session applies before it takes a
    shot. A capture without a skeleton passes (its joints are estimated from
    the body mask in the template's pose).

    Raises
    ------
    HumanModelError
        "the person in this capture (…) is not in the template's pose: raise
        your left forearm by about 46° (…)", with the pose matcher's hint.
    """
    if capture.joints is None or not capture.has("joints"):
        return
    match = match_pose(capture.joints, template_pose_ranges(template, params=params), params=params)
    if not match.matched:
        raise HumanModelError(f"the person in this capture ({capture.origin()}) is not in the template's pose, "
                              f"so their outline cannot be matched to it: {match.message}; capture again "
                              "in the pose the template shows (arms held out from the body, legs apart)")


def checked_capture(capture: Capture, template: Template, *, params: PipelineParams = PipelineParams(),
                    contour_given: bool = False) -> tuple[Capture, list]:
    """The repair stage: complete a capture that lacks a body mask or a skeleton.

    (The pose stage before it refused a person not in the template's pose,
    :func:`check_pose`.) A capture without a body mask gets one from its depth
    image (:mod:`.person_mask`, not needed when a contour is given), and one
    without a skeleton gets joints estimated from its body mask and depth
    (:mod:`.skeleton_estimate`).

    Returns
    -------
    capture : Capture
        The same capture, or a completed copy.
    warnings : list of str
        What was estimated, in the user's words.
    """
    warnings = []
    if capture.body_index is None and capture.calibration is not None and not contour_given:
        # No body tracking (an open driver, a TUM or fakenect recording): find the person in the depth image.
        from .person_mask import with_estimated_body_mask

        capture = with_estimated_body_mask(capture)
        warnings.append("the capture had no body mask; the person was found in the depth image")
    if capture.joints is None and capture.body_index is not None and capture.calibration is not None:
        # No skeleton (an open driver, a recording): estimate one from the body mask and depth.
        from .skeleton_estimate import with_estimated_skeleton

        capture = with_estimated_skeleton(capture, template=template)
        warnings.append("the capture had no skeleton; its joints were estimated from the body mask and depth")
    return capture, warnings


def run_steps(capture: Capture, prepared: PreparedTemplate | Callable[[], PreparedTemplate], *,
              params: PipelineParams = PipelineParams(), contour: np.ndarray | None = None,
              texture: bool = True) -> Generator[Progress, None, PipelineResult]:
    """Run the pipeline on one capture, yielding after each stage.

    Parameters
    ----------
    capture : Capture
    prepared : PreparedTemplate or a callable making one
        A callable is called in the "prepare" stage (so the first, slow
        encoding shows as progress).
    contour : (K, 2) float64, optional
        Use this outline instead of extracting the silhouette (the "truth
        contour" comparison, or a contour an artist corrected); color pixels
        of ``capture`` (scaled with it to the working resolution).
    texture : bool
        Run the texture stage.

    The stages run with one BLAS thread (:func:`blas_threads.one_blas_thread`: faster on this work).
    """
    with one_blas_thread():
        return (yield from _run_stages(capture, prepared, params=params, contour=contour, texture=texture))


def _run_stages(capture: Capture, prepared: PreparedTemplate | Callable[[], PreparedTemplate], *,
                params: PipelineParams, contour: np.ndarray | None,
                texture: bool) -> Generator[Progress, None, PipelineResult]:
    """:func:`run_steps`' stages (same arguments)."""
    timings: dict[str, float] = {}
    warnings: list[str] = []
    n = len(STAGES)
    order = {name: i for i, (name, _) in enumerate(STAGES)}

    def step(name: str, t0: float) -> Progress:
        i = order[name]
        timings[name] = time.perf_counter() - t0
        following = STAGES[i + 1][1] if i + 1 < n else "Done"
        return Progress(stage=name, fraction=(i + 1) / n, message=following, seconds=timings[name])

    t0 = time.perf_counter()
    # the work scaled to the budget, then an implausible capture refused before any slow stage runs
    given_size = capture.color.shape[1::-1]
    capture, notes = working_capture(capture, params.budget)
    warnings.extend(notes)
    if contour is not None and notes:
        contour = rescale_pixels(np.asarray(contour, np.float64), given_size, capture.color.shape[1::-1])
    capture, notes = check_capture(capture, params.plausibility)
    warnings.extend(notes)
    yield step("capture", t0)

    t0 = time.perf_counter()
    if callable(prepared):
        prepared = prepared()
    yield step("prepare", t0)
    template, anchors = prepared.template, prepared.anchors

    t0 = time.perf_counter()
    if params.pose_gate:
        if capture.body_index is not None and capture.calibration is not None and contour is None:
            # A person half out of view has a half-guessed skeleton: say so before judging the pose.
            check_person_in_color_view(capture)
        check_pose(capture, template, params=params.pose)
    yield step("pose", t0)

    t0 = time.perf_counter()
    capture, notes = checked_capture(capture, template, params=params, contour_given=contour is not None)
    warnings.extend(notes)
    yield step("repair", t0)

    t0 = time.perf_counter()
    silhouette = None
    shift_line = None
    person_mask = None  # the sensor's body mask in the color image: tells a cut hand from a short one
    if contour is None:
        capture.require("body_index", "calibration", stage="silhouette")
        silhouette = extract_silhouette(capture, params=params.silhouette, seed=params.seed)
        warnings.extend(silhouette.warnings)
        contour = silhouette.contour
        shift_line = silhouette.shift_line
        person_mask = silhouette.rough_mask
    elif capture.body_index is not None and capture.calibration is not None:
        # a given contour: still measure the depth→color shift so the skeleton meets the image
        try:
            rough = rough_silhouette(capture, params=params.silhouette)
            shift_line, person_mask = rough.shift_line, rough.mask
        except HumanModelError as err:
            warnings.append(f"the depth-to-color shift could not be measured ({err}); the skeleton is used as is")
    yield step("silhouette", t0)

    # the reshaping (§5.2, §3.4-3.5), one stage per step (reshaping.py's module docstring)
    rp = params.reshape
    t0 = time.perf_counter()
    reshaping.check_encoding(anchors, prepared.encoding)
    segmented = reshaping.segment(template, anchors, capture, contour, params=rp, shift_line=shift_line)
    if segmented.segmentation is not None:
        warnings.extend(segmented.segmentation.warnings)
    yield step("segmentation", t0)

    t0 = time.perf_counter()
    end_parts = reshaping.refit_end_parts(anchors, capture, segmented, person_mask=person_mask, params=rp)
    if end_parts.fitted is not None:
        warnings.extend(end_parts.fitted.warnings)
    yield step("end_parts", t0)

    t0 = time.perf_counter()
    matches = reshaping.match_anchors(template, anchors, capture, contour, segmented, end_parts.guide_joints,
                                      params=rp)
    yield step("matching", t0)

    t0 = time.perf_counter()
    targets = reshaping.place_anchor_targets(template, anchors, capture, segmented, end_parts, matches)
    yield step("targets", t0)

    t0 = time.perf_counter()
    decoded = reshaping.decode_shape(prepared.encoding, targets, params=rp)
    yield step("decoding", t0)

    t0 = time.perf_counter()
    # the color camera's focal error: the floor the feet stand on is compared with the model in its frame
    focal_error = color_focal_error(capture, contour) if params.focal_correction else None
    front = reshaping.fit_front(template, anchors, capture, decoded.vertices, segmented, params=rp,
                                shift_line=shift_line, shape_space=prepared.shape_space, focal_error=focal_error)
    yield step("front_surface", t0)
    result = reshaping.reshape_result(segmented, end_parts, matches, targets, decoded, front,
                                      {name: timings[name] for name in RESHAPE_STAGES})

    t0 = time.perf_counter()
    tex = None
    if texture:
        # without a matte (a given contour), the contour itself keeps samples inside the person
        tex = make_texture(template, result, capture, silhouette=silhouette, size=params.texture_size,
                           params=params.texture, contour=None if silhouette is not None else contour,
                           cache_dir=prepared.cache_dir)
    yield step("texture", t0)

    t0 = time.perf_counter()
    heads, tails = evaluate_bone_rules(template, result.vertices)
    stretch = camera_stretch(result.placement.rotation, focal_error)
    measured = None
    if prepared.measures is not None:
        sized = model_at_size(template, result.vertices, result.placement.scale,
                              feet=prepared.measures.foot_vertices, stretch=stretch)
        measured = measure_body(prepared.measures, sized.vertices)
    yield step("rig", t0)
    return PipelineResult(vertices=result.vertices, bone_heads=heads, bone_tails=tails, silhouette=silhouette,
                          contour=np.asarray(contour), reshape=result, texture=tex, timings=timings,
                          warnings=warnings, capture=capture,
                          scale=float(result.placement.scale), measurements=measured, stretch=stretch,
                          focal_error=focal_error)


def run(capture: Capture, prepared: PreparedTemplate | Callable[[], PreparedTemplate], *,
        params: PipelineParams = PipelineParams(), contour: np.ndarray | None = None, texture: bool = True,
        on_progress: Callable[[Progress], None] | None = None) -> PipelineResult:
    """Drive :func:`run_steps` to the end; ``on_progress`` sees every step."""
    gen = run_steps(capture, prepared, params=params, contour=contour, texture=texture)
    while True:
        try:
            progress = next(gen)
        except StopIteration as stop:
            if stop.value is None:
                raise HumanModelError("the pipeline stopped without a result")
            return stop.value
        if on_progress is not None:
            on_progress(progress)
