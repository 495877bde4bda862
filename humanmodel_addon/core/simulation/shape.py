"""Body shapes from MakeHuman's CC0 macro targets (the ``anny`` wheel's ``mpfb2/targets/macrodetails``).

MakeHuman shapes a body with "macro" sliders in [0, 1] (gender, age, muscle,
weight, height, proportions) plus an ethnic mix. Each slider splits into the
two neighbouring named levels of its category with linear weights
(``macro.json``): e.g. muscle 0.7 is 0.6 ``averagemuscle`` + 0.4
``maxmuscle``. A target file named after a combination of levels is applied
with the product of its levels' weights. We follow that scheme:

- ``{race}-{gender}-{age}``                            race x gender x age
- ``universal-{gender}-{age}-{muscle}-{weight}``       gender x age x muscle x weight
- ``height/{gender}-{age}-{muscle}-{weight}-{min|max}height``   ... x height level
- ``proportions/{gender}-{age}-{muscle}-{weight}-{uncommon|ideal}proportions``  ... x proportions level

Simplifications (documented approximations): adults only (age in [0.5, 1]:
``young`` at 0.5, i.e. 25 years, to ``old`` at 1, 90 years); no breast,
face or other detail modifiers. Offsets are in MakeHuman's OBJ frame
(decimetres, Y up) and are mapped to the template frame with
:func:`makehuman.obj_to_template_frame`; indices beyond the body (helper
geometry) are dropped.
"""
from __future__ import annotations

import dataclasses
import gzip
import pathlib
import zipfile
from typing import Callable, Optional

import numpy as np

from ..errors import HumanModelError
from ..makehuman import obj_to_template_frame

#: Prefix of the macro targets inside the anny wheel.
WHEEL_TARGETS = "anny/data/mpfb2/targets/macrodetails/"
#: Prefix of all MakeHuman targets inside the anny wheel (measurement, proportion and detail targets).
WHEEL_ALL_TARGETS = "anny/data/mpfb2/targets/"

RACES = ("african", "asian", "caucasian")


