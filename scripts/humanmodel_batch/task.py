"""One capture, start to finish, as a worker runs it: the pure core, then the Blender outputs.

Who writes the Blender outputs: **the worker that modelled the capture**, with its own ``bpy``. Applying the result and
saving the ``.blend`` (texture packed) and the exports is a real share of each capture (``timings_s["write"]``;
1.9 s of 10.1 s for the sample capture with a .glb, in one run); written by the client they would run one after
another and cap the speed-up of any cluster, and every result (a 2048² atlas, stage images, the
body) would travel back to the client first. ``bpy`` is a module in the same environment as the core, so a
worker that can run the core can write the model too. ``bpy`` holds one global scene, so a worker process runs
one capture at a time (:data:`_TASK_LOCK`; start workers with ``--nthreads 1``).

The template's prepared data is made once by the client (:func:`prepare_shared`): the reading of the rigged mesh,
anchors and mean-value encoding travel to the workers in :class:`SharedTemplate` (scattered once to every
worker); the UV layout at the run's texture size is written into the cache folder beside the encoding
(``pipeline.prepare_template``), and each worker process loads it from there on its first capture instead of
rasterising it. A worker only loads the template's objects into its scene to write the model into.
"""
from __future__ import annotations

import contextlib
import dataclasses
import html
import json
import math
import os
import pathlib
import re
import socket
import sys
import tempfile
import threading
import time

from humanmodel_addon.core.errors import HumanModelError

from . import outputs

#: One capture at a time per process: bpy has one scene, and the core's caches are per process.
_TASK_LOCK = threading.Lock()


@dataclasses.dataclass(frozen=True)
class SharedTemplate:
    """The template, prepared once and sent to every worker.

    Attributes
    ----------
    prepared : core.pipeline.PreparedTemplate
        Template (core names), anchors, mean-value encoding, and the cache folder holding the UV layout.
    user : core.template_prepare.UserTemplate
        The rig's real bone names and the checks' warnings (what Apply needs).
    uv_layer : str
        The body's UV map the atlas is laid out in ('' without one).
    key : str
        ``template_prepare.prepared_key`` of the template.
    template_file : str or None
        The ``--template`` .blend, None for the shipped template.
    body_name : str
        The body object in that file.
    to_template : (3, 3) float64
        The body's object space -> template space (units, facing), as ``user_template.SceneTemplate`` holds it.
    """

    prepared: object
    user: object
    uv_layer: str
    key: str
    template_file: str | None
    body_name: str
    to_template: object = None


@dataclasses.dataclass(frozen=True)
class Job:
    """One capture to model: where it is, where its outputs go, how.

    ``folder`` is the capture's output folder (``out`` itself for a single capture); ``name`` is used in the
    staging folder's name and the messages.
    """

    capture: str
    folder: str
    out: str
    name: str
    formats: tuple = ("blend",)
    params: object = None
    keep_template_size: bool = False


# --------------------------------------------------------------------------------------------------
# the template (bpy)


def load_template_objects(template_file: str | None, body_name: str | None = None):
    """Put the template's body and rig into the current (empty) scene; returns ``(body, rig)``.

    A ``--template`` file is loaded with scripts disabled: its Python drivers and registered text blocks never
    run (``use_scripts_auto_execute`` off, objects appended by ``bpy.data.libraries.load``).

    Raises
    ------
    HumanModelError
        The file is missing or unreadable, or holds no mesh with an Armature modifier.
    """
    import bpy

    from humanmodel_addon.blender import template_io, user_template

    if template_file is None:
        return template_io.append_shipped_template(bpy.context.scene.collection)
    path = pathlib.Path(template_file)
    if not path.is_file():
        raise HumanModelError(f"template file not found: {path}")
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False
    try:
        with bpy.data.libraries.load(str(path), link=False) as (src, dst):
            dst.objects = list(src.objects)
    except (OSError, RuntimeError) as err:
        raise HumanModelError(f"cannot read the template {path.name}: {_one_line(err)} (expected a .blend file "
                              "holding a rigged mesh)") from None
    objs = [o for o in dst.objects if o is not None]
    for o in objs:
        bpy.context.scene.collection.objects.link(o)
    bodies = [o for o in objs if o.type == "MESH" and user_template.armature_of(o) is not None]
    if body_name is not None:
        bodies = [o for o in bodies if o.name == body_name] or bodies
    if not bodies:
        raise HumanModelError(f"{path.name} holds no mesh with an Armature modifier (expected a rigged body)")
    return bodies[0], user_template.armature_of(bodies[0])


