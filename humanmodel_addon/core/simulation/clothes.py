"""The participant's clothes: per-vertex regions and their unshaded colour.

Regions come from the skinning weights and positions along the bones: shirt
(torso and upper arms; short or long sleeves), trousers or shorts, skin, hair
(top and back of the head), shoes. Each region has its own colour with a mild
procedural texture (noise, optional stripes) evaluated on the rest-pose
surface, so it sticks to the body.
"""
from __future__ import annotations

import numpy as np

from ..template import Template

#: Clothing regions, by per-vertex label.
REGIONS = ("skin", "hair", "shirt", "trousers", "shoes")
SKIN, HAIR, SHIRT, TROUSERS, SHOES = range(len(REGIONS))


def smooth_noise(points: np.ndarray, rng: np.random.Generator, *, wavelength_m: float, terms: int = 6) -> np.ndarray:
    """Low-frequency noise in [-1, 1] over 3D points: a sum of random plane waves."""
    out = np.zeros(len(points))
    for _ in range(terms):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        k = 2 * np.pi / (wavelength_m * rng.uniform(0.7, 1.4))
        out += np.sin(k * points @ d + rng.uniform(0, 2 * np.pi))
    return out / np.sqrt(terms * 0.5) / 2.0


def bone_of_vertex(template: Template) -> np.ndarray:
    w = template.weight_matrix()
    return np.argmax(w, axis=1)


def _along_bone(points: np.ndarray, head: np.ndarray, tail: np.ndarray) -> np.ndarray:
    d = tail - head
    return ((points - head) @ d) / (d @ d)


def clothing_regions(template: Template, rest: np.ndarray, heads: np.ndarray, tails: np.ndarray,
                     clothing: dict) -> np.ndarray:
    """Per-vertex clothing region (index into ``REGIONS``).

    Parameters
    ----------
    rest : (V, 3) float64
        The participant's rest-pose vertices, template frame.
    heads, tails : (B, 3) float64
        Their bone ends (``evaluate_bone_rules``).
    clothing : dict
        ``long_sleeves``, ``sleeve_end`` (fraction of the upper arm), ``shorts``,
        ``shorts_end`` (fraction of the thigh), ``hairline`` (fraction of the head
        height), ``waist`` (fraction of the stature).

    Returns
    -------
    (V,) int8
    """
    names = template.bone_names
    bone = bone_of_vertex(template)
    name_of = np.array(names)[bone]
    region = np.full(len(rest), SKIN, np.int8)
    z = rest[:, 2]
    stature = z.max() - z.min()
    torso = np.isin(name_of, ["pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r", "Root"])
    waist_z = z.min() + clothing["waist"] * stature
    region[torso & (z >= waist_z)] = SHIRT
    region[torso & (z < waist_z)] = TROUSERS
    for side in ("l", "r"):
        ua = name_of == f"upperarm_{side}"
        b = names.index(f"upperarm_{side}")
        t = _along_bone(rest[ua], heads[b], tails[b])
        region[np.flatnonzero(ua)[bool(clothing["long_sleeves"]) | (t <= clothing["sleeve_end"])]] = SHIRT
        if clothing["long_sleeves"]:
            region[name_of == f"lowerarm_{side}"] = SHIRT
        th = name_of == f"thigh_{side}"
        b = names.index(f"thigh_{side}")
        t = _along_bone(rest[th], heads[b], tails[b])
        region[np.flatnonzero(th)[(not clothing["shorts"]) | (t <= clothing["shorts_end"])]] = TROUSERS
        if not clothing["shorts"]:
            region[name_of == f"calf_{side}"] = TROUSERS
        region[np.isin(name_of, [f"foot_{side}", f"ball_{side}"])] = SHOES
    head = name_of == "head"
    hz = z[head]
    h0, h1 = hz.min(), hz.max()
    centre_y = rest[head, 1].mean()
    hairline = h0 + clothing["hairline"] * (h1 - h0)
    hair = head & ((z >= hairline) | ((rest[:, 1] > centre_y + 0.02) & (z >= h0 + 0.45 * (h1 - h0))))
    region[hair] = HAIR
    return region



def albedo(region: np.ndarray, rest_pos: np.ndarray, clothing: dict, rng: np.random.Generator) -> np.ndarray:
    """Unshaded RGB (0..255 float) at surface points with their region and rest-pose position."""
    palette = np.array([clothing["skin"], clothing["hair"], clothing["shirt"], clothing["trousers"],
                        clothing["shoes"]], np.float64)
    col = palette[region]
    # Mild texture: fine and coarse noise on the rest surface (moves with the body), stripes on shirts.
    seed = rng.integers(1 << 31)
    fine = smooth_noise(rest_pos, np.random.default_rng(seed), wavelength_m=0.015, terms=4)
    coarse = smooth_noise(rest_pos, np.random.default_rng(seed + 1), wavelength_m=0.12, terms=4)
    factor = 1.0 + 0.05 * fine + 0.06 * coarse
    if clothing["stripes"]:
        stripe = np.sin(2 * np.pi * rest_pos[:, 2] / clothing["stripe_period_m"]) > 0.3
        factor = np.where((region == SHIRT) & stripe, factor * 0.7, factor)
    hair = region == HAIR
    factor = np.where(hair, factor * (1 + 0.15 * fine), factor)
    return np.clip(col * factor[:, None], 0, 255)