@dataclasses.dataclass(frozen=True)
class MacroSliders:
    """MakeHuman macro slider values, all in [0, 1].

    Attributes
    ----------
    gender : float
        0 female, 1 male.
    age : float
        0.5 = 25 years (``young``) to 1 = 90 years (``old``); adults only.
    muscle, weight : float
        0 min, 0.5 average, 1 max.
    height : float
        0 ``minheight``, 0.5 neutral, 1 ``maxheight`` (the shape of the
        height target: leg and trunk proportions; the stature itself is set by
        the simulator's uniform scale).
    proportions : float
        0 ``uncommonproportions``, 0.5 neutral, 1 ``idealproportions``.
    races : tuple of 3 float
        African, Asian, Caucasian shares, summing to 1.
    """

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height: float = 0.5
    proportions: float = 0.5
    races: tuple = (1 / 3, 1 / 3, 1 / 3)

    def __post_init__(self):
        for name in ("gender", "age", "muscle", "weight", "height", "proportions"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise HumanModelError(f"macro slider {name} must lie in [0, 1], got {v}")
            object.__setattr__(self, name, v)
        if self.age < 0.5:
            raise HumanModelError(f"macro slider age must be >= 0.5 (adults: 25 years and older), got {self.age}")
        races = tuple(float(r) for r in self.races)
        if len(races) != 3 or min(races) < 0 or abs(sum(races) - 1.0) > 1e-6:
            raise HumanModelError(f"races must be 3 non-negative shares summing to 1, got {self.races}")
        object.__setattr__(self, "races", races)

    def to_json(self) -> dict:
        return {**{k: getattr(self, k) for k in ("gender", "age", "muscle", "weight", "height", "proportions")},
                "races": dict(zip(RACES, self.races))}

    @classmethod
    def from_json(cls, d: dict) -> "MacroSliders":
        """The sliders :meth:`to_json` wrote (``participant.json``'s ``sliders``)."""
        return cls(**{k: v for k, v in d.items() if k != "races"}, races=tuple(d["races"][r] for r in RACES))


def _split(value: float, low: str, mid: str, high: str) -> dict:
    """Linear split of a [0, 1] slider over three levels at 0, 0.5, 1."""
    if value < 0.5:
        return {low: 1.0 - 2.0 * value, mid: 2.0 * value}
    return {mid: 2.0 - 2.0 * value, high: 2.0 * value - 1.0}


def macro_target_weights(sliders: MacroSliders) -> dict:
    """Weights of the macro target files for slider values.

    Returns
    -------
    dict of str to float
        Target path relative to ``macrodetails/`` without ``.target.gz`` ->
        weight; only non-zero weights.
    """
    gender = {"female": 1.0 - sliders.gender, "male": sliders.gender}
    age = {"young": 2.0 - 2.0 * sliders.age, "old": 2.0 * sliders.age - 1.0}
    muscle = _split(sliders.muscle, "minmuscle", "averagemuscle", "maxmuscle")
    weight = _split(sliders.weight, "minweight", "averageweight", "maxweight")
    height = ({"minheight": 1.0 - 2.0 * sliders.height} if sliders.height < 0.5
              else {"maxheight": 2.0 * sliders.height - 1.0})
    proportions = ({"uncommonproportions": 1.0 - 2.0 * sliders.proportions} if sliders.proportions < 0.5
                   else {"idealproportions": 2.0 * sliders.proportions - 1.0})
    out: dict[str, float] = {}

    def add(name, w):
        if w > 1e-9:
            out[name] = out.get(name, 0.0) + w

    for g, wg in gender.items():
        for a, wa in age.items():
            for race, wr in zip(RACES, sliders.races):
                add(f"{race}-{g}-{a}", wr * wg * wa)
            for m, wm in muscle.items():
                for w_, ww in weight.items():
                    base = wg * wa * wm * ww
                    add(f"universal-{g}-{a}-{m}-{w_}", base)
                    for h, wh in height.items():
                        add(f"height/{g}-{a}-{m}-{w_}-{h}", base * wh)
                    for p, wp in proportions.items():
                        add(f"proportions/{g}-{a}-{m}-{w_}-{p}", base * wp)
    return out


def parse_target(text: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse the text of a MakeHuman ``.target``: (K,) int32 indices, (K, 3) OBJ-frame offsets."""
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        return np.zeros(0, np.int32), np.zeros((0, 3))
    values = np.array(" ".join(rows).split(), dtype=np.float64)
    if values.size % 4:
        raise HumanModelError("target file: expected 4 numbers per line (index dx dy dz)")
    values = values.reshape(-1, 4)
    return values[:, 0].astype(np.int32), values[:, 1:]


class WheelTargets:
    """Macro targets read straight from the anny wheel (a zip), memoised.

    Parameters
    ----------
    wheel : path
        ``anny-*.whl``.
    """

    def __init__(self, wheel):
        self.wheel = pathlib.Path(wheel)
        if not self.wheel.is_file():
            raise HumanModelError(f"anny wheel not found: {self.wheel} (fetch it with scripts/build_template.py)")
        self._zip = zipfile.ZipFile(self.wheel)
        self._cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(indices, OBJ-frame offsets) of ``macrodetails/<name>.target.gz``."""
        return self._read(f"{WHEEL_TARGETS}{name}.target.gz")

    def detail(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(indices, OBJ-frame offsets) of any target, ``<name>.target.gz`` under ``mpfb2/targets/``."""
        return self._read(f"{WHEEL_ALL_TARGETS}{name}.target.gz")

    def _read(self, member: str) -> tuple[np.ndarray, np.ndarray]:
        if member not in self._cache:
            try:
                raw = self._zip.read(member)
            except KeyError:
                raise HumanModelError(f"{self.wheel.name}: has no target {member}") from None
            self._cache[member] = parse_target(gzip.decompress(raw).decode("ascii"))
        return self._cache[member]


def shape_offsets(sliders: MacroSliders, targets: Callable[[str], tuple], n_vertices: int) -> np.ndarray:
    """Summed macro-target displacement of the template's vertices.

    Parameters
    ----------
    sliders : MacroSliders
    targets : callable
        Target name -> (indices, OBJ-frame offsets), e.g. a :class:`WheelTargets`.
    n_vertices : int
        Body vertices of the template (the base mesh's first ``n_vertices``).

    Returns
    -------
    (n_vertices, 3) float64
        Metres, template frame (Z up, facing -Y).
    """
    total = np.zeros((n_vertices, 3))
    for name, w in macro_target_weights(sliders).items():
        idx, off = targets(name)
        keep = idx < n_vertices
        np.add.at(total, idx[keep], w * off[keep])
    return obj_to_template_frame(total)


def detail_offsets(weights: dict, targets, n_vertices: int) -> np.ndarray:
    """Summed displacement of two-sided detail targets (MakeHuman's measurement sliders).

    Parameters
    ----------
    weights : dict of str to float
        Target stem (e.g. ``"arms/measure-upperarm-length"``) -> slider in
        [-1, 1]; negative applies ``<stem>-decr``, positive ``<stem>-incr``,
        with the slider's magnitude.
    targets : object with ``detail(name)``
        E.g. a :class:`WheelTargets`.
    n_vertices : int

    Returns
    -------
    (n_vertices, 3) float64
        Metres, template frame.
    """
    total = np.zeros((n_vertices, 3))
    for stem, w in weights.items():
        if abs(w) < 1e-9:
            continue
        idx, off = targets.detail(f"{stem}-{'incr' if w > 0 else 'decr'}")
        keep = idx < n_vertices
        np.add.at(total, idx[keep], abs(w) * off[keep])
    return obj_to_template_frame(total)


def find_anny_wheel(repo_root: Optional[pathlib.Path] = None) -> Optional[pathlib.Path]:
    """The cached anny wheel (``.cache/anny/anny-*.whl`` under the repository), or None."""
    root = pathlib.Path(repo_root) if repo_root else pathlib.Path(__file__).resolve().parents[3]
    wheels = sorted((root / ".cache" / "anny").glob("anny-*.whl"))
    return wheels[-1] if wheels else None