def prepare_shared(template_file: str | None, cache_dir: pathlib.Path, params) -> SharedTemplate:
    """Read and prepare the template once (client side, needs bpy): anchors, encoding, UV layout.

    The encoding and the UV layout at ``params.texture_size`` are cached under ``cache_dir`` (seconds the first
    time), where the workers read the layout.
    """
    import bpy

    from humanmodel_addon.blender import user_template

    bpy.ops.wm.read_homefile(use_empty=True)
    body, _ = load_template_objects(template_file)
    scene_template = user_template.read_scene_template(bpy.context, body)
    prepared = user_template.prepare(scene_template, pathlib.Path(cache_dir), params)
    return SharedTemplate(prepared=prepared, user=scene_template.user, uv_layer=scene_template.uv_layer,
                          key=scene_template.key,
                          template_file=None if template_file is None else str(template_file), body_name=body.name,
                          to_template=getattr(scene_template, "to_template", None))


# --------------------------------------------------------------------------------------------------
# one capture


def prepare_worker(shared: SharedTemplate, params=None) -> float:
    """Make a worker process ready to model: what :func:`prepare_shared` leaves in the client's process.

    ``bpy`` imported (on the calling thread: the worker's task thread, the one its captures run on) and the UV
    layout the texture stage bakes into read from the cache folder into this process's memory. Without it a
    worker's first capture pays both (a second or more); with it every capture costs the same. Returns the
    seconds it took.
    """
    t0 = time.perf_counter()
    with _TASK_LOCK, blender_console([]):  # what bpy prints as it starts (its colour management) is not news
        undo_malloc_trim()
        import_bpy()
        from humanmodel_addon.core.pipeline import PipelineParams, prepared_uv_layout

        prepared_uv_layout(shared.prepared.template, params or PipelineParams(), shared.prepared.cache_dir)
    return time.perf_counter() - t0


def model_capture(job: Job, shared: SharedTemplate) -> dict:
    """Model one capture into its output folder; returns its results row (see :func:`result_row`).

    Raises
    ------
    HumanModelError
        With the reason, for the user; the output folder is then exactly as it was.
    """
    console: list = []
    with _TASK_LOCK, blender_console(console):  # bpy's, OpenCV's and libpng's own lines: into the table
        undo_malloc_trim()
        row = _model_capture(job, shared)
    row["blender_log"] = console
    return row


_MALLOC_TUNED: list = []


def undo_malloc_trim() -> None:
    """Give glibc back a large mmap threshold in a worker that Dask's nanny started with ``MALLOC_TRIM_THRESHOLD_``.

    That variable (set by ``dask worker``'s nanny to return memory sooner) pins glibc's mmap threshold at 128 KiB:
    every larger NumPy array is then mapped and zeroed afresh, which measured 1.6x slower on array-heavy code on
    this machine. The LocalCluster starts its workers without it; this covers workers started elsewhere.
    """
    if _MALLOC_TUNED or "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return
    _MALLOC_TUNED.append(True)
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 32 * 1024 * 1024)  # M_MMAP_THRESHOLD: glibc's largest dynamic value
        libc.mallopt(-1, 64 * 1024 * 1024)  # M_TRIM_THRESHOLD: twice that, as glibc's dynamic rule keeps it
    except (OSError, AttributeError):
        pass  # not glibc: nothing to undo


