"""Scene-level settings and status shown in the sidebar panel.

The Advanced parameters mirror the core's frozen dataclasses; their defaults
are read from those dataclasses (the dissertation's values), so "Reset
Parameters" and the core can never disagree.
"""
from __future__ import annotations

import dataclasses

import bpy

from ..core.contour_matching import MatchingParams
from ..core.pipeline import PipelineParams
from ..core.reshaping import ReshapeParams
from ..core.segmentation import SegmentationParams
from ..core.silhouette import SilhouetteParams
from ..core.texture import TextureParams

_S, _G, _M, _R, _P = SilhouetteParams(), SegmentationParams(), MatchingParams(), ReshapeParams(), PipelineParams()
_T = TextureParams()

#: Advanced property -> (dataclass path in PipelineParams, field).
PARAM_FIELDS = {
    "trimap_window": ("silhouette", "trimap_window"),
    "matting_iterations": ("silhouette", "iterations"),
    "matting_beta": ("silhouette", "beta"),
    "smooth_radius": ("silhouette", "smooth_radius"),
    "smooth_sigma": ("silhouette", "smooth_sigma"),
    "alpha_threshold": ("silhouette", "threshold"),
    "estimate_shift": ("silhouette", "estimate_shift"),
    "shift_r": ("silhouette", "shift_r"),
    "interval_px": ("reshape.segmentation", "interval_px"),
    "head_radius_px": ("reshape.segmentation", "head_radius_px"),
    "hand_foot_radius_px": ("reshape.segmentation", "hand_foot_radius_px"),
    "sigma_p": ("reshape.matching", "sigma_p"),
    "sigma_n": ("reshape.matching", "sigma_n"),
    "sigma_c": ("reshape.matching", "sigma_c"),
    "reshape_mode": ("reshape", "mode"),
    "repose": ("reshape", "repose"),
    "contour_joints": ("reshape", "contour_joints"),
    "limb_guide": ("reshape", "limb_guide"),
    "depth_joints": ("reshape", "depth_joints"),
    "texture_retouch": ("texture", "retouch"),
    "texture_margin_px": ("texture", "margin_px"),
    "texture_min_cos": ("texture", "min_cos"),
    "texture_mirror_fill": ("texture", "mirror_fill"),
    "texture_size": ("", "texture_size"),
    "seed": ("", "seed"),
}


