"""`make demo`: model the committed sample capture into out/demo/ and summarise it.

Runs ``scripts/batch_model.py`` (in this process, on the ``bpy`` wheel) on
``humanmodel_addon/data/sample_capture`` with ``--overwrite`` so the demo can
be repeated, then prints the per-stage times and the measures against the
sample's simulator truth from ``out/demo/metrics.json``.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

SAMPLE = REPO / "humanmodel_addon" / "data" / "sample_capture"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "out" / "demo")
    parser.add_argument("--format", nargs="+", default=["blend", "glb"], choices=["blend", "glb", "fbx"])
    args = parser.parse_args(argv)

    import batch_model

    t0 = time.perf_counter()
    code = batch_model.main(["--capture", str(SAMPLE), "--out", str(args.out), "--overwrite",
                             "--format", *args.format])
    wall = time.perf_counter() - t0
    if code != 0:
        print(f"[demo] the batch job failed (exit code {code}); see the lines above", flush=True)
        return code
    m = json.loads((args.out / "metrics.json").read_text())
    print("[demo] ---- summary ----")
    print(f"[demo] model: {m['vertices']} vertices, {m['bones']} bones, texture {m['texture']}")
    width = max([len("pipeline"), *map(len, m["timings_s"])])
    for stage, secs in m["timings_s"].items():
        print(f"[demo]   {stage:<{width}s} {secs:6.2f} s")
    print(f"[demo]   {'pipeline':<{width}s} {m['total_s']:6.2f} s; whole demo {wall:.1f} s (Blender start, save, "
          "exports)")
    truth = m.get("truth", {})
    for key, label, unit, scale in (("silhouette_contour_diff_px", "silhouette contour Diff", "px", 1.0),
                                    ("model_contour_diff_px", "model contour Diff", "px", 1.0),
                                    ("joint_error_rest_mean_m", "rig joints vs true joints (mean)", "cm", 100.0)):
        if isinstance(truth.get(key), float):
            print(f"[demo]   {label}: {truth[key] * scale:.2f} {unit}")
    for w in m.get("warnings", []):
        print(f"[demo] warning: {w}")
    files = ", ".join(p.name for p in sorted(args.out.iterdir()) if p.is_file())
    print(f"[demo] wrote {args.out}: {files}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
