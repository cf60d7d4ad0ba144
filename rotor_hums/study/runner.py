"""Running a study on Dask: the unfinished tasks of a :class:`~.spec.StudySpec` mapped over
a ``dask.distributed`` client, records written to the :class:`~.store.ResultStore` in
batches as they complete.

By default a ``LocalCluster`` of :func:`rotor_hums.feature_map_build.usable_cpus` worker
processes with one thread and one BLAS thread each (the physics is single-threaded numpy;
more threads per worker only contend for the GIL); ``scheduler='tcp://host:8786'`` (or
``$SH60_DASK_SCHEDULER``) sends the same tasks to an existing cluster, whose workers need
this package installed. ``scheduler='serial'`` runs them in this process (the reference
the tests compare a cluster run with).
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable

from .spec import StudySpec, expand
from .store import ResultStore
from .task import run_task

#: environment variable naming an existing Dask scheduler (``tcp://host:8786``)
SCHEDULER_ENV = "SH60_DASK_SCHEDULER"


def _init_worker() -> None:
    from ..feature_map_build import init_worker
    init_worker()


def run_study(spec: StudySpec, directory, scheduler: str | None = None,
              n_workers: int | None = None, batch: int = 16, atlas: bool = False,
              progress: Callable[[int, int], None] | None = None) -> ResultStore:
    """Run every task of ``spec`` not yet in the store at ``directory``; returns the store.

    Parameters
    ----------
    spec : StudySpec
    directory : path-like
        The store (created; a store of another study there is refused).
    scheduler : str, optional
        ``None`` ($SH60_DASK_SCHEDULER, else a LocalCluster), an address, or 'serial'.
    n_workers : int, optional
        Workers of the LocalCluster (default: the usable CPUs).
    batch : int
        Records per Parquet part (a killed run loses at most one batch per worker).
    atlas : bool
        Isolate with the feature atlas over the envelope (else the default-condition map).
    progress : callable, optional
        ``progress(done, total)`` after each part written.
    """
    store = ResultStore(directory, spec)
    tasks = expand(spec)
    done = store.done_ids()
    todo = [t for t in tasks if t.id not in done]
    total, finished = len(tasks), len(tasks) - len(todo)
    if not todo:
        return store
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    pending: list = []

    def flush():
        nonlocal finished
        if pending:
            store.write(pending)
            finished += len(pending)
            pending.clear()
            if progress:
                progress(finished, total)

    if scheduler == "serial":
        _init_worker()
        for t in todo:
            pending.append(run_task(t, atlas))
            if len(pending) >= batch:
                flush()
        flush()
        return store
    from distributed import Client, LocalCluster, as_completed

    from ..feature_map_build import usable_cpus
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_workers or usable_cpus(), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        client.run(_init_worker)
        futures = client.map(run_task, todo, atlas=atlas, pure=False)
        for fut in as_completed(futures):
            pending.append(fut.result())
            if len(pending) >= batch:
                flush()
        flush()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return store


def timed_run(spec: StudySpec, directory, **kwargs) -> tuple:
    """``(store, wall seconds)`` of :func:`run_study` (the scaling benchmark)."""
    t0 = time.monotonic()
    store = run_study(spec, directory, **kwargs)
    return store, time.monotonic() - t0
