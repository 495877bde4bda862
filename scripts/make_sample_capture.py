"""Regenerate the committed sample capture (humanmodel_addon/data/sample_capture/, truth/ inside).

One simulated participant (seed 2014), procedural background (no scikit-image),
MakeHuman shape targets, compact truth (alpha as 16-bit PNG) so it stays under 2 MB.
"""
from __future__ import annotations

import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from simulate import simulate  # noqa: E402

from humanmodel_addon.core.simulator import write_participant  # noqa: E402

SAMPLE = REPO / "humanmodel_addon" / "data" / "sample_capture"
SAMPLE_SEED = 2014


def main() -> int:
    (capture, truth), = simulate(1, SAMPLE_SEED, None, photos=False, shapes=True)
    SAMPLE.parent.mkdir(parents=True, exist_ok=True)
    write_participant(SAMPLE, capture, truth, overwrite=True, compact=True)
    size = sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file())
    print(f"wrote {SAMPLE} ({size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
