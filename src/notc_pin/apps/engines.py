"""Execution engines for independent, seeded runs: in-process, a local process pool, Dask.

All engines have one interface: ``with engine: for result in engine.map_unordered(fn, tasks)``.
Results arrive in completion order; callers that need a stable order sort them (the sweep table is
sorted by run id), so the output does not depend on the engine. ``fn`` must be a module-level
function (it is pickled to the workers) and must not raise: the sweep's worker catches every error
and returns it as a failed row.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed

from notc_pin.errors import ConfigError

#: runs per batch unless told (sweep --engine batch, run_batch): most of the gain of batching at
#: B = 256 with a quarter of its memory (docs/batch.md)
BATCH_SIZE = 64


def cpu_count() -> int:
    """Cores this process may use (affinity-aware)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Engine:
    """Runs ``fn(task)`` for every task; use as a context manager."""

    name = "engine"
    workers = 1

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release workers (idempotent)."""

    def map_unordered(self, fn: Callable, tasks: Iterable) -> Iterator:
        raise NotImplementedError

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"


class InProcess(Engine):
    """One run after the other in this process (debugging, one run, or one core)."""

    name = "in-process"

    def map_unordered(self, fn, tasks):
        for task in tasks:
            yield fn(task)


class LocalPool(Engine):
    """A pool of local processes, all cores by default (``forkserver`` start on Linux, else
    ``spawn``: workers import the package fresh and share no state with the parent)."""

    name = "process pool"

    def __init__(self, workers: int | None = None, preload: tuple[str, ...] = ()) -> None:
        self.workers = cpu_count() if workers is None else int(workers)
        if self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {workers}")
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if preload and ctx.get_start_method() == "forkserver":
            # import once in the fork server: workers start with the modules (Pinocchio) loaded
            ctx.set_forkserver_preload(list(preload))
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)

    def map_unordered(self, fn, tasks):
        futures = [self._pool.submit(fn, t) for t in tasks]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine(Engine):
    """``dask.distributed``: a running scheduler at ``address`` (a cluster), or a LocalCluster of
    ``local_workers`` single-threaded worker processes. Needs the ``dask`` extra."""

    name = "dask"

    def __init__(self, address: str | None = None, local_workers: int | None = None) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError(
                "Dask is not installed: pip install 'notc-pin[dask]' (dask[distributed])"
            ) from None
        if (address is None) == (local_workers is None):
            raise ConfigError("give either a scheduler address or a local worker count")
        self._cluster = None
        if address is None:
            if local_workers < 1:
                raise ConfigError(f"--dask-local needs N >= 1, got {local_workers}")
            self._cluster = LocalCluster(
                n_workers=local_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            self._client = Client(self._cluster)
            self.address = self._cluster.scheduler_address
        else:
            self._client = Client(address)
            self.address = address
        self.workers = max(1, sum(self._client.nthreads().values()))

    def map_unordered(self, fn, tasks):
        from dask.distributed import as_completed as dask_as_completed

        tasks = list(tasks)
        if not tasks:
            return
        futures = self._client.map(fn, tasks, pure=False)
        try:
            for fut in dask_as_completed(futures):
                yield fut.result()
        finally:
            self._client.cancel(futures)

    def describe(self) -> str:
        return f"dask at {self.address} ({self.workers} worker threads)"

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_engine(
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    preload: tuple[str, ...] = (),
) -> Engine:
    """The engine the options ask for: Dask if a scheduler or local cluster size is given, else
    in-process for ``workers == 1``, else a local pool (all cores by default)."""
    if scheduler is not None or dask_local is not None:
        if scheduler is not None and dask_local is not None:
            raise ConfigError("give --scheduler or --dask-local, not both")
        return DaskEngine(scheduler, dask_local)
    if workers == 1:
        return InProcess()
    return LocalPool(workers, preload=preload)
