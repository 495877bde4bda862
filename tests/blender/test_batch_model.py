"""scripts/batch_model.py: many captures on a Dask LocalCluster, resumable, crash-safe; the .glb re-imports.

One run on a LocalCluster of 2 worker processes models 6 captures (5 good, 1 corrupt; three of them share folder
names) while a worker is killed mid-run; a rerun skips the 5. The crash-safety cases (#21) run in this process
(``--workers 0``) with faults injected by monkeypatching, each checking the message and that the output folder is
exactly as it was. Textures are 64 texels square to keep the runs short.
"""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
import time

import bpy
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
BATCH = REPO / "scripts" / "batch_model.py"
FAST = ["--texture-size", "64"]
MARKER = "humanmodel-done.json"


def _env():
    return dict(os.environ, HUMANMODEL_CACHE_DIR=str(REPO / ".cache" / "encodings"))


def snapshot(root: pathlib.Path) -> dict:
    """Every entry under ``root`` (not following links): kind, size, mtime, link target."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = pathlib.Path(dirpath) / name
            st = os.lstat(p)
            link = os.readlink(p) if os.path.islink(p) else None
            kind = "link" if link is not None else ("dir" if p.is_dir() else "file")
            out[str(p.relative_to(root))] = (kind, st.st_size if kind == "file" else 0,
                                             st.st_mtime_ns if kind == "file" else 0, link)
    return out


@pytest.fixture(scope="module")
def sims(tmp_path_factory):
    """Capture folders with simulator truth: copies of the committed sample (a simulated participant)."""
    from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE

    root = tmp_path_factory.mktemp("sims")
    return [pathlib.Path(shutil.copytree(SAMPLE_CAPTURE, root / name)) for name in ("s11", "s12")]


@pytest.fixture(scope="module")
def six(sims, tmp_path_factory):
    """Six capture folders: a/p1, b/p1 and c/p1-2 (colliding names), p3, p4, and bad/p5 (truncated color.png)."""
    root = tmp_path_factory.mktemp("six")
    paths = [root / "a" / "p1", root / "b" / "p1", root / "c" / "p1-2", root / "p3", root / "p4", root / "bad" / "p5"]
    for i, p in enumerate(paths):
        shutil.copytree(sims[i % 2], p)
    data = (paths[-1] / "color.png").read_bytes()
    (paths[-1] / "color.png").write_bytes(data[: len(data) // 4])
    return paths


def _worker_pids(pid: int) -> list:
    import psutil

    kids = psutil.Process(pid).children(recursive=True)
    return [k.pid for k in kids if "multiprocessing.spawn" in " ".join(k.cmdline())
            and "resource_tracker" not in " ".join(k.cmdline())]


@pytest.fixture(scope="module")
def cluster_run(six, tmp_path_factory):
    """The 6 captures on 2 local workers; one worker is killed as soon as the first capture is modelled."""
    out = tmp_path_factory.mktemp("cluster") / "out"
    cmd = [sys.executable, str(BATCH), "--out", str(out), "--workers", "2", "--format", "blend", "glb", *FAST]
    for c in six:
        cmd += ["--capture", str(c)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(), cwd=REPO)
    lines, killed = [], []

    def read():
        for line in proc.stdout:
            lines.append(line)
            if not killed and ": modelled in " in line:
                pids = _worker_pids(proc.pid)
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=10)
    return out, proc.returncode, "".join(lines), cmd, killed


def test_cluster_writes_the_five_and_reports_the_corrupt_one(cluster_run, six):
    out, code, log, _, killed = cluster_run
    assert killed, "no worker was killed mid-run:\n" + log[-3000:]
    assert code == 1, log[-4000:]
    failures = [line for line in log.splitlines() if "FAILED" in line]
    assert len(failures) == 1 and "p5" in failures[0] and "color.png" in failures[0], failures
    assert "5 modelled, 0 skipped (already done), 1 failed, of 6 captures" in log
    # the glTF exporter's weights line said plainly, once; Blender's own line kept in the table
    assert log.count("model.glb keeps each vertex's 4 strongest bone weights") == 1 and "Blender: WARNING" not in log
    results = json.loads((out / "results.json").read_text())
    assert any("more than 4 joint vertex influences" in line for r in results["captures"]
               for line in r.get("blender_log") or [])
    assert results["summary"]["ran_on"] == "a local Dask cluster of 2 worker processes"
    assert results["summary"]["workers"] == 2
    folders = {"p1": six[0], "p1-2": six[1], "p1-2-2": six[2], "p3": six[3], "p4": six[4]}
    for name, cap in folders.items():
        d = out / name
        marker = json.loads((d / MARKER).read_text())
        assert marker["capture"] == str(cap.resolve())
        for f in ("model.blend", "model.glb", "texture.png", "metrics.json", "report.html", "contour.png"):
            assert (d / f).is_file() and (d / f).stat().st_size > 0, f"{name}/{f}"
            assert marker["files"][f] == (d / f).stat().st_size
        assert 'src="contour.png"' in (d / "report.html").read_text()
    assert sorted(p.name for p in out.iterdir()) == sorted([*folders, "results.csv", "results.json"]), \
        "a folder for the failed capture, or staging left behind"
    rows = {pathlib.Path(r["capture"]).name + ":" + pathlib.Path(r["folder"]).name: r
            for r in json.loads((out / "results.json").read_text())["captures"]}
    bad = rows["p5:p5"]
    # a refusal about the capture is not retried (the same file is refused again); once more only when the worker
    # killed mid-run had it queued (a worker's death is not its failure)
    assert bad["status"] == "failed" and "color.png" in bad["reason"] and bad["attempts"] in (1, 2)
    assert "warning:" in log or all(not r.get("warnings") for r in rows.values())  # the pipeline's, on the terminal
    good = [r for r in rows.values() if r["status"] == "modelled"]
    assert len(good) == 5
    for r in good:
        assert 1.0 < r["height_m"] < 2.3 and r["silhouette_diff_px"] is not None
        assert r["height_m"] == r["measurements"]["height"]  # the participant's height at real size
        assert {"silhouette", "decoding", "texture", "write", "total"} <= set(r["timings_s"])
        assert any("Saved copy as" in line for line in r["blender_log"])  # kept in the table ...
    # ... and off the terminal, with what the workers' bpy prints as they exit
    assert "Saved copy as" not in log and "Not freed memory" not in log and "leak detector" not in log, log[-3000:]
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("capture,folder,status,reason,height_m") and len(csv_lines) == 7
    header = csv_lines[0].split(",")
    assert {"m_height", "m_chest", "m_waist"} <= set(header)
    height = header.index("m_height")
    assert sum(1 for line in csv_lines[1:] if line.split(",")[height]) == 5  # every modelled capture's


def test_rerun_skips_the_five_and_sends_the_corrupt_one_to_a_running_scheduler(cluster_run):
    """The rerun goes to a running cluster (--scheduler ADDRESS), as on other machines."""
    from dask.distributed import LocalCluster

    out, _, _, cmd, _ = cluster_run
    before = {p.name: (p / "model.blend").stat().st_mtime_ns for p in out.iterdir() if p.is_dir()}
    i = cmd.index("--workers")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as running:
        rerun = [*cmd[:i], "--scheduler", running.scheduler_address, *cmd[i + 2:]]
        proc = subprocess.run(rerun, capture_output=True, text=True, env=_env(), cwd=REPO, timeout=300)
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"on the Dask scheduler {running.scheduler_address}" in proc.stdout
    assert "0 modelled, 5 skipped (already done), 1 failed, of 6 captures" in proc.stdout
    assert proc.stdout.count("already modelled") == 5
    assert {p.name: (p / "model.blend").stat().st_mtime_ns for p in out.iterdir() if p.is_dir()} == before


def test_glb_reimports_with_armature_and_weights(cluster_run, scene):
    out = cluster_run[0]
    assert bpy.ops.import_scene.gltf(filepath=str(out / "p3" / "model.glb")) == {"FINISHED"}
    rigs = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    # (the glTF importer adds an "Icosphere" as the bones' display shape)
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.vertex_groups]
    assert len(rigs) == 1 and len(rigs[0].data.bones) == 53
    (body,) = meshes
    assert any(m.type == "ARMATURE" and m.object == rigs[0] for m in body.modifiers) or body.parent == rigs[0]
    assert len(body.vertex_groups) > 40
    weighted = sum(1 for v in body.data.vertices if any(g.weight > 0 for g in v.groups))
    assert weighted == len(body.data.vertices)


def test_ctrl_c_on_the_cluster_reports_every_finished_capture_without_tracebacks(six, tmp_path):
    """SIGINT to the batch's whole process group (a terminal's Ctrl-C) once the first capture is reported: the
    workers leave it to the client, which reports and tables every capture with a completion marker, exit 130."""
    out = tmp_path / "out"
    cmd = [sys.executable, str(BATCH), "--out", str(out), "--workers", "2", *FAST]
    for c in six[2:5]:
        cmd += ["--capture", str(c)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(), cwd=REPO,
                            start_new_session=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if ": modelled in " in line and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
                break
        lines += proc.stdout.readlines()
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    log = "".join(lines)
    assert proc.returncode == 130, log[-3000:]
    assert "Traceback" not in log and "KeyboardInterrupt" not in log and "leaked" not in log, log[-3000:]
    assert "interrupted: the captures already modelled are kept" in log
    finished = sorted(m.parent.name for m in out.glob(f"*/{MARKER}"))
    assert finished, log[-3000:]
    table = (out / "results.csv").read_text()
    for name in finished:
        assert f"{name}: modelled in " in log and f"{out / name}," in table


# --------------------------------------------------------------------------------------------------
# crash safety (#21), in this process with faults injected


def test_blender_console_lines_go_to_the_table_not_the_terminal(tmp_path, capfd, scene):
    from humanmodel_batch import task

    lines = []
    with task.blender_console(lines):
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "x.blend"), copy=True)  # prints from C
        os.write(2, b"21:19:52 | WARNING: There are more than 4 joint vertex influences.\n")
        os.write(1, b"ERROR Draco is not available because library could not be found at /x/libbf_intern_draco.so\n")
    printed = capfd.readouterr()
    assert "Saved copy as" not in printed.out + printed.err and "WARNING" not in printed.err
    assert any("Saved copy as" in line for line in lines)
    assert task.noteworthy(lines) == ["WARNING: There are more than 4 joint vertex influences."]


def _main(capsys, *args):
    import batch_model

    code = batch_model.main([*args, "--workers", "0", "--retries", "0", *FAST])
    return code, capsys.readouterr().out


@pytest.fixture(scope="module")
def modelled(sims, tmp_path_factory):
    """One capture modelled into its own OUT (the state a finished run leaves)."""
    import batch_model

    out = tmp_path_factory.mktemp("done") / "out"
    assert batch_model.main(["--capture", str(sims[0]), "--out", str(out), "--workers", "0", *FAST]) == 0
    return out


def test_a_finished_capture_is_skipped_and_overwrite_redoes_it(modelled, sims, tmp_path, capsys, scene):
    out = tmp_path / "out"
    shutil.copytree(modelled, out, symlinks=True)
    before = snapshot(out)
    code, log = _main(capsys, "--capture", str(sims[0]), "--out", str(out))
    assert code == 0 and "0 modelled, 1 skipped (already done), 0 failed" in log
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert summary["ran_on"] is None and summary["workers"] == 0  # nothing ran
    assert {k: v for k, v in snapshot(out).items() if not k.startswith("results.")} == \
        {k: v for k, v in before.items() if not k.startswith("results.")}


def test_a_killed_run_is_redone_and_planted_links_are_not_followed(sims, tmp_path, capsys, scene):
    """What `kill -9` while writing left (a staging folder, a partial model, texture.png, no marker), and links
    planted under temporary names: the rerun models it, removes the staging, and writes through no link."""
    out = tmp_path / "out"
    out.mkdir()
    staging = out / ".humanmodel-staging-s11-x1y2z3"
    staging.mkdir()
    (staging / "model.blend@").write_bytes(b"BLENDER-half")
    (out / "texture.png").write_bytes(b"\x89PNG half")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for name in (".report.html.tmp", ".texture.png.tmp", ".model.tmp.blend", ".results.json.tmp", "report.html"):
        (elsewhere / name).write_text("precious")
        (out / name).symlink_to(elsewhere / name)
    code, log = _main(capsys, "--capture", str(sims[0]), "--out", str(out))
    assert code == 0, log
    assert "kept existing" not in log and "1 modelled, 0 skipped (already done), 0 failed" in log
    assert "removed 1 unfinished staging folder" in log
    assert not staging.exists() and (out / "model.blend").stat().st_size > 1000
    assert json.loads((out / MARKER).read_text())["capture"] == str(sims[0].resolve())
    assert all((elsewhere / n).read_text() == "precious" for n in os.listdir(elsewhere))
    assert not (out / "report.html").is_symlink() and "<html" in (out / "report.html").read_text()
    for name in (".report.html.tmp", ".texture.png.tmp", ".model.tmp.blend", ".results.json.tmp"):
        assert os.readlink(out / name) == str(elsewhere / name)  # left as they were


def test_a_full_disk_leaves_the_folder_as_it_was(modelled, sims, tmp_path, capsys, monkeypatch, scene):
    from humanmodel_batch import outputs

    out = tmp_path / "out"
    shutil.copytree(modelled, out, symlinks=True)
    before = snapshot(out)
    real, calls = outputs.write_new_file, []

    def full(path, data):
        calls.append(path)
        if len(calls) == 3:  # after two stage images
            real(path, data[: len(data) // 2])
            raise OSError(28, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(outputs, "write_new_file", full)
    code, log = _main(capsys, "--capture", str(sims[0]), "--out", str(out), "--overwrite")
    assert code == 1
    (line,) = [x for x in log.splitlines() if "FAILED" in x]
    assert "No space left on device" in line and "s11" in line
    assert snapshot(out) == before


def test_a_folder_where_model_blend_goes_fails_cleanly(sims, tmp_path, capsys, scene):
    """Checked before the capture is modelled (no time lost; publishing checks every staged name again)."""
    name = "model.blend"
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    (out / name / "keep.txt").write_text("mine")
    before = snapshot(out)
    code, log = _main(capsys, "--capture", str(sims[0]), "--out", str(out))
    assert code == 1
    (line,) = [x for x in log.splitlines() if "FAILED" in x]
    assert f"{name} is a folder where the batch writes the file {name}" in line
    assert snapshot(out) == before


def test_a_failed_capture_leaves_no_folder(six, tmp_path, capsys, scene):
    out = tmp_path / "fresh"
    code, log = _main(capsys, "--capture", str(six[-1]), "--out", str(out))
    assert code == 1 and "color.png" in log and "0 modelled, 0 skipped (already done), 1 failed" in log
    assert not out.exists()


def test_a_template_with_a_scripted_driver_is_blocked_and_the_process_exits(sims, tmp_path, scene):
    from humanmodel_addon.blender import template_io

    body, _ = template_io.append_shipped_template(bpy.context.scene.collection)
    fc = body.driver_add("location", 0)
    fc.driver.type = "SCRIPTED"
    flag = tmp_path / "driver-ran"
    fc.driver.expression = f"__import__('pathlib').Path({str(flag)!r}).touch() or 0"
    template = tmp_path / "driven.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(template), copy=True)
    out = tmp_path / "out"
    cmd = [sys.executable, str(BATCH), "--capture", str(sims[0]), "--out", str(out), "--template", str(template),
           "--workers", "0", *FAST]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (out / "model.blend").is_file() and (out / MARKER).is_file()
    assert not flag.exists(), "the template's Python driver ran"
    assert time.monotonic() - t0 < 300


def test_keep_template_size_writes_the_template_size_and_says_so(modelled, sims, tmp_path, capsys, scene):
    """The default writes the participant at real size; --keep-template-size the template's, with the scale in the
    metrics, the report and the mesh's metadata."""
    from humanmodel_addon.blender import model_io, template_io

    out = tmp_path / "out"
    code, _ = _main(capsys, "--capture", str(sims[1]), "--out", str(out), "--keep-template-size")
    assert code == 0
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert summary["ran_on"] == "this process" and summary["workers"] == 0
    real = json.loads((modelled / "metrics.json").read_text())
    kept = json.loads((out / "metrics.json").read_text())
    assert real["scale"] == real["real_scale"] != 1.0 and not real["keep_template_size"]
    assert kept["scale"] == 1.0 and kept["keep_template_size"] and kept["real_scale"] == real["real_scale"]
    assert "(--keep-template-size)" in (out / "report.html").read_text()
    # the simulator's color camera reports a focal length ~2 % long: measured, and said where it is undone
    assert 0.005 < real["color_focal_error"] < 0.05
    assert "focal length measured" in (modelled / "report.html").read_text()
    heights = []
    for folder in (modelled, out):
        with bpy.data.libraries.load(str(folder / "model.blend"), link=False) as (src, dst):
            dst.objects = list(src.objects)
        objs = [o for o in dst.objects if o is not None]
        (body,) = template_io.find_tagged(objs, template_io.ROLE_BODY)
        z = [v.co.z for v in body.data.vertices]
        heights.append((max(z) - min(z), json.loads(body.data[model_io.PROP_META])["scale"]))
        for o in objs:
            bpy.data.objects.remove(o)
    (h_real, s_real), (h_kept, s_kept) = heights
    assert s_real == real["scale"] and s_kept == 1.0
    assert h_real / h_kept == pytest.approx(real["scale"], rel=0.03)   # the scale, and the focal correction
