"""Batch at scale: captures per minute serial vs a LocalCluster of 2 workers, and the cluster's overhead.

The same 10 captures (the benchmark population, written as capture folders) are modelled twice with the batch's
own code (``scripts/humanmodel_batch``), into fresh output folders, the shipped template prepared once
beforehand (not timed) and shared:

* ``serial``: one after another in this process (``batch_model.py --workers 0``);
* ``cluster``: a Dask LocalCluster of 2 worker processes, one thread each (``--workers 2``). Its start-up
  (processes, imports, the template scattered, and each worker prepared as ``prepare_shared`` prepares the
  serial process: ``bpy`` imported, the UV layout in memory, ``cluster.share_template``) is timed apart as
  ``startup_s`` and left out of the rate (``speedup_with_startup`` keeps it in). Without that preparation each
  worker's first capture paid it, where the serial process's first capture found it done;
* ``one_worker``: the same with 1 worker, for ``speedup_vs_one_worker``: workers run with Dask's thread limits
  (``OMP_NUM_THREADS=1`` ...), the serial run with the libraries' own thread pools, and on a machine shared with
  other busy processes the CPU is shared out per thread, so the serial run can get more of it than one worker.

``speedup`` is cluster captures/min over serial captures/min (goal >= 1.7 on 2 cores). ``overhead_s`` is the
cluster's cost per capture beyond the work itself, from Dask's task stream: on each worker the idle gap before each
task (since the previous task ended, or since submission for the first) plus the task's time in Dask beyond what
the capture took inside it, summed and divided by the captures (goal <= 0.3 s). The tail (one worker idle while
the other finishes the last capture) is not overhead and is left out.

Both runs write the full outputs (``.blend``, texture, stage images, metrics, report) at the batch's default
texture size. The machine may be shared: the load average before and after each run is recorded with the
figures, and a loaded machine lowers the speed-up.
"""
from __future__ import annotations

import os
import pathlib
import shutil
import time

from benchmarks.common import Section, md_table
from benchmarks.population import participants

SPEEDUP_GOAL = 1.7
OVERHEAD_GOAL_S = 0.3
WORKERS = 2
TEXTURE_SIZE = 2048


def _load() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


def _jobs(ctx, tag: str, params):
    from humanmodel_addon.core.simulator import write_participant
    from humanmodel_batch import cluster

    root = ctx.out_dir / "scale"
    caps = root / "captures"
    if not caps.is_dir():
        caps.mkdir(parents=True)
        for i, (capture, truth) in enumerate(participants(ctx)):
            write_participant(caps / f"participant_{i:02d}", capture, truth)
    out = root / tag
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    folders = sorted(p for p in caps.iterdir() if p.is_dir())
    return cluster.plan(folders, out, overwrite=True, formats=["blend"], params=params).jobs


def _overhead(stream: list, rows: dict, submitted: float) -> float:
    """Per-capture seconds the cluster added (see the module docs), from ``client.get_task_stream`` records."""
    per_worker, extra = {}, 0.0
    for rec in stream:
        compute = [s for s in rec.get("startstops", ()) if s.get("action") == "compute"]
        if not compute or not str(rec.get("key", "")).startswith("capture-"):
            continue
        start = min(s["start"] for s in compute)
        stop = max(s["stop"] for s in compute)
        span = min(s["start"] for s in rec["startstops"])
        per_worker.setdefault(rec["worker"], []).append((span, stop))
        inside = rows.get(rec["key"])
        if inside is not None:
            extra += max(0.0, (stop - start) - inside)
        extra += sum(s["stop"] - s["start"] for s in rec["startstops"] if s.get("action") != "compute")
    gaps = 0.0
    for spans in per_worker.values():
        spans.sort()
        prev = submitted
        for start, stop in spans:
            gaps += max(0.0, start - prev)
            prev = stop
    n = sum(len(v) for v in per_worker.values())
    return (gaps + extra) / max(n, 1)


def _mean_inside(rows: list) -> float:
    """Mean seconds a modelled capture took inside its task (``timings_s["total"]``)."""
    inside = [r["timings_s"]["total"] for r in rows if r["status"] == "modelled"]
    return sum(inside) / max(len(inside), 1)


