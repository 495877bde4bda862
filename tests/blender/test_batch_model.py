"""scripts/batch_model.py on three simulated captures, one corrupt; the .glb re-imports with its skin."""
import json
import os
import pathlib
import subprocess
import sys

import bpy
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory):
    from humanmodel_addon.core.simulator import simulate_participant, write_participant

    root = tmp_path_factory.mktemp("batch")
    caps = []
    for i, seed in enumerate((11, 12, 13)):
        capture, truth = simulate_participant(seed)
        caps.append(write_participant(root / f"person{i}", capture, truth))
    data = (caps[1] / "color.png").read_bytes()
    (caps[1] / "color.png").write_bytes(data[: len(data) // 4])  # truncated: a corrupt capture
    out = root / "out"
    env = dict(os.environ, HUMANMODEL_CACHE_DIR=str(REPO / ".cache" / "encodings"))
    cmd = [sys.executable, str(REPO / "scripts" / "batch_model.py"), "--out", str(out), "--format", "blend", "glb"]
    for c in caps:
        cmd += ["--capture", str(c)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    return caps, out, proc, cmd, env


def test_two_models_one_clear_failure(batch_run):
    caps, out, proc, _, _ = batch_run
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    failures = [line for line in proc.stdout.splitlines() if "FAILED" in line]
    assert len(failures) == 1 and "person1" in failures[0] and "color.png" in failures[0], failures
    for name in ("person0", "person2"):
        d = out / name
        for f in ("model.blend", "model.glb", "texture.png", "metrics.json", "report.html", "contour.png"):
            assert (d / f).is_file() and (d / f).stat().st_size > 0, f"{name}/{f}"
        metrics = json.loads((d / "metrics.json").read_text())
        assert set(metrics["timings_s"]) >= {"silhouette", "reshape", "rig"}
        assert "silhouette_contour_diff_px" in metrics["truth"]
        assert 'src="contour.png"' in (d / "report.html").read_text()
        assert not list(d.glob(".*.tmp*")), "temporary files left behind"
    assert not (out / "person1" / "model.blend").exists()
    for stage in ("silhouette", "reshape", "texture"):
        assert any(f"person0: {stage}" in line for line in proc.stdout.splitlines()), stage


def test_existing_outputs_kept_without_overwrite(batch_run):
    caps, out, _, _, env = batch_run
    before = (out / "person0" / "metrics.json").stat().st_mtime_ns
    cmd = [sys.executable, str(REPO / "scripts" / "batch_model.py"), "--out", str(out / "person0"),
           "--capture", str(caps[0])]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "kept existing" in proc.stdout
    assert (out / "person0" / "metrics.json").stat().st_mtime_ns == before


def test_glb_reimports_with_armature_and_weights(batch_run, scene):
    _, out, _, _, _ = batch_run
    assert bpy.ops.import_scene.gltf(filepath=str(out / "person0" / "model.glb")) == {"FINISHED"}
    rigs = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    # (the glTF importer adds an "Icosphere" as the bones' display shape)
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.vertex_groups]
    assert len(rigs) == 1 and len(rigs[0].data.bones) == 53
    (body,) = meshes
    assert any(m.type == "ARMATURE" and m.object == rigs[0] for m in body.modifiers) or body.parent == rigs[0]
    assert len(body.vertex_groups) > 40
    weighted = sum(1 for v in body.data.vertices if any(g.weight > 0 for g in v.groups))
    assert weighted == len(body.data.vertices)
