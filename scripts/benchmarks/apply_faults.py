"""Apply and Reset under injected faults: every refusal or failed write leaves the scene exactly as it was.

Each case sets up a situation (the rig in an excluded collection, in Pose
Mode) or injects a fault into one write of the transaction (the rig's rest
pose, a shape key, the image, the material, the UV map, the stored
properties) by monkeypatching, runs the operator as a user would, and checks
the message and that the scene is unchanged (:func:`scene_state`: the mesh's
and rig's content digest, the data-blocks of ``bpy.data`` by name, the
mesh's and armature's own properties, materials, UV-map indices, visibility,
the active object and mode). The same cases run inside ``make test``
(``tests/blender/test_product_apply_faults.py``) and in ``make bench``
(``sections > reliability > apply_fault_cases / apply_fault_cases_restored``, through
``benchmarks/reliability.py``),
which runs them in a child Python with the bpy wheel.

Run alone: ``python scripts/benchmarks/apply_faults.py`` prints the JSON rows.
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import re
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[2]


@dataclasses.dataclass
class CaseResult:
    name: str
    expected: str
    message: str
    restored: bool
    differences: list

    @property
    def ok(self) -> bool:
        return self.restored and re.search(self.expected, self.message) is not None


def scene_state(body, rig) -> dict:
    """What a failed Apply or Reset must leave exactly as it was."""
    import bpy

    from humanmodel_addon.blender import template_io

    mesh = body.data
    blocks = {}
    for attr in dir(bpy.data):
        coll = getattr(bpy.data, attr, None)
        if isinstance(coll, bpy.types.bpy_prop_collection) and attr not in ("window_managers", "screens",
                                                                             "workspaces"):
            blocks[attr] = sorted(b.name for b in coll)
    return {
        "digest": template_io.content_digest(body, rig),
        "data": blocks,
        "mesh_props": {k: str(mesh[k])[:2000] for k in mesh.keys()},
        "rig_props": {k: str(rig.data[k])[:2000] for k in rig.data.keys()},
        "materials": [m.name if m else None for m in mesh.materials],
        "slots": [(slot.link, slot.material.name if slot.material else None) for slot in body.material_slots],
        "uv": (mesh.uv_layers.active_index, [layer.active_render for layer in mesh.uv_layers]),
        "rolls": [round(b.matrix_local.to_3x3().to_quaternion().w, 6) for b in rig.data.bones],
        "visibility": (rig.hide_get(), rig.hide_viewport, body.hide_get()),
        "active": (bpy.context.view_layer.objects.active.name if bpy.context.view_layer.objects.active else None),
        "mode": bpy.context.mode,
    }


def _fail_after(fn, exc=RuntimeError("injected fault")):
    """``fn`` doing its work, then raising the first time (a failure after the write, the hardest to take back)."""
    calls = [0]

    def wrapped(*args, **kw):
        out = fn(*args, **kw)
        calls[0] += 1
        if calls[0] == 1:
            raise exc
        return out
    return wrapped


def _fail_on_call(fn, n: int, exc=RuntimeError("injected fault")):
    """``fn``, raising on its ``n``-th call."""
    calls = [0]

    def wrapped(*args, **kw):
        calls[0] += 1
        if calls[0] == n:
            raise exc
        return fn(*args, **kw)
    return wrapped


def _cases():
    """(name, operator, expected message regex, setup(mp, body, rig) -> teardown or None)."""
    import bpy

    from humanmodel_addon.blender import armature_io, image_io, mesh_io, model_io

    def exclude(mp, body, rig):
        col = bpy.data.collections.new("HumanModel fault: rig")
        bpy.context.scene.collection.children.link(col)
        for c in list(rig.users_collection):
            c.objects.unlink(rig)
        col.objects.link(rig)
        lc = bpy.context.view_layer.layer_collection.children[col.name]
        lc.exclude = True

        def teardown():
            lc.exclude = False
            bpy.context.scene.collection.objects.link(rig)
            col.objects.unlink(rig)
            bpy.data.collections.remove(col)
        return teardown

    def pose_mode(mp, body, rig):
        bpy.context.view_layer.objects.active = rig
        bpy.ops.object.mode_set(mode="POSE")
        return lambda: (bpy.ops.object.mode_set(mode="OBJECT"),
                        setattr(bpy.context.view_layer.objects, "active", body))

    def patch(target, name, make):
        def setup(mp, body, rig):
            mp.setattr(target, name, make(getattr(target, name)))
        return setup

    def bad_atlas(mp, body, rig):
        from humanmodel_addon.blender import runtime
        import types

        st = runtime.state(bpy.context.scene)
        result = st.result
        n = len(result.vertices)
        fake = types.SimpleNamespace(camera_uv=None, visible=None, atlas=__import__("numpy").zeros((8, 8, 2)))
        st.result = dataclasses.replace(result, texture=fake)
        del n
        return lambda: setattr(st, "result", result)

    failed = r"Apply failed \(.*injected fault.*\); nothing was changed"
    first = [
        ("rig in an excluded collection", "apply", r"not in the view layer .*excluded", exclude),
        ("rig in Pose Mode", "apply", r"Object Mode", pose_mode),
        ("texture that is not an image", "apply", r"baked texture is not an image", bad_atlas),
        ("rest pose write fails after writing", "apply", failed, patch(armature_io, "write_rest", _fail_after)),
        ("third shape-key write fails", "apply", failed, patch(mesh_io, "write_key",
                                                               lambda f: _fail_on_call(f, 3))),
        ("vertex write fails after writing", "apply", failed, patch(mesh_io, "write_vertices", _fail_after)),
        ("image cannot be made", "apply", failed, patch(image_io, "image_from_array",
                                                        lambda f: _fail_on_call(f, 1))),
        ("material cannot be made", "apply", failed, patch(model_io, "_material", _fail_after)),
        ("UV map fails after it was added", "apply", failed, patch(model_io, "_restore_uv_indices",
                                                                   lambda f: _fail_on_call(f, 1))),
        ("last property write fails", "apply", failed, patch(model_io, "_set_prop",
                                                             lambda f: _fail_on_call(f, 3))),
    ]
    reset_failed = r"Reset failed \(.*injected fault.*\); nothing was changed"
    applied = [
        ("re-apply: rest pose write fails", "apply", failed, patch(armature_io, "write_rest", _fail_after)),
        ("re-apply: material cannot be made", "apply", failed, patch(model_io, "_material", _fail_after)),
        ("reset: rest pose write fails", "reset", reset_failed, patch(armature_io, "write_rest", _fail_after)),
        ("reset: property removal fails", "reset", reset_failed, patch(model_io, "_set_prop",
                                                                       lambda f: _fail_on_call(f, 2))),
        ("reset: rig in an excluded collection", "reset", r"not in the view layer", exclude),
    ]
    return first, applied


def _objects():
    import bpy

    from humanmodel_addon.blender import template_io

    (body,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_RIG)
    return body, rig


def _run_case(name, op, expected, setup) -> CaseResult:
    import bpy
    import pytest

    body, rig = _objects()
    with pytest.MonkeyPatch.context() as mp:
        teardown = None
        message = ""
        try:
            teardown = setup(mp, body, rig)
            before = scene_state(body, rig)
            try:
                outcome = getattr(bpy.ops.humanmodel, op)()
                message = f"unexpectedly {outcome}"
            except RuntimeError as err:
                message = str(err)
            after = scene_state(body, rig)
        finally:
            mp.undo()
            if teardown is not None:
                teardown()
    diff = sorted(k for k in before if before[k] != after[k])
    return CaseResult(name, expected, message, not diff, diff)


def run_fault_cases() -> list:
    """Every case on the shipped template with the sample capture (the add-on registered, a fresh scene).

    Returns
    -------
    list of CaseResult
    """
    import bpy

    from humanmodel_addon.blender import mesh_io

    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.humanmodel.add_template() == {"FINISHED"}
    body, _ = _objects()
    body.shape_key_add(name="Basis", from_mix=False)  # a user's key: the key writes are exercised
    smile = body.shape_key_add(name="Smile", from_mix=False)
    co = mesh_io.read_key(smile)
    co[:200, 1] -= 0.01
    mesh_io.write_key(smile, co)
    body.data.materials.append(bpy.data.materials.new("Artist Skin"))
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    params = bpy.context.scene.humanmodel.params
    params.texture_size = 64
    assert bpy.ops.humanmodel.build() == {"FINISHED"}
    first, applied = _cases()
    results = [_run_case(*case) for case in first]
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    results += [_run_case(*case) for case in applied]
    return results


def _child_main() -> None:
    os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))
    sys.path.insert(0, str(REPO))
    import logging

    logging.disable(logging.CRITICAL)
    import humanmodel_addon

    humanmodel_addon.register()
    results = run_fault_cases()
    print("HUMANMODEL_FAULTS " + json.dumps([dataclasses.asdict(r) | {"ok": r.ok} for r in results]), flush=True)
    os._exit(0)  # the bpy wheel can hang in its exit handlers once an add-on is registered


def child_lines(script: pathlib.Path, tag: str, *args, timeout_s: float = 600.0) -> list:
    """Run ``script`` in a child Python (the bpy wheel, a process of its own) and return its lines after ``tag``."""
    proc = subprocess.run([sys.executable, str(pathlib.Path(script).resolve()), *args], capture_output=True,
                          text=True, timeout=timeout_s, cwd=REPO)
    lines = [x[len(tag):] for x in proc.stdout.splitlines() if x.startswith(tag)]
    if not lines:
        raise RuntimeError(f"{pathlib.Path(script).name} did not run: {proc.stderr.strip().splitlines()[-1:]}")
    return lines


def measure(timeout_s: float = 600.0) -> dict:
    """Run the cases in a child Python (bpy); rows for ``sections > reliability``."""
    cases = json.loads(child_lines(pathlib.Path(__file__), "HUMANMODEL_FAULTS ", timeout_s=timeout_s)[0])
    return {"apply_fault_cases": len(cases), "apply_fault_cases_restored": sum(c["ok"] for c in cases),
            "apply_fault_failures": [f"{c['name']}: {c['message'][:200]} {c['differences']}"
                                     for c in cases if not c["ok"]]}, cases


def run(ctx) -> dict:
    """The Apply rows of ``sections > reliability`` (``benchmarks/reliability.py`` calls this)."""
    rows, cases = measure()
    rows["apply_fault_case_results"] = {c["name"]: "restored" if c["ok"] else c["message"][:200] for c in cases}
    return rows


if __name__ == "__main__":
    _child_main()
