"""Build personalised rigged models from many capture folders, headless, on a Dask cluster or here.

Usage (Blender, or plain Python with the ``bpy`` wheel)::

    blender --background --factory-startup --python scripts/batch_model.py -- \\
        --capture DIR [--capture DIR ...] [--template FILE.blend] --out OUTDIR \\
        [--format blend glb fbx] [--overwrite] [--scheduler ADDRESS | --workers N] [--texture-size S]
        [--keep-template-size]
    python scripts/batch_model.py --capture DIR ... --out OUTDIR

Per capture it writes ``model.blend`` (rig, weights, texture packed), any requested exports (``model.glb`` with
skins, ``model.fbx``), ``texture.png``, stage images, ``metrics.json``, ``report.html`` and, last, the completion
marker ``humanmodel-done.json``. The model is written at the participant's real size in metres, standing on the
rig's floor; ``--keep-template-size`` keeps the template's size (the scale applied is in ``metrics.json`` and the
report either way). With one capture the files go into OUTDIR itself (``make demo`` wants
``out/demo/model.blend``); with several, into distinct ``OUTDIR/<capture folder name>[-k]/`` folders. The run's
table goes to ``OUTDIR/results.csv`` and ``results.json``. OUTDIR is refused, before any work, when it is a capture
folder or lies inside one, or already holds files that are not a previous batch's (``outputs.check_out_folder``);
a previous batch's OUTDIR is resumed. Ctrl-C (or SIGTERM) stops the run with every finished capture reported and in
the table (exit 130, 143).

Crash-safe (``humanmodel_batch.outputs``): files are written in a private staging folder and moved into place, the
marker last; a capture whose marker is there is skipped (``--overwrite`` redoes it), anything unfinished is redone;
a failed capture leaves no folder. A failed capture is retried once, then reported with its reason; the others go
on; the exit code is 1 when any failed (2 when the batch could not start).

Where it runs (``humanmodel_batch.cluster``): ``--scheduler ADDRESS`` sends one task per capture to a running Dask
cluster; otherwise a LocalCluster of ``--workers N`` processes (default: one per core) runs here; ``--workers 0``
(or a single capture) runs in this process. The template is prepared once here and shared with the workers.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import pathlib
import signal
import sys
import threading
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
for _p in (REPO, REPO / "scripts"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))


def _argv(argv):
    if argv is not None:
        return list(argv)
    args = sys.argv[1:]
    if "--" in sys.argv:  # blender ... --python batch_model.py -- <our arguments>
        args = sys.argv[sys.argv.index("--") + 1:]
    elif any(a.endswith("batch_model.py") for a in sys.argv[:-1]) and "--python" in sys.argv:
        args = []
    return args


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="batch_model.py", description=__doc__.splitlines()[0])
    p.add_argument("--capture", action="append", required=True, type=pathlib.Path, metavar="DIR",
                   help="a capture folder (HumanModel, TUM RGB-D or fakenect); repeat for several")
    p.add_argument("--template", type=pathlib.Path, default=None, metavar="FILE.blend",
                   help="a .blend holding the rigged mesh to personalise (default: the shipped template); "
                        "loaded with scripts disabled")
    p.add_argument("--out", required=True, type=pathlib.Path, metavar="OUTDIR")
    p.add_argument("--format", nargs="+", default=["blend"], choices=["blend", "glb", "fbx"])
    p.add_argument("--overwrite", action="store_true", help="redo captures that are already modelled")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=_cores(), metavar="N",
                   help="LocalCluster worker processes (default: one per core, here %(default)s); 0: this process")
    p.add_argument("--retries", type=int, default=1, metavar="N", help="tries again of a failed capture (default 1)")
    p.add_argument("--texture-size", type=int, default=2048, metavar="S", help="texture atlas side in texels")
    p.add_argument("--keep-template-size", action="store_true",
                   help="write the model at the template's size instead of the participant's real size")
    args = p.parse_args(_argv(argv))
    if args.workers < 0 or args.retries < 0:
        p.error("--workers and --retries must be 0 or more")
    if not 8 <= args.texture_size <= 16384:
        p.error("--texture-size must be 8..16384 texels")
    return args


def _say(msg: str) -> None:
    print(f"[batch] {msg}", flush=True)


def _bpy_is_a_module() -> bool:
    """True on the bpy wheel; False inside Blender, whose Python cannot start LocalCluster workers with bpy.

    (Under ``blender --background`` the batch runs in Blender's own process unless ``--scheduler`` sends it to
    workers started from the bpy wheel.)
    """
    import bpy

    return bool(getattr(bpy.app, "module", False))


INTERRUPTED = "interrupted: the captures already modelled are kept; a rerun models the rest"


def _capture_line(row: dict) -> str:
    name = pathlib.Path(row["capture"]).name
    if row["status"] == "failed":
        tries = row.get("attempts", 1)
        return f"FAILED {name}: {row['reason']}" + (f" (after {tries} attempts)" if tries > 1 else "")
    t = row.get("timings_s") or {}
    stages = ", ".join(f"{k} {v:.1f}" for k, v in t.items() if k != "total")
    return f"{name}: modelled in {t.get('total', 0.0):.1f} s ({stages}) -> {row['folder']}"


def check_capture_argument(capture: pathlib.Path) -> pathlib.Path:
    """The resolved folder of one ``--capture``; a missing path, a file or a folder holding no capture is refused.

    Raises
    ------
    HumanModelError
        With what was given and what to give instead (the folder of a capture). A capture folder whose files
        are corrupt passes: that capture fails on its own, the others go on.
    """
    from humanmodel_addon.core.capture_formats import detect_format
    from humanmodel_addon.core.errors import HumanModelError

    path = pathlib.Path(capture).expanduser().resolve()
    if not os.path.lexists(path):
        raise HumanModelError(f"--capture {capture}: no such folder (expected a capture folder: one holding "
                              "capture.json, a TUM RGB-D sequence or a fakenect recording)")
    if not path.is_dir():
        raise HumanModelError(f"--capture {capture} is a file; --capture takes the capture's folder "
                              f"(here probably {path.parent})")
    detect_format(path)  # says what a capture folder holds
    return path


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM (``kill``, a job scheduler's stop) ends the run as Ctrl-C does: the finished captures reported and
    in the table, the cluster closed, instead of the process vanishing mid-write (and the multiprocessing
    resource tracker then reporting the cluster's semaphores as leaked). Yields a dict that gets the signal's
    number. Only in the main thread (elsewhere Python cannot set handlers)."""
    seen: dict = {}
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def stop(signum, frame):
        seen["signal"] = signum
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv=None) -> int:
    """Run the batch; returns the exit code (0 all modelled or skipped, 1 some failed, 2 could not start)."""
    from humanmodel_addon.core.errors import HumanModelError

    args = parse_args(argv)
    out = pathlib.Path(os.path.abspath(args.out.expanduser()))
    try:  # what the arguments name, before any work (the template takes seconds to prepare)
        from humanmodel_batch import outputs

        outputs.check_out_folder(out, [check_capture_argument(c) for c in args.capture])
    except HumanModelError as err:
        _say(f"FAILED: {err}")
        return 2
    created = not os.path.lexists(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _say(f"FAILED: cannot make the output folder {out}: {err.strerror or err}")
        return 2
    single_failed, stop = True, {}
    try:
        with _terminate_as_interrupt() as stop:
            code, single_failed = _run(args, out)
        if code == 130 and stop.get("signal") == signal.SIGTERM:
            code = 128 + signal.SIGTERM
    except HumanModelError as err:
        _say(f"FAILED: {err}")
        code = 2
    except OSError as err:
        _say(f"FAILED: cannot write into {out}: {err.strerror or err}")
        code = 2
    except KeyboardInterrupt:
        _say(INTERRUPTED)
        code = 130 if stop.get("signal") != signal.SIGTERM else 128 + signal.SIGTERM
    if created and single_failed:  # a single capture's folder is OUT itself: a failure leaves none
        with contextlib.suppress(OSError):
            os.rmdir(out)  # only when empty: nothing of anyone else's is ever removed
    return code


def _run(args, out: pathlib.Path) -> tuple:
    from humanmodel_addon.core.pipeline import PipelineParams
    from humanmodel_batch import cluster, outputs
    from humanmodel_batch.task import noteworthy, plain_line, prepare_shared

    with outputs.OutputLock(out):
        stale = outputs.remove_stale_staging(out)
        if stale:
            _say(f"removed {len(stale)} unfinished staging folder(s) a stopped run left in {out}")
        params = PipelineParams(texture_size=args.texture_size)
        plan = cluster.plan(args.capture, out, overwrite=args.overwrite, formats=args.format, params=params,
                            keep_template_size=args.keep_template_size)
        for d in plan.duplicates:
            _say(f"{d} is listed more than once; modelled once")
        for row in plan.skipped:
            _say(f"{pathlib.Path(row['capture']).name}: already modelled in {row['folder']} (kept; --overwrite "
                 "redoes it)")
        rows = list(plan.skipped)
        interrupted, where, workers = False, None, 0
        if plan.jobs:
            here = not args.scheduler and (min(args.workers, len(plan.jobs)) <= 1 or not _bpy_is_a_module())
            workers = 0 if here else min(args.workers, len(plan.jobs))
            where = (f"the Dask scheduler {args.scheduler}" if args.scheduler else
                     "this process" if here else f"a local Dask cluster of {workers} worker processes")
            _say(f"{len(plan.jobs)} capture(s) to model on {where}; preparing the template once")
            t0 = time.perf_counter()
            cache = pathlib.Path(os.environ.get("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings")))
            shared = prepare_shared(args.template, cache, params)
            _say(f"template ready in {time.perf_counter() - t0:.1f} s")
            if here:
                runner = cluster.run_here(plan.jobs, shared, retries=args.retries)
            else:
                runner = cluster.run_on_dask(plan.jobs, shared, scheduler=args.scheduler,
                                             workers=workers, retries=args.retries)
            bar = cluster.ProgressBar(len(plan.jobs))
            shown: set = set()

            def report(row):
                rows.append(row)
                bar.message(f"[batch] {_capture_line(row)}")
                for warning in row.get("warnings") or []:  # the pipeline's, about this capture
                    bar.message(f"[batch]   warning: {warning}")
                for line in noteworthy(row.get("blender_log") or []):  # all of it is in results.json
                    line = plain_line(line)
                    if line not in shown:  # the same exporter warning for every capture: once
                        shown.add(line)
                        bar.message(f"[batch] {line}")
                bar.finished(row["status"] != "failed")

            try:
                try:
                    for row in runner:
                        report(row)
                except KeyboardInterrupt:  # Ctrl-C (or SIGTERM, see _signals): report what is finished
                    interrupted = True
                    runner.close()  # the cluster stops (its workers leave SIGINT to this process)
                    reported = {r["capture"] for r in rows}
                    for job in plan.jobs:  # finished on a worker, its result not yet received here
                        marker = None if job.capture in reported else outputs.is_done(pathlib.Path(job.folder),
                                                                                      job.capture)
                        if marker is not None and isinstance(marker.get("row"), dict):
                            report({**marker["row"], "status": "modelled"})
            finally:
                bar.close()
                outputs.remove_stale_staging(out)  # a killed worker's staging folder
        order = {str(pathlib.Path(c).expanduser().resolve()): i for i, c in enumerate(args.capture)}
        rows.sort(key=lambda r: order.get(r["capture"], len(order)))
        counts = {s: sum(r["status"] == s for r in rows) for s in cluster.STATUSES}
        summary = {"captures": len(rows), **counts, "out": str(out), "ran_on": where, "scheduler": args.scheduler,
                   "workers": None if args.scheduler else workers, "interrupted": interrupted}  # 0: this process
        single_failed = len(rows) == 1 and counts["failed"] == 1 and not interrupted
        if rows and not single_failed:
            cluster.write_results(out, rows, summary)
    if interrupted:
        _say(f"{INTERRUPTED}; {counts['modelled']} modelled before it"
             + (f" (table in {out / 'results.csv'})" if rows else ""))
        return 130, True  # True: OUT, when this run made it, goes again if it is empty
    _say(f"{counts['modelled']} modelled, {counts['skipped']} skipped (already done), {counts['failed']} failed, "
         f"of {len(rows)} captures" + ("" if single_failed else f"; table in {out / 'results.csv'}"))
    return (1 if counts["failed"] else 0), single_failed


if __name__ == "__main__":
    code = main()
    # Always end the process here, with the run's code, once everything is flushed: the bpy wheel and Blender 4.2+
    # can hang or crash at interpreter exit after some templates (one with a scripted driver never exits), and
    # under `blender --background --python` this is also Blender's exit code.
    with contextlib.suppress(Exception):
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)
