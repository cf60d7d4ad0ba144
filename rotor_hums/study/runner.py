"""Running a study on Dask: the unfinished tasks of a :class:`~.spec.StudySpec`, grouped
by rotor (:attr:`~.spec.Task.physics_key`: the tasks of one rotor share one solve), mapped
over a ``dask.distributed`` client; records written to the :class:`~.store.ResultStore`
in batches as they complete.

By default a ``LocalCluster`` of :func:`rotor_hums.maps.executor.usable_cpus` worker
processes with one thread and one BLAS thread each (the physics is single-threaded numpy;
more threads per worker only contend for the GIL); ``scheduler='tcp://host:8786'`` (or
``$SH60_DASK_SCHEDULER``) sends the same tasks to an existing cluster, whose workers need
this package installed (nothing else: the feature map is sent to them). ``scheduler=
'serial'`` runs them in this process (the reference a cluster run is compared with).

The feature map comes from the cache (none for a study of usage tasks only: they run no
HUMS core); a missing map is built on the same cluster first
(the map build as a study: one Dask task per solve, :func:`obtain_feature_map`). The
atlas over the flight envelope is used when a task flies off the default condition or a
profile that leaves it (or when asked).
"""
from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable

from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA

from .spec import StudySpec, Task, expand
from .store import ResultStore
from .task import run_group

#: environment variable naming an existing Dask scheduler (``tcp://host:8786``)
SCHEDULER_ENV = "SH60_DASK_SCHEDULER"
#: most tasks in one Dask task (a rotor with more seeds is split: load balance)
GROUP_MAX = 16
#: longest time finished records wait in memory before they are written (s): a study of
#: long tasks (healthy flights) is written as it goes, not only every ``batch`` records
FLUSH_S = 30.0


def _init_worker() -> None:
    from ..maps.executor import init_worker
    init_worker()


def needs_map(tasks) -> bool:
    """Whether any task runs the HUMS core (a usage task, ``mission`` set, does not)."""
    return any(not t.mission for t in tasks)


def needs_atlas(tasks) -> bool:
    """Whether any task flies off the default condition (or a profile leaving it)."""
    return any(abs(t.advance_ratio - DEFAULT_ADVANCE_RATIO) > 1e-9
               or abs(t.ct_sigma - DEFAULT_CT_SIGMA) > 1e-9
               or (t.flight_revs > 0 and t.flight_profile != "steady") for t in tasks)


def group_tasks(tasks, group_max: int = GROUP_MAX) -> list[list[Task]]:
    """``tasks`` grouped by rotor, in first-appearance order, at most ``group_max`` each."""
    by: dict = {}
    for t in tasks:
        by.setdefault(t.physics_key, []).append(t)
    out = []
    for g in by.values():
        out += [g[i:i + group_max] for i in range(0, len(g), group_max)]
    return out


def obtain_feature_map(atlas: bool, executor=None, progress=None, cache_dir=None):
    """The cached map (``atlas``: the atlas over the flight grid), its missing parts
    built with ``executor`` (a Dask client: one task per solve; None: the default pool)
    and cached. ``progress(done, total)`` per flight condition of the atlas."""
    if not atlas:
        from ..maps.cache import load_or_build
        return load_or_build(executor=executor, cache_dir=cache_dir)
    from ..maps.atlas_build import grid_conditions, load_or_build_atlas
    n = len(grid_conditions())
    seen = [0]

    def on_map(c, fm, note):
        seen[0] += 1
        if progress:
            progress(seen[0], n)
    return load_or_build_atlas(executor=executor, cache_dir=cache_dir, progress=on_map)


def run_study(spec: StudySpec, directory, scheduler: str | None = None,
              n_workers: int | None = None, batch: int = 64, atlas: bool | None = None,
              progress: Callable[[int, int], None] | None = None,
              map_progress: Callable[[int, int], None] | None = None,
              client=None) -> ResultStore:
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
        Records per Parquet part; a part is also written when records have waited
        :data:`FLUSH_S` (a killed run loses at most the records not yet written and the
        groups in flight).
    atlas : bool, optional
        Isolate with the feature atlas over the envelope (default: when
        :func:`needs_atlas`), else the default-condition map.
    progress : callable, optional
        ``progress(done, total)`` tasks, after each group of tasks (and once at the
        start).
    map_progress : callable, optional
        ``progress(done, total)`` while the map is obtained (flight conditions).
    client : distributed.Client, optional
        Run on this client (left open; ``scheduler`` and ``n_workers`` are then unused).
    """
    store = ResultStore(directory, spec)
    tasks = expand(spec)
    done = store.done_ids()
    todo = [t for t in tasks if t.id not in done]
    total, finished = len(tasks), len(tasks) - len(todo)
    if progress:
        progress(finished, total)
    if not todo:
        return store
    use_atlas = needs_atlas(tasks) if atlas is None else bool(atlas)
    if client is None:
        scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    pending: list = []

    last_write = [time.monotonic()]

    def flush(force=False):
        nonlocal finished
        due = time.monotonic() - last_write[0] >= FLUSH_S
        if pending and (force or due or len(pending) >= batch):
            store.write(pending)
            finished += len(pending)
            pending.clear()
            last_write[0] = time.monotonic()
        if progress:                        # after every group: done, if not yet written
            progress(finished + len(pending), total)

    groups = group_tasks(todo)
    with_map = needs_map(todo)
    if scheduler == "serial" and client is None:
        _init_worker()
        fm = obtain_feature_map(use_atlas, progress=map_progress) if with_map else None
        for g in groups:
            pending.extend(run_group(g, fm))
            flush()
        flush(True)
        return store
    with open_client(scheduler, n_workers, client) as c:
        fm_future = None
        if with_map:
            fm = obtain_feature_map(use_atlas, executor=c, progress=map_progress)
            fm_future = c.scatter(fm, broadcast=True)
        # the groups with the most tasks first: they are the longest
        order = sorted(range(len(groups)), key=lambda i: -len(groups[i]))
        futures = [c.submit(run_group, groups[i], fm_future, pure=False) for i in order]
        for fut in _as_completed(futures):
            pending.extend(fut.result())
            flush()
        flush(True)
    return store


def _as_completed(futures):
    from distributed import as_completed
    return as_completed(futures)


@contextlib.contextmanager
def open_client(scheduler: str | None = None, n_workers: int | None = None, client=None):
    """A ``distributed.Client`` for a study: ``client`` itself when given (left open),
    else one on ``scheduler`` (an address; None: ``$SH60_DASK_SCHEDULER``, else a new
    ``LocalCluster`` of ``n_workers`` single-threaded processes, default the usable
    CPUs), closed on exit, with every worker's BLAS limited to one thread; ``'serial'``
    yields None (run in this process)."""
    if client is not None:
        yield client
        return
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if scheduler == "serial":
        yield None
        return
    from distributed import Client, LocalCluster

    from ..maps.executor import usable_cpus
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_workers or usable_cpus(), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        c = Client(cluster)
    else:
        c = Client(scheduler)
    try:
        c.run(_init_worker)
        yield c
    finally:
        c.close()
        if cluster is not None:
            cluster.close()
