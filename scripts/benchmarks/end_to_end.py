"""End to end: a capture becomes a model — wall time in a warm and a fresh process, and Blender's main thread.

Measured on the benchmark population (``population.participants``), the whole
pipeline as shipped, texture at 2048² included:

- **warm process**: the template prepared once (as in Blender after the first
  build, or the batch script after its first capture); per capture the wall
  time of ``pipeline.run`` with its stage split.
- **fresh process, warm cache**: a new Python per capture of the population
  (interpreter start, imports, the template's encoding and UV layout loaded from
  the cache on disk, the capture loaded from its folder, the run); what a user's
  first Build in a new Blender session or one batch process per capture costs.
  The disk caches are warm as they are for an installed extension after its first
  use: one uncounted fresh run first fills the template cache, the system's file
  cache and the add-on's bytecode cache (a temporary ``PYTHONPYCACHEPREFIX``;
  ``PYTHONDONTWRITEBYTECODE`` is dropped for these processes, since a shell that
  sets it would have every fresh process compile the add-on's modules again,
  about 0.1 s that no installed extension pays). Beside each wall time, the CPU
  seconds of that process (user + system): the figure to compare changes by on
  a machine with other load.
- **Blender's main thread** during a modal Build of the sample capture (the bpy wheel, headless): the
  operator's own ``modal`` called with timer events every 20 ms while the
  stages run on the worker; the longest main-thread block is the longest
  ``modal`` call or the longest delay of a tick beyond its period (a worker
  holding the interpreter lock shows there). Esc-to-cancelled is the time
  ``modal`` takes to answer an Esc with ``CANCELLED`` in the middle of a run;
  the time the worker needs to reach its next stage boundary is reported beside
  it (it runs on, harmlessly, and its result is dropped).
"""
from __future__ import annotations

import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time
import types

from benchmarks.common import Section, md_table
from benchmarks.population import participants
from benchmarks.runs import prepared

GOAL_WARM_S = 1.0
MOONSHOT_WARM_S = 0.5
GOAL_FRESH_S = 2.0
GOAL_BLOCK_S = 0.1
GOAL_CANCEL_S = 0.2
#: Fresh processes started at most, one per participant (about 2 s each on 2 cores), after one uncounted one.
FRESH_COUNT = 10
TICK_S = 0.02

_FRESH_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
from humanmodel_addon.core import pipeline
from humanmodel_addon.core.capture_folder import load_capture
t_import = time.perf_counter()
prep = pipeline.prepare_template(cache_dir=sys.argv[2])
t_prep = time.perf_counter()
capture = load_capture(sys.argv[3])
t_load = time.perf_counter()
result = pipeline.run(capture, prep)
t_run = time.perf_counter()
print("RESULT " + json.dumps({"imports": t_import - t0, "prepare": t_prep - t_import, "load": t_load - t_prep,
                              "run": t_run - t_load, "stages": result.timings}))