class HumanModelParams(bpy.types.PropertyGroup):
    """The pipeline parameters (Advanced section)."""

    trimap_window: bpy.props.IntProperty(name="Trimap Window", default=_S.trimap_window, min=1, max=31,
                                         description="w of §5.2.2.2: unknown band width, pixels")
    matting_iterations: bpy.props.IntProperty(name="Matting Rounds", default=_S.iterations, min=1, max=20,
                                              description="SampleMatch rounds of the matting (§3.3)")
    matting_beta: bpy.props.FloatProperty(name="Window Decay β", default=_S.beta, min=0.01, max=1.0,
                                          description="Eq. 3.6 window decay")
    smooth_radius: bpy.props.IntProperty(name="Smoothing Radius", default=_S.smooth_radius, min=0, max=20,
                                         description="Eq. 5.2 radius, pixels")
    smooth_sigma: bpy.props.FloatProperty(name="Smoothing σ", default=_S.smooth_sigma, min=0.1, max=10.0,
                                          description="Eq. 5.2 sigma")
    alpha_threshold: bpy.props.IntProperty(name="Alpha Threshold", default=_S.threshold, min=1, max=254,
                                           description="Alpha threshold on 0..255 for the contour")
    estimate_shift: bpy.props.BoolProperty(name="Estimate Shift", default=_S.estimate_shift,
                                           description="Estimate the eq. 5.1 misregistration shift from the "
                                                       "capture's own edges")
    shift_r: bpy.props.FloatProperty(name="Shift r", default=_S.shift_r, min=0.0, max=20.0,
                                     description="Eq. 5.1 r in pixels (when not estimated)")
    interval_px: bpy.props.FloatProperty(name="Contour Interval", default=_G.interval_px, min=0.5, max=20.0,
                                         description="Resampling interval, pixels (§5.3.1.1)")
    head_radius_px: bpy.props.FloatProperty(name="Head Radius", default=_G.head_radius_px, min=1.0, max=400.0,
                                            description="§5.3.1.2, pixels at the reference distance")
    hand_foot_radius_px: bpy.props.FloatProperty(name="Hand/Foot Radius", default=_G.hand_foot_radius_px,
                                                 min=1.0, max=400.0, description="§5.3.1.2, pixels")
    sigma_p: bpy.props.FloatProperty(name="σ_P", default=_M.sigma_p, min=1e-3, max=10.0,
                                     description="Eq. 3.7 position sigma")
    sigma_n: bpy.props.FloatProperty(name="σ_N", default=_M.sigma_n, min=1e-3, max=10.0,
                                     description="Eq. 3.7 normal sigma")
    sigma_c: bpy.props.FloatProperty(name="σ_C", default=_M.sigma_c, min=1e-4, max=10.0,
                                     description="Eq. 3.8 collinear-ratio sigma")
    reshape_mode: bpy.props.EnumProperty(
        name="Matching", default=_R.mode,
        items=[("segmented", "Segmented (8 paths)", "The dissertation's segmented matching"),
               ("kraevoy", "One Path (Kraevoy)", "The baseline of Table 6.2")])
    repose: bpy.props.BoolProperty(name="Repose Limbs", default=_R.repose,
                                   description="Pose the template's limbs to the capture's joint angles first")
    contour_joints: bpy.props.BoolProperty(
        name="Ends From Outline", default=_R.contour_joints,
        description="Place the head, hands and feet by their outline in the silhouette instead of by the "
                    "skeleton's joints alone (the sensor's depth is kept)")
    limb_guide: bpy.props.BoolProperty(
        name="Limb Guide", default=_R.limb_guide,
        description="Seek each limb anchor's contour point where the participant's joints put the limb "
                    "(turned and stretched), not where the template's proportions put it; not used with "
                    "Repose Limbs")
    depth_joints: bpy.props.BoolProperty(
        name="Joint Depth From Image", default=_R.depth_joints,
        description="Re-measure the shoulders', knees' and ankles' depth on the depth image (needs the "
                    "capture's body mask) instead of trusting the skeleton's")
    texture_retouch: bpy.props.BoolProperty(
        name="Retouch Texture", default=_T.retouch,
        description="Keep the texture's samples inside the person (Fig. 6.8); off: the plain projection")
    texture_margin_px: bpy.props.IntProperty(
        name="Retouch Margin", default=_T.margin_px, min=0, max=20,
        description="The person region is eroded by this many pixels before samples are moved into it")
    texture_min_cos: bpy.props.FloatProperty(
        name="Grazing Limit", default=_T.min_cos, min=-1.0, max=0.99,
        description="Smallest cosine between the surface and the view for a texel to count as seen")
    texture_mirror_fill: bpy.props.BoolProperty(
        name="Mirror Unseen Texture", default=_T.mirror_fill,
        description="Fill the unseen back with the front's mirrored colours of the same body part (not the "
                    "head); off: every unseen texel by pull-push")
    texture_size: bpy.props.IntProperty(name="Texture Size", default=_P.texture_size, min=64, max=8192)
    seed: bpy.props.IntProperty(name="Seed", default=_P.seed, min=0)

    def to_params(self) -> PipelineParams:
        """The PipelineParams these settings stand for."""
        import numpy as np

        params = PipelineParams()
        groups: dict = {}
        for prop, (path, field) in PARAM_FIELDS.items():
            value = getattr(self, prop)
            default = _default(path, field)
            # Blender stores floats as float32: a value that is the default's float32 is the default itself,
            # so untouched settings pass the dissertation's exact constants to the core.
            if isinstance(default, float) and np.float32(default) == np.float32(value):
                value = default
            groups.setdefault(path, {})[field] = value
        sil = dataclasses.replace(params.silhouette, **groups["silhouette"])
        seg = dataclasses.replace(params.reshape.segmentation, **groups["reshape.segmentation"])
        match = dataclasses.replace(params.reshape.matching, **groups["reshape.matching"])
        reshape = dataclasses.replace(params.reshape, segmentation=seg, matching=match, **groups["reshape"])
        tex = dataclasses.replace(params.texture, **groups["texture"])
        return dataclasses.replace(params, silhouette=sil, reshape=reshape, texture=tex, **groups[""])


def _default(path: str, field: str):
    obj = PipelineParams()
    for part in filter(None, path.split(".")):
        obj = getattr(obj, part)
    return getattr(obj, field)


def _is_mesh(self, obj):
    return obj.type == "MESH"


class HumanModelSceneProperties(bpy.types.PropertyGroup):
    """State of the HumanModel workflow for one scene."""

    status: bpy.props.StringProperty(name="Status", default="Ready")
    template_body: bpy.props.PointerProperty(
        name="Template", type=bpy.types.Object, poll=_is_mesh,
        description="The rigged mesh to personalise (empty = the active mesh, or the one HumanModel body)")
    capture_path: bpy.props.StringProperty(name="Capture", default="", subtype="DIR_PATH",
                                           description="Where the current capture was loaded from")
    params: bpy.props.PointerProperty(type=HumanModelParams)
    texture_uv_map: bpy.props.StringProperty(
        name="Texture UV Map", default="",
        description="The UV map the texture is baked into (empty: the one used for rendering)")
    texture_faces: bpy.props.EnumProperty(
        name="Texture On", default="ASSIGN",
        items=[("ASSIGN", "The Body's Faces", "Assign the texture's material to every face (Reset gives the faces "
                                              "their own materials back)"),
               ("ADD", "A New Slot Only", "Keep your materials on the faces; the texture's material is added as "
                                          "a slot for you to assign")])
    show_advanced: bpy.props.BoolProperty(name="Advanced", default=False)
    keep_template_size: bpy.props.BoolProperty(
        name="Keep Template Size", default=False,
        description="Apply the participant's shape at the template's size instead of the participant's real "
                    "size (either way the feet stand on the rig's floor, Z = 0 of the armature)")
    auto_build: bpy.props.BoolProperty(
        name="Build When Captured", default=False,
        description="Start Build HumanModel as soon as the live capture is taken (the fully automatic flow of §6.1)")


CLASSES = (HumanModelParams, HumanModelSceneProperties)


def register():
    bpy.types.Scene.humanmodel = bpy.props.PointerProperty(type=HumanModelSceneProperties)


def unregister():
    del bpy.types.Scene.humanmodel
