"""Who is captured: per-participant seeds, the stratified population and each participant's description.

:func:`sample_participant` draws everything that describes a participant
before any geometry is made (sex, MakeHuman sliders, stature, clothes, pose
changes, camera placement, joint noise), from the participant's main random
generator, in a fixed order: the later stages draw from the same generator.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import cv2
import numpy as np

from .params import SimulatorParams
from .shape import MacroSliders


def participant_seeds(seed: int, count: int) -> list[int]:
    """The per-participant seeds of a population (``simulate.py --seed S --count N``)."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(int(seed)).spawn(int(count))]


@dataclasses.dataclass(frozen=True)
class Stratum:
    """One participant's place in a stratified population (:func:`population_strata`).

    Attributes
    ----------
    female : bool
    stature_quantile : float
        Where the stature lies in its sex's range (``stature_female_m`` or
        ``stature_male_m``), 0 = shortest, 1 = tallest.
    face_tracked : bool
        False: the capture has no face tracking.
    """

    female: bool
    stature_quantile: float
    face_tracked: bool


def population_strata(seed: int, count: int, params: SimulatorParams) -> list:
    """Sex, stature and face tracking per participant, spread over their ranges rather than drawn.

    Ten random draws can miss the tallest, the shortest or every capture
    without face tracking (seed 16 drew statures 1.55-2.13 m and no capture
    without a face), so a stratified population (``params.stratified``) fixes
    them per participant: the sexes alternate (``female_fraction`` is then
    ignored), each sex's statures are evenly spaced from the bottom to the top
    of its range in an order shuffled by ``seed``, and ``round(count *
    no_face_fraction)`` captures spread over the population lack face
    tracking. Everything else stays random per participant.

    Returns
    -------
    list of Stratum or None
        ``count`` entries; all None when ``params.stratified`` is False.
    """
    count = int(count)
    if not params.stratified:
        return [None] * count
    rng = np.random.default_rng([int(seed), 0x57A7])
    female = [i % 2 == 0 for i in range(count)]
    quantile = [0.0] * count
    for sex in (True, False):
        idx = [i for i in range(count) if female[i] == sex]
        for rank, i in zip(rng.permutation(len(idx)), idx):
            quantile[i] = float(rank) / max(len(idx) - 1, 1)
    k = int(math.floor(count * params.no_face_fraction + 0.5))
    faceless = {int((j + 0.5) * count / k) for j in range(k)} if k else set()
    return [Stratum(female[i], quantile[i], i not in faceless) for i in range(count)]