def _model_capture(job: Job, shared: SharedTemplate) -> dict:
    from humanmodel_addon.core import capture_formats as captures
    from humanmodel_addon.core import pipeline, truth_measures
    from humanmodel_addon.core.measurements import in_cm

    t_all = time.perf_counter()
    outputs.check_destination(pathlib.Path(job.folder), expected_files(job.formats))
    t0 = time.perf_counter()
    capture, load_warnings = captures.load_any(job.capture)
    timings = {"load": time.perf_counter() - t0}
    result = pipeline.run(capture, shared.prepared, params=job.params)
    timings.update(result.timings)
    t0 = time.perf_counter()
    measured = truth_measures.measure(shared.prepared.template, result, capture,
                                      truth_measures.load_truth_if_any(job.capture))
    timings["measure"] = time.perf_counter() - t0

    staging = None
    try:
        t0 = time.perf_counter()
        staging = outputs.new_staging(pathlib.Path(job.out), job.name)
        images = _write_images(staging, result, capture)
        warnings = [*shared.user.warnings, *load_warnings, *result.warnings]
        warnings += _write_blender(staging, shared, result, capture, job.formats,
                                   keep_template_size=job.keep_template_size)
        applied = 1.0 if job.keep_template_size else float(result.scale)
        metrics = {"capture": job.capture, "vertices": int(len(result.vertices)),
                   "bones": int(len(result.bone_heads)), "timings_s": dict(result.timings),
                   "total_s": float(sum(result.timings.values())), "warnings": warnings,
                   "texture": "baked" if result.texture is not None else "capture color on camera UVs",
                   "truth": measured, "scale": applied, "real_scale": float(result.scale),
                   "keep_template_size": bool(job.keep_template_size),
                   "color_focal_error": result.focal_error,
                   "measurements_cm": in_cm(result.measurements) if result.measurements else {}}
        outputs.write_new_file(staging / "metrics.json", _json(metrics))
        outputs.write_new_file(staging / "report.html", _report_html(job.name, metrics, images).encode())
        timings["write"] = time.perf_counter() - t0
        timings["total"] = time.perf_counter() - t_all
        row = result_row(job, result, measured, timings, warnings)
        outputs.publish(staging, pathlib.Path(job.folder), job.capture, row)
        staging = None
    except OSError as err:  # a full disk, a read-only folder: say which folder and why, leave nothing behind
        where = err.filename or job.folder
        raise HumanModelError(f"could not write the outputs of {job.name} ({where}): "
                              f"{err.strerror or err}") from None
    finally:
        outputs.discard(staging)
    return row


def expected_files(formats) -> list:
    """The files every modelled capture writes (the stage images vary with the stages that ran)."""
    return ["model.blend", *(f"model.{f}" for f in formats if f != "blend"), "texture.png", "metrics.json",
            "report.html"]


def _write_images(staging: pathlib.Path, result, capture) -> dict:
    """Stage images and ``texture.png`` (the atlas, or the capture's color without a texture stage)."""
    from humanmodel_addon.core import stage_images

    images = {}
    for key, img in stage_images.stage_images(result, capture).items():
        outputs.write_new_file(staging / f"{key}.png", stage_images.png_bytes(img))
        images[key] = f"{key}.png"
    atlas_png = getattr(result.texture, "atlas_png", None) if result.texture is not None else None
    outputs.write_new_file(staging / "texture.png",
                           atlas_png if atlas_png is not None else stage_images.png_bytes(capture.color))
    return images


class WorkerSetupError(HumanModelError):
    """The worker, not the capture, cannot model (no bpy there): another worker, or another try, may."""


