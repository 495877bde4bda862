"""The core never imports Blender: parse every core file and look at its imports."""
import ast
import pathlib

CORE = pathlib.Path(__file__).resolve().parents[2] / "humanmodel_addon" / "core"
FORBIDDEN = {"bpy", "bmesh", "mathutils", "gpu", "bpy_extras"}


def test_no_blender_import_in_core():
    offenders = []
    files = sorted(CORE.rglob("*.py"))
    assert files, f"no core files found under {CORE}"
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                if name.split(".")[0] in FORBIDDEN:
                    offenders.append(f"{path.relative_to(CORE)}:{node.lineno} imports {name}")
    assert not offenders, "core must stay pure:\n" + "\n".join(offenders)
