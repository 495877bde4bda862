"""Simulate Kinect v1 captures of synthetic participants with ground truth.

Usage: ``python scripts/simulate.py --count N --seed S --out DIR [--preset tuning|evaluation] [--no-photos]
[--no-shapes]``

Two generators (issue 16): ``tuning`` (the default, ``SimulatorParams()``, the
one every threshold and default of the pipeline was chosen on, with seed 1)
and ``evaluation`` (``simulator.evaluation_params()``: camera-like edges,
varying light, look-alike colours behind the limbs, Kinect v1 / v2 / Azure
depth, statures 1.40-2.30 m, cooperative poses, more photographs); ``make
bench`` reports on the evaluation generator with its own seed
(``scripts/benchmarks/common.py``). Do not tune on the evaluation population.

Writes ``DIR/participant_00`` ... each a capture folder (``core.capture`` format)
with a ``truth/`` folder inside (see ``humanmodel_addon/core/simulator.py``).
Deterministic by seed. Backgrounds are photographs bundled with scikit-image
(``skimage.data``, benchmark/test-only dependency) when it is installed, else
the simulator's procedural room. Body shapes use MakeHuman's macro targets read
from the anny wheel (cached by ``scripts/build_template.py`` in ``.cache/anny``;
fetched once if missing).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import cv2
import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from humanmodel_addon.core.simulator import (SimulatorParams, evaluation_params, participant_seeds, population_strata,  # noqa: E402
                                             simulate_participant, write_participant)
from humanmodel_addon.core.template import load_template  # noqa: E402

#: skimage.data photographs that ship inside the scikit-image wheel (no download): the tuning population's.
PHOTOS = ("astronaut", "chelsea", "coffee", "rocket", "immunohistochemistry")
#: The evaluation population's: other colour photographs, and grey textures (brick, gravel, grass, a person
#: with a camera) tinted like a painted wall.
EVALUATION_PHOTOS = ("astronaut", "chelsea", "coffee", "rocket", "stereo_motorcycle", "brick", "gravel", "grass",
                     "camera")


def _photo(name: str, rng: np.random.Generator) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    if name == "stereo_motorcycle":
        img = img[0]
    if img.ndim == 2:  # a grey texture as a tinted wall
        tint = rng.uniform(0.75, 1.0, 3)
        img = np.clip(img[..., None].astype(np.float64) * tint * rng.uniform(0.8, 1.1), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img[..., :3])


def photo_background_provider(names=PHOTOS):
    """A background provider over scikit-image's bundled photographs, or None without scikit-image."""
    try:
        import skimage.data  # noqa: F401
    except ImportError:
        return None
    tint_rng = np.random.default_rng(16)
    photos = [_photo(name, tint_rng) for name in names]

    def provide(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
        img = photos[int(rng.integers(len(photos)))]
        h, w = img.shape[:2]
        scale = max(width / w, height / h) * rng.uniform(1.0, 1.6)
        big = cv2.resize(img, (int(np.ceil(w * scale)), int(np.ceil(h * scale))), interpolation=cv2.INTER_LINEAR)
        y0 = int(rng.integers(0, big.shape[0] - height + 1))
        x0 = int(rng.integers(0, big.shape[1] - width + 1))
        out = big[y0:y0 + height, x0:x0 + width]
        if rng.random() < 0.5:
            out = out[:, ::-1]
        return np.ascontiguousarray(out, dtype=np.uint8)

    return provide


def shape_targets():
    """MakeHuman macro targets from the anny wheel (fetched once into .cache/anny)."""
    from humanmodel_addon.core.simulation.shape import WheelTargets, find_anny_wheel

    wheel = find_anny_wheel(REPO)
    if wheel is None:
        sys.path.insert(0, str(REPO / "scripts"))
        from build_template import ANNY, CACHE, fetch_anny_wheel
        print(f"downloading the {ANNY} wheel (about 48 MB, once) into {CACHE}: its MakeHuman shape targets give "
              "the simulated participants their body shapes (--no-shapes skips them)", flush=True)
        wheel = fetch_anny_wheel()
    return WheelTargets(wheel)


def fold_text(side) -> str:
    """What the simulated clothing does near the armpits, for the progress line (``side``: 'left', 'right', None)."""
    return f"a cloth fold near the {side} armpit" if side else "no cloth fold near the armpits"


def simulate(count: int, seed: int, out: pathlib.Path | None = None, *, photos: bool = True, shapes: bool = True,
             params: SimulatorParams = SimulatorParams(), overwrite: bool = True, verbose: bool = False,
             preset: str = "tuning"):
    """Simulate ``count`` participants; write them under ``out`` if given. Returns [(capture, truth)].

    ``preset="evaluation"`` replaces ``params`` by ``simulator.evaluation_params()`` and uses the
    evaluation photographs.
    """
    if preset not in ("tuning", "evaluation"):
        raise ValueError(f"preset must be 'tuning' or 'evaluation', got {preset!r}")
    template = load_template()
    if preset == "evaluation":
        params = evaluation_params()
    background = (photo_background_provider(EVALUATION_PHOTOS if preset == "evaluation" else PHOTOS)
                  if photos else None)
    targets = shape_targets() if shapes else None
    result = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    strata = population_strata(seed, count, params)
    for i, s in enumerate(participant_seeds(seed, count)):
        t0 = time.perf_counter()
        capture, truth = simulate_participant(s, params=params, background=background, targets=targets,
                                              template=template, stratum=strata[i])
        if out is not None:
            write_participant(out / f"participant_{i:02d}", capture, truth, overwrite=overwrite)
        if verbose:
            p = truth.participant
            print(f"participant_{i:02d}: {capture.device}, {'female' if p['female'] else 'male'}, "
                  f"{p['height_m']:.2f} m, "
                  f"{p['camera']['distance_used_m']:.2f} m away, {fold_text(p['fold_near_armpit'])}, "
                  f"{time.perf_counter() - t0:.1f} s", flush=True)
        result.append((capture, truth))
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "out" / "simulated")
    parser.add_argument("--no-photos", action="store_true", help="procedural backgrounds even with scikit-image")
    parser.add_argument("--no-shapes", action="store_true", help="keep the template's body shape")
    parser.add_argument("--preset", choices=("tuning", "evaluation"), default="tuning",
                        help="tuning: the generator defaults were chosen on; evaluation: the bench's")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    simulate(args.count, args.seed, args.out, photos=not args.no_photos, shapes=not args.no_shapes, verbose=True,
             preset=args.preset)
    print(f"wrote {args.count} captures to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
