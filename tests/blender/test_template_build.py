"""scripts/build_template.py is deterministic and the committed template is what it builds."""
import json
import pathlib
import subprocess
import sys

import bpy
import numpy as np

from humanmodel_addon.blender import template_io

REPO = pathlib.Path(__file__).resolve().parents[2]


#: The committed template was built in the pinned numpy 1.26 environment; another
#: numpy/LAPACK build rounds the least-squares bone-rule weights differently (~1e-12),
#: so there the comparison with the committed files is numeric, to 1e-9.
REFERENCE_NUMPY = np.lib.NumpyVersion(np.__version__) < "2.0.0"


def _rounded(value):
    if isinstance(value, float):
        return round(value, 9)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return value


def _content(blend: pathlib.Path) -> str:
    with bpy.data.libraries.load(str(blend), link=False) as (src, dst):
        dst.objects = list(src.objects)
    objs = [o for o in dst.objects if o is not None]
    (body,) = template_io.find_tagged(objs, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(objs, template_io.ROLE_RIG)
    if not REFERENCE_NUMPY:
        for key in body.keys():
            if isinstance(body[key], str) and body[key].startswith("{"):
                body[key] = json.dumps(_rounded(json.loads(body[key])), sort_keys=True)
    digest = template_io.content_digest(body, rig)
    for o in objs:
        bpy.data.objects.remove(o)
    return digest


def _assert_same_arrays(built: pathlib.Path, committed: pathlib.Path) -> None:
    with np.load(built) as a, np.load(committed) as b:
        assert sorted(a.files) == sorted(b.files)
        for key in b.files:
            x, y = a[key], b[key]
            assert x.dtype == y.dtype and x.shape == y.shape, key
            if x.dtype.kind == "f":
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=key)
            else:
                np.testing.assert_array_equal(x, y, err_msg=key)


def _assert_same_leading_space(built: pathlib.Path, committed: pathlib.Path, leading: int = 20) -> None:
    """The same vertices, singular values, and leading components to one 8-bit step.

    The tail's nearly equal singular values may turn their components within
    their span, so only the well-separated leading ones are compared entry by entry.
    """
    with np.load(built) as a, np.load(committed) as b:
        assert sorted(a.files) == sorted(b.files)
        np.testing.assert_array_equal(a["vertices"], b["vertices"])
        np.testing.assert_allclose(a["singular_values"], b["singular_values"], rtol=1e-6)
        diff = np.abs(a["basis_int8"][:, :leading].astype(int) - b["basis_int8"][:, :leading])
        assert diff.max() <= 1


def test_build_is_deterministic_and_matches_committed(tmp_path, scene):
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        # the shape space (300 targets read) is built once: matching the committed one is the determinism check
        extra = [] if run == "a" else ["--no-shape-space"]
        subprocess.run([sys.executable, str(REPO / "scripts" / "build_template.py"), "--out", str(out), *extra],
                       check=True, cwd=REPO, capture_output=True)
        outs.append(out)
    committed = REPO / "templates"
    # an SVD of 340 targets: BLAS' threading may round its last bits differently, so compared by value
    _assert_same_leading_space(outs[0] / "human_template.shape_space.npz", committed / "human_template.shape_space.npz")
    for name in ("human_template.npz", "human_template.anchors.npz"):
        data = [(o / name).read_bytes() for o in (*outs, committed)]
        assert data[0] == data[1], f"{name} must be byte-identical across builds"
        if REFERENCE_NUMPY:
            assert data[0] == data[2], f"{name} must be byte-identical to the committed one"
        else:
            _assert_same_arrays(outs[0] / name, committed / name)
    digests = {_content(o / "human_template.blend") for o in (*outs, committed)}
    assert len(digests) == 1, "the .blend content must be identical across builds and to the committed one"
