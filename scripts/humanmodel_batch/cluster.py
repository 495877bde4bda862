"""The client side of the batch: plan, share the template, run on Dask (or here), report.

* :func:`plan` -- which captures are already done (skipped, from their completion marker), which folder each
  of the others gets (:func:`.outputs.assign_folders`).
* :func:`run_on_dask` -- one task per capture on a Dask cluster: a running one (``--scheduler ADDRESS``) or a
  ``LocalCluster`` of worker processes, one thread each; the prepared template scattered to every worker once.
* :func:`run_here` -- the same tasks one after another in this process (``--workers 0``; the fault-injection
  tests monkeypatch it).
* Both retry a failed capture once (not one the pipeline refused: its capture is refused again), then report it;
  the other captures go on.
* :class:`ProgressBar` and :func:`write_results` (``results.csv``, ``results.json``).
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import logging
import pathlib
import sys
import time
import uuid

from humanmodel_addon.core.errors import HumanModelError

from . import outputs
from .task import Job, WorkerSetupError, _one_line, model_capture, prepare_worker

STATUSES = ("modelled", "skipped", "failed")


@dataclasses.dataclass
class Plan:
    """What a run will do.

    Attributes
    ----------
    jobs : list of Job
        Captures to model.
    skipped : list of dict
        Result rows of captures already done (status "skipped"), from their markers.
    duplicates : list of str
        Captures listed more than once (modelled once).
    """

    jobs: list
    skipped: list
    duplicates: list


def plan(captures, out: pathlib.Path, *, overwrite: bool, formats, params, keep_template_size: bool = False) -> Plan:
    """Resolve and de-duplicate the captures, give each an output folder, skip the finished ones.

    One capture writes into ``out`` itself, several into ``out/<name>`` (distinct, see ``assign_folders``).
    """
    resolved, duplicates = [], []
    for c in captures:
        r = pathlib.Path(c).expanduser().resolve()
        if r in resolved:
            duplicates.append(str(r))
        else:
            resolved.append(r)
    folders = [out] if len(resolved) == 1 else outputs.assign_folders(resolved, out)
    jobs, skipped = [], []
    for cap, folder in zip(resolved, folders):
        marker = None if overwrite else outputs.is_done(folder, str(cap))
        if marker is not None:
            row = dict(marker.get("row") or {})
            row.update(capture=str(cap), folder=str(folder), status="skipped",
                       reason="already modelled (its completion marker is there; --overwrite redoes it)")
            skipped.append(row)
            continue
        jobs.append(Job(capture=str(cap), folder=str(folder), out=str(out), name=folder.name if folder != out
                        else cap.name, formats=tuple(formats), params=params,
                        keep_template_size=keep_template_size))
    return Plan(jobs=jobs, skipped=skipped, duplicates=duplicates)


def failed_row(job: Job, err: BaseException, attempts: int) -> dict:
    """The results row of a capture that failed: its reason in one line."""
    return {"capture": job.capture, "folder": job.folder, "status": "failed", "reason": reason(err),
            "attempts": attempts}


def reason(err: BaseException) -> str:
    """One line for the user: a HumanModelError's message as it is; anything else with its kind."""
    text = _one_line(err)
    if isinstance(err, HumanModelError):
        return text
    name = type(err).__name__
    if name == "KilledWorker":
        return "the worker modelling it died (a crash or out of memory) on every attempt"
    return f"unexpected {name}: {text}"


# --------------------------------------------------------------------------------------------------
# running


def worth_retrying(err: BaseException) -> bool:
    """False for a refusal about the capture itself (a ``HumanModelError``: a corrupt file, a person out of pose),
    which the same capture meets again; True for anything else, a worker that cannot model among them."""
    return isinstance(err, WorkerSetupError) or not isinstance(err, HumanModelError)


def run_here(jobs, shared, *, retries: int = 1):
    """Model ``jobs`` one after another in this process; yields each finished row."""
    for job in jobs:
        for attempt in range(1, retries + 2):
            try:
                row = model_capture(job, shared)
            except Exception as err:  # one capture's failure never stops the others
                row = failed_row(job, err, attempt)
                if not worth_retrying(err):
                    break
                continue
            row["attempts"] = attempt
            break
        yield row


def run_on_dask(jobs, shared, *, scheduler: str | None = None, workers: int = 2, retries: int = 1):
    """Model ``jobs`` on a Dask cluster (:func:`dask_client`), one task per capture; yields each finished row."""
    with dask_client(scheduler=scheduler, workers=workers) as client:
        yield from run_on_client(client, jobs, shared, retries=retries)


