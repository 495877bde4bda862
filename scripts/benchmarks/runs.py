"""Shared pipeline runs of the benchmark population, made once per bench run.

Sections that measure the same models (segmentation, reshaping, texture, rig)
ask for them here, so each participant is modelled once per mode.

Modes
-----
``ours``         the full pipeline as shipped (silhouette, eight-path segmentation, joint depths from the
                 depth image, end parts placed by their outline, limb guide, matching, decoding, the front
                 surface put on the depth image, the unseen back from the shipped template's shape space)
``ours_depth``   ours without the body-shape prior (contour and depth: what a user's own template gets)
``ours_contour`` ours without the depth fit of the front surface (contour only)
``xiong``        §5.2 as printed: end parts moved with the skeleton's joints (the head turned to the neck→head
                 joints, scaled by the face tracker), no limb guide, sensor depths, contour only
``kraevoy``      Xiong's without segmentation: one path, all edge anchors (Table 6.2's baseline)
``truth``        ours on the simulator's true contour ("+ RC")
``ours_repose``  ours with the template posed to the participant's limb angles first
"""
from __future__ import annotations

import dataclasses
import time

from benchmarks.population import participants

MODES = ("ours", "ours_depth", "ours_contour", "xiong", "kraevoy", "truth", "ours_repose")


def prepared(ctx):
    """The shipped template with its anchors and encoding (encoded once, cached in .cache/)."""
    def build():
        from humanmodel_addon.core import pipeline

        t0 = time.perf_counter()
        prep = pipeline.prepare_template(cache_dir=ctx.repo_root / ".cache" / "encodings")
        return prep, time.perf_counter() - t0

    return ctx.cached("prepared", build)[0]


def mode_params(mode: str):
    from humanmodel_addon.core import pipeline, reshaping

    base = pipeline.PipelineParams()
    printed = dict(contour_joints=False, limb_guide=False, depth_joints=False, depth_surface=False, body_prior=False,
                   head_from_outline=False, head_tilt_from_joints=True, hands_from_forearm=False)
    if mode == "ours_contour":
        return dataclasses.replace(base, reshape=reshaping.ReshapeParams(depth_surface=False, body_prior=False))
    if mode == "ours_depth":
        return dataclasses.replace(base, reshape=reshaping.ReshapeParams(body_prior=False))
    if mode == "xiong":
        return dataclasses.replace(base, reshape=reshaping.ReshapeParams(**printed))
    if mode == "kraevoy":
        return dataclasses.replace(base, reshape=reshaping.ReshapeParams(mode="kraevoy", **printed))
    if mode == "ours_repose":
        return dataclasses.replace(base, reshape=reshaping.ReshapeParams(repose=True))
    return base


def results(ctx, mode: str) -> list:
    """Per participant, the PipelineResult of ``mode`` (or the HumanModelError raised), without texture."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")

    def build():
        from humanmodel_addon.core import pipeline
        from humanmodel_addon.core.errors import HumanModelError

        prep = prepared(ctx)
        out = []
        for capture, truth in participants(ctx):
            contour = truth.contour if mode == "truth" else None
            try:
                out.append(pipeline.run(capture, prep, params=mode_params(mode), contour=contour, texture=False))
            except HumanModelError as err:
                out.append(err)
        return out

    return ctx.cached(f"runs:{mode}", build)