def import_bpy():
    """``bpy`` in a worker process.

    A worker spawned by a process that already imported the bpy wheel inherits its ``sys.path``, which then holds
    the wheel's ``scripts/modules`` folder; that folder's ``bpy`` package shadows the wheel's own and fails
    ("No module named '_bpy'"). Those entries are dropped before the first import (the wheel puts them back).
    """
    import sys

    if "bpy" not in sys.modules:
        marker = f"{os.sep}bpy{os.sep}"
        sys.path[:] = [p for p in sys.path if not (marker in p and f"{os.sep}scripts" in p)]
    try:
        import bpy
    except ImportError as err:
        raise WorkerSetupError(f"the worker on {socket.gethostname()} cannot import bpy ({err}): start the Dask "
                               "workers from an environment with the bpy wheel (see the README)") from None
    _quiet_worker_exit()
    return bpy


_QUIET_EXIT: list = []


def _quiet_worker_exit() -> None:
    """In a Dask worker process: whatever bpy prints while the process exits goes nowhere.

    bpy's exit handlers report its own unfreed memory ("Error: Not freed memory blocks ...", "Freeing memory
    after the leak detector has run ...") on the worker's stdout and stderr, which a LocalCluster shares with
    the batch's terminal: after the progress bar, those lines read like a failure. Registered after bpy's own
    exit handler, this one runs first (``atexit`` is last in, first out) and points both descriptors at
    ``os.devnull``. Not in the client's process (``--workers 0``), which ends with ``os._exit``.
    """
    if _QUIET_EXIT or "distributed" not in sys.modules:
        return
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return  # not inside a Dask worker
    _QUIET_EXIT.append(True)
    import atexit

    def silence():
        with contextlib.suppress(OSError, ValueError):
            for stream in (sys.stdout, sys.stderr):
                stream.flush()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.dup2(null, 2)

    atexit.register(silence)


def _write_blender(staging: pathlib.Path, shared: SharedTemplate, result, capture, formats, *,
                   keep_template_size: bool = False) -> list:
    """The model in a fresh scene: template loaded, the result applied, saved and exported into ``staging``."""
    bpy = import_bpy()

    from humanmodel_addon.blender import model_io, user_template

    bpy.ops.wm.read_homefile(use_empty=True)
    body, rig = load_template_objects(shared.template_file, shared.body_name)
    frame = {} if shared.to_template is None else {"to_template": shared.to_template}  # a rig's units, facing
    scene_template = user_template.SceneTemplate(body=body, rig=rig, user=shared.user, uv_layer=shared.uv_layer,
                                                 key=shared.key, **frame)
    warnings = model_io.apply_result(body, rig, scene_template, result, capture,
                                     keep_template_size=keep_template_size)
    for img in bpy.data.images:
        if img.name in (model_io.TEXTURE_IMAGE, model_io.CAMERA_IMAGE) and img.packed_file is None:
            img.pack()
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(staging / "model.blend"), copy=True, compress=True)
        if "glb" in formats:
            bpy.ops.export_scene.gltf(filepath=str(staging / "model.glb"), export_format="GLB",
                                      export_skins=True, export_morph=True, export_apply=False)
        if "fbx" in formats:
            bpy.ops.export_scene.fbx(filepath=str(staging / "model.fbx"), add_leaf_bones=False,
                                     path_mode="COPY", embed_textures=True)
    except RuntimeError as err:  # Blender reports a failed write as RuntimeError("Error: Cannot ...")
        raise HumanModelError(f"Blender could not write the model into {staging.parent}: "
                              f"{_one_line(err)}") from None
    return warnings