@contextlib.contextmanager
def dask_client(*, scheduler: str | None = None, workers: int = 2):
    """A ``distributed.Client`` on a running scheduler, or on a LocalCluster started here (closed at the end).

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); otherwise a ``LocalCluster`` of ``workers``
        processes with one thread each (bpy has one scene per process).
    """
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise HumanModelError("Dask is not installed in this Python (the batch runs its captures on Dask "
                              "distributed): pip install 'dask[distributed]==2026.8.0', or pass --workers 0") from None

    cluster = None
    # For the LocalCluster's scheduler (a remote scheduler has its own config): a task whose worker dies fails at
    # once (no silent rescheduling), so our own retry, once, is the only one; and the active memory manager keeps
    # the template's broadcast copies (it would drop all but one, which a single dead worker then takes along).
    # Dask's nanny also sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which slows NumPy-heavy work (see
    # task.undo_malloc_trim): the LocalCluster keeps Dask's one-thread limits for the numerical libraries only.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.active-memory-manager.start": False,
                          "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1,
                                                                  "OPENBLAS_NUM_THREADS": 1}}):
        if scheduler:
            try:
                client = Client(scheduler, timeout="30s")
            except (OSError, TimeoutError) as err:
                raise HumanModelError(f"cannot reach the Dask scheduler at {scheduler}: {_one_line(err)} "
                                      "(start one with `dask scheduler`, see the README)") from None
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.CRITICAL, env={"PYTHONPATH": _worker_pythonpath()},
                                   preload=["humanmodel_batch.worker_setup"])  # Ctrl-C: the client's
            client = Client(cluster)
        try:
            if not client.scheduler_info().get("workers"):
                client.wait_for_workers(1, timeout=120)
            client.run(warm_up)  # the core imported on every worker before the template is shared
            yield client
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def warm_up() -> None:
    """Import the pipeline in a worker before its first capture.

    Not ``bpy``: ``client.run`` calls this on the worker's event-loop thread, and bpy, initialised on one thread
    and then used from the task thread, crashes the worker; the first task imports it on its own thread.
    """
    from humanmodel_addon.core import pipeline, texture, truth_measures  # noqa: F401


def share_template(client, shared, params=None) -> list:
    """Send the prepared template to every worker and prepare each worker for its first capture.

    The template is scattered to every worker once (``broadcast``); then one task pinned to each worker runs
    :func:`.task.prepare_worker` on the thread its captures will run on (``bpy`` imported there, the UV layout
    read into memory), so a worker's first capture costs what every later one does, as in the client's own
    process, which :func:`.task.prepare_shared` has prepared the same way. A worker that joins later, or one
    whose preparation failed, does the same on its first capture.

    Returns
    -------
    list of Future
        The template's shares, the newest last (:func:`run_on_client` adds one when the data was lost).
    """
    from dask.distributed import wait

    shares = [client.scatter(shared, broadcast=True, hash=False)]  # every copy kept: in-flight tasks use it
    token = uuid.uuid4().hex[:8]
    ready = [client.submit(prepare_worker, shares[-1], params, key=f"prepare-{token}-{k}", workers=[address],
                           allow_other_workers=False, pure=False)
             for k, address in enumerate(client.scheduler_info().get("workers", {}))]
    if ready:
        with contextlib.suppress(TimeoutError):  # a slow worker prepares on its first capture instead
            wait(ready, timeout=300)
    return shares


def run_on_client(client, jobs, shared, *, retries: int = 1, shares: list | None = None):
    """Submit one task per capture to ``client`` and yield each finished row as it finishes.

    The prepared template goes to every worker first (:func:`share_template`, unless ``shares`` says it is
    there already); a task that raised is submitted again up to ``retries`` times, one whose worker died once
    more, then reported; a refusal about the capture itself (``HumanModelError``: a corrupt file, a person out of
    pose) is reported at once, since the same capture is refused again.
    """
    from dask.distributed import as_completed

    from distributed.client import FutureCancelledError

    token = uuid.uuid4().hex[:8]
    if shares is None:
        shares = share_template(client, shared, jobs[0].params if jobs else None)
    attempts, pending = {}, {}
    reshares = 0

    def submit(i: int, *, again: bool = True):
        attempts[i] = attempts.get(i, 0) + (1 if again else 0)
        fut = client.submit(model_capture, jobs[i], shares[-1], key=f"capture-{token}-{i}-{attempts[i]}-{reshares}",
                            pure=False)
        pending[fut] = i
        return fut

    done = as_completed([submit(i) for i in range(len(jobs))])
    for fut in done:
        i = pending.pop(fut)
        try:
            row = fut.result()
        except FutureCancelledError as err:
            # The template's data went with the workers that held it (a remote scheduler's memory manager may
            # keep one copy only): share it again and resubmit; this is not the capture's failure.
            if reshares < 3 * max(1, len(jobs)):
                if shares[-1].status != "finished" or "forgotten" in str(err) or "lost" in str(err):
                    reshares += 1
                    shares.append(client.scatter(shared, broadcast=True, hash=False))
                done.add(submit(i, again=False))
                continue
            row = failed_row(jobs[i], err, attempts[i])
        except Exception as err:
            # A worker's death is not the capture's own failure, once: a worker killed mid-run takes the capture
            # it ran and the one queued behind it, and a worker the nanny restarted can go down with its first
            # capture on a machine short of memory; a capture whose workers keep dying is reported.
            died = type(err).__name__ == "KilledWorker"
            if worth_retrying(err) and attempts[i] <= retries + (1 if died else 0):
                done.add(submit(i))
                continue
            row = failed_row(jobs[i], err, attempts[i])
        else:
            row["attempts"] = attempts[i]
        yield row


