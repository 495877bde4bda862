"""The built Linux zip validates, installs with Blender's own tool, enables, and registers."""
import os
import pathlib
import subprocess
import sys
import textwrap

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))

import build_extension  # noqa: E402

ENABLE = textwrap.dedent("""
    import sys, bpy
    repo_dir = sys.argv[-1]
    assert bpy.ops.preferences.extension_repo_add(
        name="humanmodel_test", type="LOCAL", use_custom_directory=True, custom_directory=repo_dir) == {"FINISHED"}
    module = [r.module for r in bpy.context.preferences.extensions.repos if r.name == "humanmodel_test"][0]
    assert bpy.ops.preferences.addon_enable(module=f"bl_ext.{module}.humanmodel") == {"FINISHED"}
    assert hasattr(bpy.types, "HUMANMODEL_OT_add_template"), "operator not registered"
    assert hasattr(bpy.types, "HUMANMODEL_PT_main"), "panel not registered"
    assert bpy.ops.humanmodel.add_template() == {"FINISHED"}
    bodies = [o for o in bpy.data.objects if o.get("humanmodel_role") == "body"]
    assert len(bodies) == 1 and len(bodies[0].data.vertices) == 13380
    print("ARTIFACT-OK")
""")


def test_manifest_validates():
    build_extension.run_blender_ext("validate", str(REPO))


def test_linux_zip_installs_and_registers(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "--platform", "linux-x64",
                    "--out", str(dist)], check=True, cwd=REPO)
    (zip_path,) = sorted(dist.glob("humanmodel-*-linux_x64.zip"))
    names = subprocess.run([sys.executable, "-m", "zipfile", "-l", str(zip_path)], capture_output=True,
                           text=True, check=True).stdout
    assert "templates/human_template.blend" in names and "scipy-" in names
    assert "tests/" not in names and "scripts/" not in names and ".ci/" not in names
    assert "numpy-" not in names, "numpy is never bundled"
    repo_dir = tmp_path / "extensions"
    repo_dir.mkdir()
    build_extension.run_blender_ext("install-files", "--local-dir", str(repo_dir), str(zip_path))
    script = tmp_path / "enable.py"
    script.write_text(ENABLE)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    result = subprocess.run([sys.executable, str(script), str(repo_dir)], capture_output=True, text=True,
                            env=env, cwd=tmp_path)
    assert "ARTIFACT-OK" in result.stdout, result.stdout[-2000:] + result.stderr[-2000:]