def run(ctx) -> Section:
    import bpy  # noqa: F401  (the batch writes .blend files: the bpy wheel must be there)
    from dask.distributed import get_task_stream

    from humanmodel_addon.core.pipeline import PipelineParams
    from humanmodel_batch import cluster
    from humanmodel_batch.task import prepare_shared

    params = PipelineParams(texture_size=TEXTURE_SIZE)
    cache = pathlib.Path(os.environ.get("HUMANMODEL_CACHE_DIR", str(ctx.repo_root / ".cache" / "encodings")))
    shared = prepare_shared(None, cache, params)

    jobs = _jobs(ctx, "serial", params)
    load0 = _load()
    t0 = time.perf_counter()
    serial_rows = list(cluster.run_here(jobs, shared))
    serial_s = time.perf_counter() - t0
    load_serial = (load0, _load())

    def on_cluster(tag: str, workers: int):
        jobs = _jobs(ctx, tag, params)
        load0 = _load()
        t0 = time.perf_counter()
        with cluster.dask_client(workers=workers) as client:
            # the workers made ready as prepare_shared made this process (template shared, bpy, UV layout)
            shares = cluster.share_template(client, shared, params)
            startup_s = time.perf_counter() - t0
            with get_task_stream(client) as ts:
                t1 = time.perf_counter()
                submitted = time.time()
                rows = list(cluster.run_on_client(client, jobs, shared, shares=shares))
                seconds = time.perf_counter() - t1
            stream = ts.data
        return jobs, rows, seconds, startup_s, stream, submitted, (load0, _load())

    # the same per-process conditions as the 2 workers (a worker process, one thread, Dask's thread limits)
    _, one_rows, one_s, _, _, _, load_one = on_cluster("one_worker", 1)
    jobs, cluster_rows, cluster_s, startup_s, stream, submitted, load_cluster = on_cluster("cluster", WORKERS)

    failed = [r for r in serial_rows + one_rows + cluster_rows if r["status"] != "modelled"]
    n = len(jobs)
    serial_rate, cluster_rate = 60.0 * n / serial_s, 60.0 * n / cluster_s
    inside = {}
    for rec in stream:
        key = str(rec.get("key", ""))
        i = int(key.split("-")[2]) if key.startswith("capture-") else None
        if i is not None:
            row = next((r for r in cluster_rows if r["capture"] == jobs[i].capture), None)
            if row is not None and row["status"] == "modelled":
                inside[key] = row["timings_s"]["total"]
    overhead_s = _overhead(stream, inside, submitted)
    speedup = cluster_rate / serial_rate
    rows = {
        "captures": n, "workers": WORKERS, "texture_size": TEXTURE_SIZE, "cores": os.cpu_count(),
        "serial_s": serial_s, "cluster_s": cluster_s, "startup_s": startup_s,
        "serial_captures_per_min": serial_rate, "cluster_captures_per_min": cluster_rate,
        "speedup": speedup, "speedup_goal": SPEEDUP_GOAL, "speedup_met": bool(speedup >= SPEEDUP_GOAL),
        "speedup_with_startup": serial_s / (cluster_s + startup_s),
        "one_worker_s": one_s, "one_worker_captures_per_min": 60.0 * n / one_s,
        "speedup_vs_one_worker": one_s / cluster_s,
        "overhead_s": overhead_s, "overhead_goal_s": OVERHEAD_GOAL_S,
        "overhead_met": bool(overhead_s <= OVERHEAD_GOAL_S),
        "mean_capture_s_serial": _mean_inside(serial_rows), "mean_capture_s_in_cluster": _mean_inside(cluster_rows),
        "modelled": sum(r["status"] == "modelled" for r in serial_rows),
        "load_average_serial": list(load_serial), "load_average_cluster": list(load_cluster),
        "failures": list(dict.fromkeys(f"{pathlib.Path(r['capture']).name}: {r['reason']}" for r in failed)),
    }
    md = md_table(["run", "seconds", "captures/min", "mean s per capture (inside)", "1-min load before, after"],
                  [["serial (this process)", serial_s, serial_rate, rows["mean_capture_s_serial"],
                    f"{load_serial[0]:.1f}, {load_serial[1]:.1f}"],
                   ["LocalCluster, 1 worker", one_s, 60.0 * n / one_s,
                    _mean_inside(one_rows),
                    f"{load_one[0]:.1f}, {load_one[1]:.1f}"],
                   [f"LocalCluster, {WORKERS} workers", cluster_s, cluster_rate, rows["mean_capture_s_in_cluster"],
                    f"{load_cluster[0]:.1f}, {load_cluster[1]:.1f}"]])
    md += (f"\nspeedup {speedup:.2f} (goal >= {SPEEDUP_GOAL}, {'met' if rows['speedup_met'] else 'not met'}); "
           f"{serial_s / (cluster_s + startup_s):.2f} with the cluster's {startup_s:.1f} s start-up; "
           f"{one_s / cluster_s:.2f} against a 1-worker cluster (the same per-process threads); "
           f"cluster overhead {overhead_s:.3f} s per capture (goal <= {OVERHEAD_GOAL_S} s, "
           f"{'met' if rows['overhead_met'] else 'not met'}). {os.cpu_count()} cores; the load averages show how "
           "busy the machine was.\n")
    if failed:
        md += "\nfailures: " + "; ".join(rows["failures"]) + "\n"
    return Section(name="scale", rows=rows, markdown=md)