"""


def _warm(ctx, people) -> list[dict]:
    from humanmodel_addon.core import pipeline
    from humanmodel_addon.core.errors import HumanModelError

    prep = prepared(ctx)
    for capture, _ in people:  # the first run in this process (lazy imports, memory) is not a warm one
        try:
            pipeline.run(capture, prep)
            break
        except HumanModelError:  # a refused participant is counted below like the others
            continue
    rows = []
    for i, (capture, _) in enumerate(people):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            result = pipeline.run(capture, prep)
        except HumanModelError as err:
            rows.append({"participant": i, "error": str(err)})
            continue
        rows.append({"participant": i, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                     "stages": dict(result.timings)})
    return rows


def _fresh_process(ctx, cache: pathlib.Path, folder: pathlib.Path, env: dict) -> dict:
    """One fresh Python running the pipeline on the capture in ``folder``: wall and CPU seconds and its split."""
    before = os.times()   # the children's user and system seconds (0 where the system does not count them)
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", _FRESH_SCRIPT, str(ctx.repo_root), str(cache), str(folder)],
                         capture_output=True, text=True, timeout=600, env=env)
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("RESULT ")]
    if run.returncode != 0 or not lines:
        return {"error": (run.stderr.strip().splitlines() or ["no output"])[-1]}
    return {"wall_s": wall, "cpu_s": cpu, **json.loads(lines[0][len("RESULT "):])}


def _fresh(ctx, people) -> list[dict]:
    from humanmodel_addon.core.capture_folder import save_capture

    cache = ctx.repo_root / ".cache" / "encodings"
    prepared(ctx)  # the cache on disk is warm
    rows = []
    with tempfile.TemporaryDirectory(prefix="hm-e2e-") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = str(pathlib.Path(tmp) / "bytecode")
        folders = []
        for i, (capture, _) in enumerate(people[:FRESH_COUNT]):
            folders.append(pathlib.Path(tmp) / f"p{i}")
            save_capture(capture, folders[-1])
        _fresh_process(ctx, cache, folders[0], env)   # uncounted: fills the bytecode and file caches
        for i, folder in enumerate(folders):
            rows.append({"participant": i, **_fresh_process(ctx, cache, folder, env)})
    return rows


def _blender_main_thread(ctx) -> dict:
    """The modal Build driven by timer events in the bpy wheel; see the module docstring."""
    import bpy

    import humanmodel_addon
    from humanmodel_addon.blender import operators, runtime
    from humanmodel_addon.blender.progress import ProgressReporter
    from humanmodel_addon.core.threaded_run import ThreadedRun

    op_cls = operators.HUMANMODEL_OT_build
    humanmodel_addon.register()
    try:
        bpy.ops.wm.read_homefile(use_empty=True)
        assert bpy.ops.humanmodel.add_template() == {"FINISHED"}
        assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
        context = bpy.context

        def start():
            op = types.SimpleNamespace(_timer=None, _gen=None, _run=None, _progress=None, _template=None,
                                       _warnings=[], report=lambda kind, msg: None)
            for name in ("_finish", "_complete", "modal"):
                setattr(op, name, types.MethodType(getattr(op_cls, name), op))
            why = op_cls._start(op, context)
            if why:
                raise RuntimeError(why)
            gen, capture, op._gen = op._gen, runtime.state(context.scene).capture, None
            op._progress = ProgressReporter(context)
            op._run = ThreadedRun(lambda: operators._with_stage_images(gen, capture))
            return op

        timer = types.SimpleNamespace(type="TIMER")
        builds = []
        for _ in range(2):  # the first also prepares the template in this process
            op = start()
            longest_call = longest_late = 0.0
            status = {"RUNNING_MODAL"}
            t_start = last = time.perf_counter()
            while status == {"RUNNING_MODAL"}:
                t0 = time.perf_counter()
                longest_late = max(longest_late, t0 - last - TICK_S)
                status = op.modal(context, timer)
                last = time.perf_counter()
                longest_call = max(longest_call, last - t0)
                time.sleep(TICK_S)
                last += TICK_S
            builds.append({"status": sorted(status)[0], "seconds": time.perf_counter() - t_start,
                           "longest_modal_call_s": longest_call, "longest_tick_delay_s": max(longest_late, 0.0)})
        # Esc in the middle of a run: after the first stage reported, during the next
        op = start()
        run = op._run
        while not any(ev.kind == "progress" for ev in [*run.poll()]):
            time.sleep(0.005)
        t0 = time.perf_counter()
        status = op.modal(context, types.SimpleNamespace(type="ESC"))
        cancel_s = time.perf_counter() - t0
        run.join(600)
        worker_stop_s = time.perf_counter() - t0
        return {"builds": builds, "cancel_status": sorted(status)[0], "cancel_s": cancel_s,
                "worker_stop_s": worker_stop_s}
    finally:
        humanmodel_addon.unregister()


def run(ctx) -> Section:
    people = participants(ctx)
    warm = _warm(ctx, people)
    fresh = _fresh(ctx, people)
    try:
        blender = _blender_main_thread(ctx)
    except ImportError as err:  # the bench venv always has bpy; say so if it does not
        blender = {"error": f"bpy not importable: {err}"}

    ok_warm = [r for r in warm if "wall_s" in r]
    ok_fresh = [r for r in fresh if "wall_s" in r]
    warm_median = statistics.median(r["wall_s"] for r in ok_warm) if ok_warm else float("nan")
    fresh_median = statistics.median(r["wall_s"] for r in ok_fresh) if ok_fresh else float("nan")
    warm_cpu_median = statistics.median(r["cpu_s"] for r in ok_warm) if ok_warm else float("nan")
    fresh_cpu_median = statistics.median(r["cpu_s"] for r in ok_fresh) if ok_fresh else float("nan")
    stage_names = list(ok_warm[0]["stages"]) if ok_warm else []
    stage_medians = {s: statistics.median(r["stages"][s] for r in ok_warm) for s in stage_names}
    rows = {"warm_median_s": warm_median, "warm_max_s": max((r["wall_s"] for r in ok_warm), default=float("nan")),
            "warm_median_cpu_s": warm_cpu_median,
            "fresh_median_s": fresh_median, "fresh_count": len(ok_fresh), "fresh_median_cpu_s": fresh_cpu_median,
            "fresh_max_s": max((r["wall_s"] for r in ok_fresh), default=float("nan")),
            "warm_stage_median_s": stage_medians,
            "warm": warm, "fresh": fresh, "warm_failed": len(warm) - len(ok_warm),
            "goal_warm_median_s": GOAL_WARM_S, "moonshot_warm_median_s": MOONSHOT_WARM_S,
            "goal_fresh_median_s": GOAL_FRESH_S, "goal_main_thread_max_block_s": GOAL_BLOCK_S,
            "goal_cancel_s": GOAL_CANCEL_S}
    if "builds" in blender:
        warm_build = blender["builds"][-1]
        rows["main_thread_max_block_s"] = max(warm_build["longest_modal_call_s"], warm_build["longest_tick_delay_s"])
        rows["main_thread_max_block_first_build_s"] = max(blender["builds"][0]["longest_modal_call_s"],
                                                          blender["builds"][0]["longest_tick_delay_s"])
        rows["cancel_s"] = blender["cancel_s"]
        rows["cancel_worker_stop_s"] = blender["worker_stop_s"]
    rows["blender"] = blender

    def met(v, goal):
        return "yes" if v == v and v <= goal else "no"

    md = [md_table(["measure", "value", "goal", "met"], [
        ["warm process, median wall per capture (s)", warm_median, f"≤ {GOAL_WARM_S} (moonshot {MOONSHOT_WARM_S})",
         met(warm_median, GOAL_WARM_S)],
        ["warm process, slowest capture (s)", rows["warm_max_s"], "", ""],
        ["  … median CPU per capture (s, all the process' threads)", warm_cpu_median, "", ""],
        [f"fresh process, warm cache, median wall (s, {len(ok_fresh)} captures)", fresh_median, f"≤ {GOAL_FRESH_S}",
         met(fresh_median, GOAL_FRESH_S)],
        ["  … slowest fresh process (s)", rows["fresh_max_s"], "", ""],
        ["  … median CPU of a fresh process (s, user + system)", fresh_cpu_median, "", ""],
        ["Blender main thread, longest block during a warm modal Build (s)",
         rows.get("main_thread_max_block_s", float("nan")), f"≤ {GOAL_BLOCK_S}",
         met(rows.get("main_thread_max_block_s", float("nan")), GOAL_BLOCK_S)],
        ["  … during the first Build of the session (s)", rows.get("main_thread_max_block_first_build_s", float("nan")),
         "", ""],
        ["Esc to cancelled (s)", rows.get("cancel_s", float("nan")), f"≤ {GOAL_CANCEL_S}",
         met(rows.get("cancel_s", float("nan")), GOAL_CANCEL_S)],
        ["  … until the worker reached its stage boundary (s)", rows.get("cancel_worker_stop_s", float("nan")), "", ""],
    ])]
    md.append("\nWarm process, median seconds per stage:\n\n")
    from humanmodel_addon.core.pipeline import RESHAPE_STAGES

    reshape = [s for s in stage_names if s in RESHAPE_STAGES]
    reshape_median = (statistics.median(sum(r["stages"][s] for s in reshape) for r in ok_warm)
                      if ok_warm and reshape else float("nan"))
    rows["warm_reshape_median_s"] = reshape_median
    md.append(md_table(["stage", "median (s)"], [[s, v] for s, v in stage_medians.items()]
                       + [[f"the reshaping ({', '.join(reshape)})", reshape_median]]))
    if ok_fresh:
        md.append("\nFresh process split (median seconds): ")
        md.append(", ".join(f"{k} {statistics.median(r[k] for r in ok_fresh):.2f}"
                            for k in ("imports", "prepare", "load", "run")) + "\n")
    errors = [r for r in warm + fresh if "error" in r]
    if errors:
        md.append("\nFailed runs: " + "; ".join(f"participant {r['participant']}: {r['error']}" for r in errors) + "\n")
    if "error" in blender:
        md.append(f"\nBlender main thread not measured: {blender['error']}\n")
    md.append("\nSee the module docstring of `scripts/benchmarks/end_to_end.py` for how each figure is taken; the "
              "machine's other load shows in every timing.\n")
    return Section(name="end_to_end", rows=rows, markdown="".join(md))
