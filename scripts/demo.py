"""`make demo`: run the main job on the embedded sample and summarise it.

Until the whole pipeline has landed this loads the shipped template and the
sample capture (when present) and prints what they hold.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "out" / "demo")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    from humanmodel_addon.core.skeleton import JOINT_NAMES
    from humanmodel_addon.core.template import load_template

    t0 = time.perf_counter()
    template = load_template()
    dt = time.perf_counter() - t0
    height = template.vertices[:, 2].max()
    print(f"[demo] template: {template.n_vertices} vertices, {len(template.face_vertex_counts)} faces, "
          f"{len(template.bone_names)} bones, height {height:.3f} m (loaded in {dt * 1000:.0f} ms)")
    print(f"[demo] {template.metadata['credit']}")
    pose = template.metadata["initial_pose"]
    print("[demo] initial pose (A-pose): " + ", ".join(
        f"{seg} {pose[seg]['abduction_deg']:.1f}°" for seg in ("upperarm_l", "upperarm_r", "thigh_l", "thigh_r")))
    joints = template.joint_positions()
    print(f"[demo] {len(JOINT_NAMES)} Kinect joints mapped; head at {joints[JOINT_NAMES.index('Head')].round(3)} m")
    for part in ("head", "hand_l", "hand_r", "foot_l", "foot_r"):
        print(f"[demo] end part {part}: {len(template.part_vertices(part))} vertices")
    return 0


if __name__ == "__main__":
    sys.exit(main())
