"""Preloaded by the batch's LocalCluster workers (Dask's ``preload``): Ctrl-C is the client's to handle.

A terminal sends Ctrl-C's SIGINT to the whole process group, the LocalCluster's worker processes included; each
then died with a ``KeyboardInterrupt`` traceback of its own ("Process Dask Worker process (from Nanny): ...")
above the batch's one-line answer. A worker ignores SIGINT instead: the client reports what is finished and
closes the cluster, which stops its workers.
"""
from __future__ import annotations

import contextlib
import signal


def dask_setup(worker=None) -> None:
    """Called by Dask in each worker process as it starts (on its main thread, where handlers can be set)."""
    with contextlib.suppress(ValueError):  # not the main thread: nothing to do there
        signal.signal(signal.SIGINT, signal.SIG_IGN)