def _worker_pythonpath() -> str:
    """The repository and ``scripts/`` for LocalCluster workers, so they import this package and the add-on."""
    import os

    here = pathlib.Path(__file__).resolve().parent
    parts = [str(here.parents[1]), str(here.parent)]
    if os.environ.get("PYTHONPATH"):
        parts.append(os.environ["PYTHONPATH"])
    return os.pathsep.join(parts)


# --------------------------------------------------------------------------------------------------
# progress and results


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "--"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressBar:
    """The terminal progress bar: captures done / failed / remaining, rate, time left.

    On a terminal it redraws one line (messages scroll above it); elsewhere (a log file, CI) it prints the bar
    as a line after every finished capture.
    """

    def __init__(self, total: int, *, stream=None, width: int = 24, clock=time.monotonic):
        self.total, self.width, self.clock = int(total), width, clock
        self.stream = stream if stream is not None else sys.stdout
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = self.failed = 0
        self.t0 = clock()

    def render(self) -> str:
        finished = self.done + self.failed
        remaining = self.total - finished
        filled = int(self.width * finished / self.total) if self.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        line = (f"[batch] [{bar}] {finished}/{self.total}: {self.done} done, {self.failed} failed, "
                f"{remaining} remaining")
        if not self.done:
            return line  # a rate needs a modelled capture (a failure takes no time to speak of)
        rate = self.done / max(self.clock() - self.t0, 1e-9)
        return line + f"; {rate * 60:.1f} captures/min" + (f", {_duration(remaining / rate)} left" if remaining else "")

    def message(self, text: str) -> None:
        """A line above the bar."""
        if self.tty:
            self.stream.write("\r\033[K" + text + "\n" + self.render())
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def finished(self, ok: bool) -> None:
        if ok:
            self.done += 1
        else:
            self.failed += 1
        if self.tty:
            self.stream.write("\r\033[K" + self.render())
        else:
            self.stream.write(self.render() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


#: Fixed leading columns of results.csv; timings (``t_<stage>_s``) and measurements (``m_<name>``) follow.
CSV_COLUMNS = ("capture", "folder", "status", "reason", "height_m", "silhouette_diff_px", "model_diff_px",
               "joint_error_mean_m", "attempts", "worker", "warnings")


def write_results(out: pathlib.Path, rows: list, summary: dict) -> None:
    """``results.json`` (``summary`` and every row) and ``results.csv`` (one line per capture) in ``out``."""
    stages = list(dict.fromkeys(k for r in rows for k in (r.get("timings_s") or {})))
    measures = list(dict.fromkeys(k for r in rows for k in (r.get("measurements") or {})))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*CSV_COLUMNS, *(f"t_{s}_s" for s in stages), *(f"m_{m}" for m in measures)])
    for r in rows:
        cells = []
        for c in CSV_COLUMNS:
            v = r.get(c)
            cells.append("; ".join(v) if isinstance(v, list) else ("" if v is None else v))
        cells += ["" if (r.get("timings_s") or {}).get(s) is None else r["timings_s"][s] for s in stages]
        cells += ["" if (r.get("measurements") or {}).get(m) is None else r["measurements"][m] for m in measures]
        w.writerow(cells)
    outputs.replace_file(out / "results.csv", buf.getvalue().encode())
    outputs.replace_file(out / "results.json",
                         (json.dumps({"summary": summary, "captures": rows}, indent=2, default=float) + "\n").encode())
