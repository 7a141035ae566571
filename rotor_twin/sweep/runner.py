"""Run independent tasks in parallel: local processes, or a Dask distributed cluster.

Local: one spawned process per core (``concurrent.futures.ProcessPoolExecutor`` with the
``spawn`` start method; the numba kernels come from the on-disk cache, so a worker starts in
about a second). Distributed: ``dask.distributed.Client(address)`` and ``client.map``; the
workers need rotor_twin installed. Results come back in task order whatever the completion
order, so the local and the distributed run of a sweep write identical tables.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from typing import Any
from collections.abc import Callable, Sequence

from rotor_twin.errors import InputError


def local_cores() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _bar(total, desc, progress):
    from tqdm import tqdm

    # progress=None: show on a terminal only
    return tqdm(
        total=total,
        desc=desc,
        unit="run",
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
        disable=(None if progress is None else not progress),
        smoothing=0.1,
    )


def _orphan_watchdog(parent_pid: int) -> None:
    """In a worker: exit as soon as the parent process is gone (killed sweeps leave no orphans)."""
    import threading
    import time

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="orphan-watchdog", daemon=True).start()


def _worker_init(parent_pid: int, user_init: Callable | None) -> None:
    _orphan_watchdog(parent_pid)
    if user_init is not None:
        user_init()


def _executor(jobs: int, initializer: Callable | None):
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        max_workers=jobs,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(), initializer),
    )


def local_pool(jobs: int | None = None, initializer: Callable | None = None):
    """A spawn-based ProcessPoolExecutor with ``jobs`` workers (default: one per core), to pass
    to several :func:`run_tasks` calls as ``executor`` (the workers then start only once)."""
    jobs = local_cores() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"--jobs = {jobs}: allowed: an integer >= 1")
    return _executor(jobs, initializer)


def run_tasks(
    fn: Callable[[dict], Any],
    tasks: Sequence[dict],
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    desc: str = "sweep",
    initializer: Callable | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    connect_timeout_s: float = 20.0,
    executor=None,
) -> list:
    """``[fn(t) for t in tasks]``, computed in parallel.

    Parameters
    ----------
    fn : picklable module-level function of one task
    jobs : local worker processes (default: all usable cores; 1 = in this process, serially)
    scheduler : Dask scheduler address (``tcp://host:port``); overrides ``jobs``
    progress : tqdm bar on stderr (None: only on a terminal)
    initializer : run once in every local worker process before its first task
    on_result : called as ``on_result(i, result)`` when task ``i`` finishes (any order)
    connect_timeout_s : how long to wait for the Dask scheduler
    executor : an existing ``concurrent.futures`` executor (e.g. :func:`local_pool`) to use
        instead of starting one; it is left running
    """
    tasks = list(tasks)
    if not tasks:
        return []
    if scheduler:
        return _run_dask(fn, tasks, scheduler, progress, desc, on_result, connect_timeout_s)
    jobs = local_cores() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"--jobs = {jobs}: allowed: an integer >= 1")
    results: list = [None] * len(tasks)
    bar = _bar(len(tasks), desc, progress)
    try:
        if executor is None and (jobs == 1 or len(tasks) == 1):
            if initializer is not None:
                initializer()
            for i, t in enumerate(tasks):
                results[i] = fn(t)
                if on_result:
                    on_result(i, results[i])
                bar.update(1)
            return results
        from concurrent.futures import as_completed

        own = executor is None
        ex = executor if not own else _executor(min(jobs, len(tasks)), initializer)
        futs: dict = {}
        try:
            futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
            for fut in as_completed(futs):
                i = futs[fut]
                results[i] = fut.result()
                if on_result:
                    on_result(i, results[i])
                bar.update(1)
        except BaseException:
            if own:
                ex.shutdown(wait=False, cancel_futures=True)
            else:
                for f in futs:
                    f.cancel()
            raise
        if own:
            ex.shutdown(wait=True)
        return results
    finally:
        bar.close()


def connect(scheduler: str, timeout_s: float = 20.0):
    """A ``dask.distributed.Client`` connected to ``scheduler``; failure -> one-line InputError."""
    try:
        from dask.distributed import Client
    except ImportError as err:  # pragma: no cover - dask is a dependency
        raise InputError(
            f"--scheduler {scheduler!r}: dask.distributed is not installed ({err})"
        ) from None
    try:
        return Client(scheduler, timeout=f"{timeout_s:g}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(
            f"--scheduler {scheduler!r}: cannot connect ({err.__class__.__name__}: {err})"
        ) from None


def _run_dask(fn, tasks, scheduler, progress, desc, on_result, connect_timeout_s=20.0):
    from dask.distributed import as_completed

    client = connect(scheduler, connect_timeout_s)
    bar = _bar(len(tasks), desc, progress)
    try:
        futs = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        results: list = [None] * len(tasks)
        for fut in as_completed(futs, loop=client.loop):
            i = index[fut.key]
            results[i] = fut.result()
            if on_result:
                on_result(i, results[i])
            bar.update(1)
        return results
    finally:
        bar.close()
        client.close()