@contextlib.contextmanager
def blender_console(lines: list):
    """Collect what Blender prints to the process's stdout and stderr during the block into ``lines``.

    Blender's operators print from C (``Info: Saved copy as "model.blend"``) and its exporters from Python, straight
    to file descriptors 1 and 2: on a terminal those lines would land in the middle of the batch's progress bar
    (a LocalCluster's workers share the client's terminal). The descriptors, and ``sys.stdout`` and
    ``sys.stderr``, point at temporary files for the block, C's buffers are flushed before the descriptors are
    put back, and the lines are kept for the results table (``blender_log``). Where the descriptors cannot be
    duplicated, the block runs as it is.
    """
    fds = (1, 2)  # Blender writes to these whatever sys.stdout is
    try:
        saved = [os.dup(fd) for fd in fds]
    except OSError:
        yield
        return
    libc = _libc()
    # Python's own streams too: where sys.stdout is not descriptor 1 (pytest, an IDE), bpy's reports go there
    with tempfile.TemporaryFile() as tmp, tempfile.TemporaryFile("w+", encoding="utf-8") as text:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        try:
            for fd in fds:
                os.dup2(tmp.fileno(), fd)
            with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
                yield
        finally:
            if libc is not None:
                libc.fflush(None)  # what Blender's C code left in stdio's buffers
            for fd, dup in zip(fds, saved):
                os.dup2(dup, fd)
                os.close(dup)
            tmp.seek(0)
            text.seek(0)
            found = tmp.read().decode("utf-8", "replace").splitlines() + text.read().splitlines()
            lines.extend(t.rstrip() for t in found if t.strip())


def _libc():
    try:
        import ctypes

        return ctypes.CDLL(None)
    except (OSError, AttributeError):
        return None


def noteworthy(console: list) -> list:
    """The lines of Blender's console worth showing the user: its warnings and errors, without a clock prefix.

    The rest (``Info: Saved copy as ...``, the glTF exporter's progress) only confirms what the batch reports
    itself; all of it stays in the results (``blender_log``).
    """
    out = []
    for line in console:
        text = re.sub(r"^\d\d:\d\d:\d\d \| ", "", line)
        if re.search(r"\b(warning|error)\b", text, re.IGNORECASE) and not _OPTIONAL_LIBRARY.search(text):
            out.append(text)
    return out


def plain_line(line: str) -> str:
    """A noteworthy Blender line as the batch's terminal shows it: what it means for the user where that is known
    (:data:`PLAIN_LINES`), else ``Blender: <line>``. Blender's own line stays in ``blender_log``."""
    for pattern, meaning in PLAIN_LINES:
        if pattern.search(line):
            return meaning
    return f"Blender: {line}"


#: Blender lines whose plain meaning the terminal shows instead: (pattern, meaning).
PLAIN_LINES = (
    # glTF 2.0 viewers read 4 joint influences per vertex (JOINTS_0/WEIGHTS_0); the exporter keeps the 4
    # strongest and renormalises them. A body's blended bones (shoulders, hips) have more.
    (re.compile(r"more than 4 joint vertex influences", re.IGNORECASE),
     "note: model.glb keeps each vertex's 4 strongest bone weights (scaled to sum to 1), as glTF viewers expect; "
     "model.blend (and model.fbx) keep them all"),
)


#: The glTF exporter's report, when it is loaded, that a compression library it offers is missing (the ``bpy``
#: wheel ships neither Draco's nor MeshOptimizer's): an "ERROR" line about options the batch does not use, the
#: .glb is written in full. Left out of :func:`noteworthy`, kept in ``blender_log``.
_OPTIONAL_LIBRARY = re.compile(r"\b(Draco|MeshOptimizer) is not available because library could not be found")


