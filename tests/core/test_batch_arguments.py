"""scripts/batch_model.py's argument checks (before any work, no bpy), its progress line, its plain terminal lines.

The batch never writes into a capture nor among a user's own files; a previous batch's output is resumed.
"""
import json
import os
import pathlib
import shutil
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "scripts")]

import batch_model  # noqa: E402
from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE  # noqa: E402
from humanmodel_batch import cluster, outputs, task  # noqa: E402


def tree(root: pathlib.Path) -> dict:
    return {str(p.relative_to(root)): (p.is_dir(), p.stat().st_size if p.is_file() else 0, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*"))}


def run(capsys, *args):
    code = batch_model.main([*args, "--workers", "0"])
    out = capsys.readouterr().out
    assert "template ready" not in out and "preparing the template" not in out, out  # refused before any work
    return code, out


@pytest.fixture
def capture(tmp_path):
    return pathlib.Path(shutil.copytree(SAMPLE_CAPTURE, tmp_path / "p1"))


def test_out_in_the_shipped_sample_or_inside_any_capture_is_refused(capture, tmp_path, capsys):
    before = tree(SAMPLE_CAPTURE)
    code, out = run(capsys, "--capture", str(SAMPLE_CAPTURE), "--out", str(SAMPLE_CAPTURE))
    assert code == 2 and "is the capture folder" in out and "outside it" in out
    assert tree(SAMPLE_CAPTURE) == before
    code, out = run(capsys, "--capture", str(capture), "--out", str(capture / "models"))
    assert code == 2 and "inside the capture" in out and not (capture / "models").exists()
    other = pathlib.Path(shutil.copytree(SAMPLE_CAPTURE, tmp_path / "other"))
    code, out = run(capsys, "--capture", str(capture), "--out", str(other / "out"))  # a capture not in this run
    assert code == 2 and f"inside the capture {other}" in out and not (other / "out").exists()
    code, out = run(capsys, "--capture", str(capture), "--out", str(tmp_path))  # the folder holding the capture
    assert code == 2 and f"holds the capture {capture}" in out


def test_a_folder_of_the_users_own_files_is_refused_and_a_previous_output_is_resumed(capture, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    (mine / "IMG_0001.png").write_bytes(b"\x89PNG")
    before = tree(mine)
    code, out = run(capsys, "--capture", str(capture), "--out", str(mine))
    assert code == 2 and "IMG_0001.png, notes.txt" in out and "new or empty folder" in out and "resume" in out
    assert tree(mine) == before
    # a previous batch of several: results, a finished capture's folder, an unfinished one, a staging folder
    prev = tmp_path / "prev"
    (prev / "p1").mkdir(parents=True)
    (prev / "p2").mkdir()
    (prev / f"{outputs.STAGING_PREFIX}p3-x").mkdir()
    for name in outputs.RESULTS_FILES:
        (prev / name).write_text("")
    (prev / "p1" / outputs.MARKER).write_text(json.dumps({}))
    (prev / "p1" / "model.blend").write_bytes(b"BLENDER")
    (prev / "p2" / "texture.png").write_bytes(b"\x89PNG")  # a publish stopped half-way: no marker yet
    (prev / ".DS_Store").write_bytes(b"")
    outputs.check_out_folder(prev, [capture])
    outputs.check_out_folder(tmp_path / "new", [capture])
    (prev / "p2" / "notes.txt").write_text("mine")
    with pytest.raises(outputs.OutputError, match="p2"):
        outputs.check_out_folder(prev, [capture])


def test_the_capture_and_out_arguments_say_what_to_give(capture, tmp_path, capsys):
    code, out = run(capsys, "--capture", str(capture / "capture.json"), "--out", str(tmp_path / "o"))
    assert code == 2 and "is a file; --capture takes the capture's folder" in out and str(capture) in out
    code, out = run(capsys, "--capture", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o"))
    assert code == 2 and "no such folder" in out
    (tmp_path / "empty").mkdir()
    code, out = run(capsys, "--capture", str(tmp_path / "empty"), "--out", str(tmp_path / "o"))
    assert code == 2 and "not a capture folder" in out
    (tmp_path / "file").write_text("x")
    code, out = run(capsys, "--capture", str(capture), "--out", str(tmp_path / "file"))
    assert code == 2 and "is a file; --out takes a folder" in out and "File exists" not in out
    assert not (tmp_path / "o").exists() and (tmp_path / "file").read_text() == "x"


def test_the_output_names_cover_every_file_a_capture_writes():
    from humanmodel_addon.core.stage_images import PREVIEW_NAMES

    written = {*task.expected_files(("blend", "glb", "fbx")), *(f"{k}.png" for k in PREVIEW_NAMES)}
    assert written == set(outputs.OUTPUT_FILES)


class _Stream:
    def __init__(self):
        self.text = ""

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_the_progress_line_shows_a_rate_only_with_a_modelled_capture():
    clock = iter([0.0, 30.0, 60.0, 90.0]).__next__
    stream = _Stream()
    bar = cluster.ProgressBar(3, stream=stream, clock=clock)
    bar.finished(False)
    assert "1 failed" in stream.text and "captures/min" not in stream.text and "left" not in stream.text
    bar.finished(True)
    assert stream.text.splitlines()[-1].endswith("2.0 captures/min, 30s left")  # 1 modelled in 60 s


def test_the_gltf_weights_line_is_said_plainly_and_other_lines_go_as_they_are():
    line = "WARNING: There are more than 4 joint vertex influences.The 4 with highest weight will be used (and " \
           "normalized)."
    plain = task.plain_line(line)
    assert "model.glb keeps each vertex's 4 strongest bone weights" in plain and "model.blend" in plain
    assert "WARNING" not in plain
    assert task.plain_line("ERROR: something else") == "Blender: ERROR: something else"
