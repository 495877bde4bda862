"""The participant's body at rest: shape, stature, head, local shape, clothes' bulges and the armpit fold.

The template (MakeHuman's base mesh) reshaped by MakeHuman's macro targets
(:mod:`.shape`: gender, age, muscle, weight, height, proportions; and the
measurement targets of the evaluation population) and scaled uniformly about
the feet to the participant's stature. Clothing vertices (:mod:`.clothes`) are
pushed out along their normals by a few millimetres of low-frequency noise
(cloth bulges) and, with ``fold_near_armpit``, by a small bump on the torso
side below that armpit (Fig. 5.10's cloth fold).
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from ..mesh import vertex_normals
from ..raster import quads_to_triangles
from ..template import Template, evaluate_bone_rules
from .clothes import SHIRT, TROUSERS, bone_of_vertex, clothing_regions, smooth_noise
from .params import SimulatorParams
from .shape import MacroSliders, detail_offsets, shape_offsets


@dataclasses.dataclass(frozen=True)
class Body:
    """One participant's body in the template's rest pose (template frame: metres, Z up, facing -Y).

    Attributes
    ----------
    rest : (V, 3) float64
        The shaped and scaled body, feet on Z = 0, before the clothes.
    shaped : (V, 3) float64
        ``rest`` with the clothes' bulges and the fold: the surface that is posed and rendered.
    region : (V,) int8
        Clothing region per vertex (``clothes.REGIONS``).
    triangles : (T, 3) int
        The template's faces as triangles.
    heads, tails : (B, 3) float64
        The bone ends of ``shaped`` (``template.evaluate_bone_rules``).
    """

    rest: np.ndarray
    shaped: np.ndarray
    region: np.ndarray
    triangles: np.ndarray
    heads: np.ndarray
    tails: np.ndarray


def shape_body(template: Template, part: dict, real: dict, params: SimulatorParams, targets: Optional[object],
               rng: np.random.Generator) -> Body:
    """The participant's body at rest.

    Parameters
    ----------
    template : Template
    part : dict
        The participant (``population.sample_participant``); ``shape_source``,
        ``height_before_scale_m`` and ``fold`` are recorded in it.
    real : dict
        The realism draws (``realism.sample_realism``): measurement targets, head scale, local shape.
    params : SimulatorParams
    targets : callable, optional
        MakeHuman targets (``shape.WheelTargets``); None keeps the template's shape.
    rng : numpy.random.Generator
        The participant's main generator (the bulges draw from it).

    Returns
    -------
    Body
    """
    rest = template.vertices.copy()
    if targets is not None:
        rest = rest + shape_offsets(MacroSliders.from_json(part["sliders"]), targets, template.n_vertices)
        part["shape_source"] = "makehuman macro targets"
        if "measure_targets" in real:
            rest = rest + detail_offsets(real["measure_targets"], targets, template.n_vertices)
            part["shape_source"] += " + measurement targets"
    else:
        part["shape_source"] = "template shape only (no MakeHuman targets given)"
    rest[:, 2] -= rest[:, 2].min()
    part["height_before_scale_m"] = float(rest[:, 2].max())
    rest *= part["stature_m"] / rest[:, 2].max()
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    if "head_scale" in real:  # a head not to the body's scale, grown or shrunk about the neck
        w_head = template.weight_matrix()[:, template.bone_index("head")]
        h0, _ = evaluate_bone_rules(template, rest)
        neck = h0[template.bone_index("head")]
        rest = rest + (real["head_scale"] - 1.0) * w_head[:, None] * (rest - neck)
    if "local_shape" in real:  # smooth bumps and hollows beyond the targets (not on hands and fingers)
        ls = real["local_shape"]
        w = template.weight_matrix()
        hands = np.zeros(template.n_vertices)
        for side in ("l", "r"):
            for b in template.descendants(template.bone_index(f"hand_{side}")):
                hands += w[:, b]
        bumps = ls["amplitude_m"] * smooth_noise(rest, np.random.default_rng(ls["seed"]),
                                                  wavelength_m=ls["wavelength_m"])
        rest = rest + ((1.0 - np.clip(hands, 0, 1)) * bumps)[:, None] * vertex_normals(rest, tris)
    heads, tails = evaluate_bone_rules(template, rest)
    region = clothing_regions(template, rest, heads, tails, part["clothing"])
    normals = vertex_normals(rest, tris)
    clothed = np.isin(region, [SHIRT, TROUSERS])
    bulge = params.cloth_bulge_m * (0.5 + 0.5 * smooth_noise(rest, rng, wavelength_m=0.25))
    shaped = rest + (clothed * bulge)[:, None] * normals
    fold_info = None
    if part["fold_near_armpit"]:
        side = 1.0 if part["fold_near_armpit"] == "left" else -1.0
        bone_name = np.array(template.bone_names)[bone_of_vertex(template)]
        torso = np.isin(bone_name, ["spine_01", "spine_02", "spine_03", "pelvis"]) & (side * rest[:, 0] > 0)
        shoulder = heads[template.bone_index("upperarm_l" if side > 0 else "upperarm_r")]
        zc = shoulder[2] - 0.16 * part["stature_m"] / 1.75
        band = torso & (np.abs(rest[:, 2] - zc) < 0.02)
        xc = rest[band, 0][np.argmax(side * rest[band, 0])]
        centre = np.array([xc, rest[band, 1][np.argmax(side * rest[band, 0])], zc])
        d2 = ((rest - centre) ** 2).sum(axis=1)
        bump = params.fold_amplitude_m * np.exp(-d2 / (2 * 0.03 ** 2)) * torso
        shaped[:, 0] += side * bump
        fold_info = {"side": part["fold_near_armpit"], "centre_rest_m": centre.tolist(),
                     "amplitude_m": params.fold_amplitude_m, "radius_m": 0.03}
    part["fold"] = fold_info
    heads, tails = evaluate_bone_rules(template, shaped)
    return Body(rest=rest, shaped=shaped, region=region, triangles=tris, heads=heads, tails=tails)