def result_row(job: Job, result, measured: dict, timings: dict, warnings: list) -> dict:
    """The results-table row of a modelled capture.

    Keys: ``capture``, ``folder``, ``status`` ("modelled"), ``reason`` (''), ``height_m`` (the participant's
    height at real size, metres: the pipeline's measured height, or the rest-pose body's Z extent times its
    scale when the template has no measurement rules), ``measurements`` (the pipeline's body measurements at
    real size, metres, when it makes them),
    ``silhouette_diff_px`` / ``model_diff_px`` (the dissertation's contour Diff against the simulator's truth,
    when the capture has one, else None), ``joint_error_mean_m``, ``timings_s`` (per stage, ``load``, ``write``,
    ``total``), ``warnings``, ``worker`` (host:pid).
    """
    import numpy as np

    v = np.asarray(result.vertices, np.float64)
    found = getattr(result, "measurements", None)
    if found is None:
        found = getattr(result.reshape, "measurements", None)
    if dataclasses.is_dataclass(found):
        found = dataclasses.asdict(found)
    found = {k: _finite(x) for k, x in dict(found or {}).items()}
    height = found.get("height")
    if height is None and len(v):  # the body as Apply writes it: template size times the participant's scale
        height = _finite(float(v[:, 2].max() - v[:, 2].min()) * float(getattr(result, "scale", 1.0)))
    return {"capture": job.capture, "folder": job.folder, "status": "modelled", "reason": "",
            "height_m": height, "measurements": found,
            "silhouette_diff_px": _finite(measured.get("silhouette_contour_diff_px")),
            "model_diff_px": _finite(measured.get("model_contour_diff_px")),
            "joint_error_mean_m": _finite(measured.get("joint_error_rest_mean_m")),
            "timings_s": {k: round(float(s), 4) for k, s in timings.items()},
            "warnings": list(warnings), "worker": f"{socket.gethostname()}:{os.getpid()}"}


def _finite(x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, default=float) + "\n").encode()


def _one_line(err: BaseException) -> str:
    """The first non-empty line of an error's message (Blender's "Error: " prefix dropped)."""
    lines = [t for t in str(err).strip().splitlines() if t.strip()]
    return (lines[0] if lines else type(err).__name__).removeprefix("Error: ")


def _size_sentence(metrics: dict) -> str:
    """The report's line on the size the model was written at (the measurements are always the participant's)."""
    real = metrics.get("real_scale", metrics.get("scale", 1.0))
    if metrics.get("keep_template_size"):
        return (f"Written at the template's size (--keep-template-size); the participant is {real:.3f} times the "
                "template's. The measurements are the participant's.")
    focal = metrics.get("color_focal_error")
    lens = ("" if focal is None else f" The color camera's reported focal length measured {100 * abs(focal):.1f} % "
            f"too {'long' if focal > 0 else 'short'}; undone across the view.")
    return f"Written at the participant's real size: {real:.3f} times the template's.{lens}"


def _report_html(name: str, metrics: dict, images: dict) -> str:
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{v:.3f} s</td></tr>"
                   for k, v in metrics.get("timings_s", {}).items())
    flat = {k: v for k, v in metrics.get("truth", {}).items() if not isinstance(v, dict)}
    mrows = "".join(f"<tr><td>{html.escape(k)}</td><td>{v:.4g}</td></tr>" if isinstance(v, float) else
                    f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>" for k, v in flat.items())
    imgs = "".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(k)}"><figcaption>{html.escape(k)}'
                   "</figcaption></figure>" for k, f in images.items())
    warns = "".join(f"<li>{html.escape(w)}</li>" for w in metrics.get("warnings", []))
    sizes = "".join(f"<tr><td>{html.escape(k.replace('_', ' '))}</td><td>{v:.1f} cm</td></tr>"
                    for k, v in metrics.get("measurements_cm", {}).items())
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>HumanModel: {html.escape(name)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td{{border:1px solid #ccc;
padding:2px 8px}}figure{{display:inline-block;margin:4px}}img{{max-width:320px}}</style></head>
<body><h1>HumanModel: {html.escape(name)}</h1>
<p>{metrics["vertices"]} vertices, {metrics["bones"]} bones; total {metrics["total_s"]:.2f} s.</p>
<h2>Stages</h2>{imgs}
<h2>Measurements</h2><p>{html.escape(_size_sentence(metrics))}</p><table>{sizes or "<tr><td>none (the template has no measurement rules)</td></tr>"}</table>
<h2>Timings</h2><table>{rows}</table>
<h2>Metrics (simulator truth)</h2><table>{mrows or "<tr><td>no truth/ folder in this capture</td></tr>"}</table>
<h2>Warnings</h2><ul>{warns or "<li>none</li>"}</ul>
</body></html>
"""
