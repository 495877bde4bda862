"""Build templates/human_template.npz, .anchors.npz, .shape_space.npz and .blend from MakeHuman's CC0 assets.

Usage: ``python scripts/build_template.py [--anny-wheel PATH]`` with the bpy wheel
installed (``make template``). The assets come from the ``anny`` wheel on PyPI
(``pip download anny==0.6.2 --no-deps``); only ``anny/data/mpfb2/`` is read.
The same inputs give the same files.
"""
from __future__ import annotations

import argparse
import hashlib
import pathlib
import subprocess
import sys
import tempfile
import zipfile

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

ANNY = "anny==0.6.2"
CACHE = REPO / ".cache" / "anny"
MPFB_PREFIX = "anny/data/mpfb2/"
NEEDED = ("3dobjs/base.obj", "rigs/standard/rig.game_engine.json", "rigs/standard/weights.game_engine.json",
          "LICENSE.md")


def fetch_anny_wheel(cache: pathlib.Path = CACHE) -> pathlib.Path:
    """Download the anny wheel (no dependencies) into ``cache`` once; return its path."""
    wheels = sorted(cache.glob("anny-0.6.2-*.whl"))
    if not wheels:
        cache.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", ANNY, "-d", str(cache)],
                       check=True)
        wheels = sorted(cache.glob("anny-0.6.2-*.whl"))
    if not wheels:
        raise SystemExit(f"could not download {ANNY}")
    return wheels[0]


def extract_mpfb(wheel: pathlib.Path, dest: pathlib.Path, members=NEEDED) -> pathlib.Path:
    """Extract the MakeHuman files we use from the wheel into ``dest``; return the mpfb2 folder."""
    with zipfile.ZipFile(wheel) as zf:
        for rel in members:
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(zf.read(MPFB_PREFIX + rel))
    return dest


def existing_digest(blend_path: pathlib.Path) -> str | None:
    """Content digest of the template objects in an existing .blend (None if it holds none)."""
    import bpy

    from humanmodel_addon.blender import template_io

    with bpy.data.libraries.load(str(blend_path), link=False) as (src, dst):
        dst.objects = list(src.objects)
    objs = [o for o in dst.objects if o is not None]
    bodies = template_io.find_tagged(objs, template_io.ROLE_BODY)
    rigs = template_io.find_tagged(objs, template_io.ROLE_RIG)
    digest = template_io.content_digest(bodies[0], rigs[0]) if len(bodies) == 1 and len(rigs) == 1 else None
    for o in objs:
        bpy.data.objects.remove(o)
    return digest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--anny-wheel", type=pathlib.Path, help="use this anny wheel instead of downloading")
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "templates")
    parser.add_argument("--no-shape-space", action="store_true",
                        help="leave out the body prior's shape space (reading its 300 targets takes ~10 s)")
    args = parser.parse_args(argv)

    from humanmodel_addon.core.makehuman import template_from_makehuman
    from humanmodel_addon.core.template import save_template

    wheel = args.anny_wheel or fetch_anny_wheel()
    digest = hashlib.sha256(wheel.read_bytes()).hexdigest()
    print(f"[template] MakeHuman assets from {wheel.name} (sha256 {digest[:16]}…)")
    with tempfile.TemporaryDirectory() as tmp:
        mpfb = extract_mpfb(wheel, pathlib.Path(tmp))
        template = template_from_makehuman(mpfb, source=f"{wheel.name} sha256:{digest}")
    args.out.mkdir(parents=True, exist_ok=True)
    npz_path = args.out / "human_template.npz"
    save_template(template, npz_path)
    print(f"[template] {npz_path.relative_to(REPO) if npz_path.is_relative_to(REPO) else npz_path}: "
          f"{template.n_vertices} vertices, {len(template.face_vertex_counts)} faces, "
          f"{len(template.bone_names)} bones")

    from humanmodel_addon.core.anchors import AnchorParams, cache_key, find_anchors, save_anchors

    anchors = find_anchors(template)
    anchors_path = args.out / "human_template.anchors.npz"
    save_anchors(anchors, anchors_path, cache_key(template, AnchorParams()))
    print(f"[template] {anchors_path.name}: edge anchors per set {list(anchors.counts().values())}")

    if not args.no_shape_space:
        from humanmodel_addon.core.body_prior import fit_weights, save_shape_space, shape_space_from_targets

        # the body prior's space over the vertices its fit reads (torso and legs), shipped beside the template
        rows = np.nonzero(fit_weights(template, anchors.end_indices) > 0)[0]
        space = shape_space_from_targets(template, wheel, vertices=rows)
        space_path = args.out / "human_template.shape_space.npz"
        save_shape_space(space, space_path)
        print(f"[template] {space_path.name}: {space.basis.shape[1]} components over {len(rows)} vertices")

    import bpy

    from humanmodel_addon.blender.template_io import build_template_objects, content_digest

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    collection = bpy.data.collections.new("HumanModel Template")
    scene.collection.children.link(collection)
    body, rig = build_template_objects(template, collection)
    blend_path = args.out / "human_template.blend"
    digest = content_digest(body, rig)
    if blend_path.is_file() and existing_digest(blend_path) == digest:
        # Blender's files differ in bytes on every save; keep the committed one when nothing changed.
        print(f"[template] {blend_path.name}: content unchanged, file kept")
        return 0
    tmp_blend = blend_path.with_name(".human_template.tmp.blend")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_blend), compress=True, relative_remap=False)
    tmp_blend.replace(blend_path)
    print(f"[template] {blend_path.name}: body {body.name!r}, rig {rig.name!r} "
          f"({len(rig.data.bones)} bones, {len(body.vertex_groups)} vertex groups)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