def sample_participant(rng: np.random.Generator, params: SimulatorParams, stratum: Optional[Stratum] = None) -> dict:
    """Draw one participant's description (the start of ``participant.json``).

    Parameters
    ----------
    rng : numpy.random.Generator
        The participant's main generator; the draws are made in a fixed order.
    params : SimulatorParams
    stratum : Stratum, optional
        Sex and stature fixed by the population instead of drawn (the draws are still made).

    Returns
    -------
    dict
        ``female``, ``sliders`` (``MacroSliders.to_json``), ``stature_m``, ``clothing`` (colours as
        RGB 0..255 and the cut of sleeves, trousers, hair and waist), ``fold_near_armpit``, ``pose``
        (angle changes per bone, degrees), ``camera`` (distance, height, lateral offset, jitter, the
        wall's distance) and ``joint_noise_sigma_m``.
    """
    female = bool(rng.random() < params.female_fraction)
    if stratum is not None:
        female = stratum.female
    sliders = MacroSliders(
        gender=float(rng.uniform(0.0, 0.15) if female else rng.uniform(0.85, 1.0)),
        age=float(rng.uniform(0.5, 0.7)), muscle=float(rng.uniform(0.3, 0.8)),
        weight=float(rng.uniform(0.15, 0.95)), height=float(rng.uniform(0.35, 0.65)),
        proportions=float(rng.uniform(0.3, 1.0)), races=tuple(float(r) for r in rng.dirichlet([2.0, 2.0, 2.0])))
    stature_range = params.stature_female_m if female else params.stature_male_m
    stature = float(rng.uniform(*stature_range))
    if stratum is not None:
        stature = float(stature_range[0] + stratum.stature_quantile * (stature_range[1] - stature_range[0]))

    def colour(h_range, s_range, v_range):
        hsv = np.array([[[rng.uniform(*h_range), rng.uniform(*s_range), rng.uniform(*v_range)]]], np.float32)
        return [int(c) for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0] * 255]

    skin_tones = [[224, 187, 160], [198, 150, 118], [160, 112, 80], [110, 72, 50], [238, 203, 180]]
    hair = [[30, 22, 18], [70, 45, 30], [120, 85, 50], [190, 160, 110], [90, 90, 90]]
    trousers = [[45, 62, 110], [30, 30, 35], [150, 130, 95], [95, 95, 100], [60, 80, 60]]
    clothing = {
        "shirt": colour((0, 360), (0.2, 0.8), (0.35, 0.95)),
        "trousers": trousers[int(rng.integers(len(trousers)))],
        "skin": skin_tones[int(rng.integers(len(skin_tones)))],
        "hair": hair[int(rng.integers(len(hair)))],
        "shoes": [[35, 30, 30], [220, 220, 215], [90, 60, 40]][int(rng.integers(3))],
        "long_sleeves": bool(rng.random() < 0.4),
        "sleeve_end": float(rng.uniform(0.35, 0.7)),
        "shorts": bool(rng.random() < 0.2),
        "shorts_end": float(rng.uniform(0.45, 0.8)),
        "stripes": bool(rng.random() < 0.3),
        "stripe_period_m": float(rng.uniform(0.03, 0.08)),
        "hairline": float(rng.uniform(0.62, 0.78)),
        "waist": float(rng.uniform(0.55, 0.62)),
    }
    fold = params.fold_near_armpit
    if fold == "random":
        fold = [None, "left", "right"][int(rng.integers(3))]
    pose = {
        "upperarm_l": {"abduction_deg": float(rng.uniform(-1, 1) * params.arm_abduction_deg),
                       "flexion_deg": float(rng.uniform(-1, 1) * params.arm_flexion_deg)},
        "upperarm_r": {"abduction_deg": float(rng.uniform(-1, 1) * params.arm_abduction_deg),
                       "flexion_deg": float(rng.uniform(-1, 1) * params.arm_flexion_deg)},
        "lowerarm_l": {"abduction_deg": 0.0, "flexion_deg": float(rng.uniform(-1, 1) * params.elbow_deg)},
        "lowerarm_r": {"abduction_deg": 0.0, "flexion_deg": float(rng.uniform(-1, 1) * params.elbow_deg)},
        "thigh_l": {"abduction_deg": float(rng.uniform(-1, 1) * params.leg_abduction_deg), "flexion_deg": 0.0},
        "thigh_r": {"abduction_deg": float(rng.uniform(-1, 1) * params.leg_abduction_deg), "flexion_deg": 0.0},
        "body_yaw_deg": float(rng.uniform(-1, 1) * params.body_yaw_deg),
    }
    camera = {
        "distance_m": float(rng.uniform(*params.distance_m)),
        "height_m": float(rng.uniform(*params.camera_height_m)),
        "lateral_m": float(rng.uniform(-1, 1) * params.lateral_offset_m),
        "pitch_jitter_deg": float(rng.uniform(-1.5, 1.5)),
        "yaw_deg": float(rng.uniform(-1.5, 1.5)),
        "wall_behind_m": float(rng.uniform(0.8, 1.6)),
    }
    return {"female": female, "sliders": sliders.to_json(), "stature_m": stature, "clothing": clothing,
            "fold_near_armpit": fold, "pose": pose, "camera": camera,
            "joint_noise_sigma_m": float(rng.uniform(*params.joint_noise_m))}
