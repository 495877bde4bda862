"""scripts/build_template.py is deterministic and the committed template is what it builds."""
import pathlib
import subprocess
import sys

import bpy

from humanmodel_addon.blender import template_io

REPO = pathlib.Path(__file__).resolve().parents[2]


def _content(blend: pathlib.Path) -> str:
    with bpy.data.libraries.load(str(blend), link=False) as (src, dst):
        dst.objects = list(src.objects)
    objs = [o for o in dst.objects if o is not None]
    (body,) = template_io.find_tagged(objs, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(objs, template_io.ROLE_RIG)
    digest = template_io.content_digest(body, rig)
    for o in objs:
        bpy.data.objects.remove(o)
    return digest


def test_build_is_deterministic_and_matches_committed(tmp_path, scene):
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        subprocess.run([sys.executable, str(REPO / "scripts" / "build_template.py"), "--out", str(out)],
                       check=True, cwd=REPO, capture_output=True)
        outs.append(out)
    committed = REPO / "templates"
    for name in ("human_template.npz", "human_template.anchors.npz"):
        data = [(o / name).read_bytes() for o in (*outs, committed)]
        assert data[0] == data[1] == data[2], f"{name} must be byte-identical across builds and to the committed one"
    digests = {_content(o / "human_template.blend") for o in (*outs, committed)}
    assert len(digests) == 1, "the .blend content must be identical across builds and to the committed one"
