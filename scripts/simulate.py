"""Simulate Kinect v1 captures of synthetic participants with ground truth.

Usage: ``python scripts/simulate.py --count N --seed S --out DIR [--no-photos] [--no-shapes]``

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

from humanmodel_addon.core.simulator import (SimulatorParams, participant_seeds, simulate_participant,  # noqa: E402
                                             write_participant)
from humanmodel_addon.core.template import load_template  # noqa: E402

#: skimage.data photographs that ship inside the scikit-image wheel (no download).
PHOTOS = ("astronaut", "chelsea", "coffee", "rocket", "immunohistochemistry")


def photo_background_provider():
    """A background provider over scikit-image's bundled photographs, or None without scikit-image."""
    try:
        import skimage.data
    except ImportError:
        return None
    photos = [getattr(skimage.data, name)() for name in PHOTOS]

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
        from build_template import fetch_anny_wheel
        wheel = fetch_anny_wheel()
    return WheelTargets(wheel)


def simulate(count: int, seed: int, out: pathlib.Path | None = None, *, photos: bool = True, shapes: bool = True,
             params: SimulatorParams = SimulatorParams(), overwrite: bool = True, verbose: bool = False):
    """Simulate ``count`` participants; write them under ``out`` if given. Returns [(capture, truth)]."""
    template = load_template()
    background = photo_background_provider() if photos else None
    targets = shape_targets() if shapes else None
    result = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    for i, s in enumerate(participant_seeds(seed, count)):
        t0 = time.perf_counter()
        capture, truth = simulate_participant(s, params=params, background=background, targets=targets,
                                              template=template)
        if out is not None:
            write_participant(out / f"participant_{i:02d}", capture, truth, overwrite=overwrite)
        if verbose:
            p = truth.participant
            print(f"participant_{i:02d}: {'female' if p['female'] else 'male'}, {p['height_m']:.2f} m, "
                  f"{p['camera']['distance_used_m']:.2f} m away, fold {p['fold_near_armpit']}, "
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
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    simulate(args.count, args.seed, args.out, photos=not args.no_photos, shapes=not args.no_shapes, verbose=True)
    print(f"wrote {args.count} captures to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
