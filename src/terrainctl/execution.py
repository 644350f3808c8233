"""Where per-recording tasks run: in this process, a local process pool, or a Dask cluster.

The only module that knows about executors. ``open_executor(jobs, scheduler)`` gives:

* ``scheduler`` None and ``jobs`` 1 → :class:`Inline` (each task runs in this process when
  its result is asked for: exactly the serial behaviour);
* ``scheduler`` None and ``jobs`` N > 1 → :class:`LocalPool` (joblib's loky process pool;
  a worker killed mid-task breaks the pool, which is restarted and the task resubmitted);
* ``scheduler`` ``local:N`` → a ``dask.distributed.LocalCluster`` of N worker processes;
* ``scheduler`` ``tcp://HOST:PORT`` (or ``$TERRAINCTL_SCHEDULER``) → a ``Client`` of that
  scheduler. Dask reschedules the task of a lost worker on another one.

:func:`joblib_on` routes joblib's calls (``train``'s folds) to a Dask executor.
Callers commit outputs themselves, in a fixed order (:func:`ordered`), so the bytes out
do not depend on the executor or on the number of workers. Dask is imported only here
and only when a scheduler is named, so ``--help`` stays instant.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Protocol

from terrainctl.errors import ConfigError, TerrainctlError

SCHEDULER_ENV = "TERRAINCTL_SCHEDULER"
# a task whose worker died this many times is reported instead of retried again
MAX_WORKER_DEATHS = 3


class WorkerLostError(TerrainctlError):
    """A task's worker process died (killed, out of memory) on every try."""

    exit_code = 70


class Handle(Protocol):
    """A submitted task: ``result()`` returns its value or raises its exception."""

    def result(self) -> Any: ...

    def cancel(self) -> bool: ...

    def abandon(self) -> Any:
        """Cancel the task, or wait for it if it already runs (never retried): its value,
        or None when it was cancelled or failed. What a caller that stops early cleans."""
        ...


class Executor(Protocol):
    """Runs functions of picklable arguments somewhere; see the module docstring."""

    workers: int
    window: int  # tasks a caller keeps in flight: enough to hide the round trip of one
    dashboard: str | None  # the Dask dashboard's URL, None without a cluster
    description: str

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle: ...

    def share(self, value: Any) -> Any:
        """``value`` as an argument many tasks take (sent to each Dask worker once)."""
        ...


class _Deferred:
    """A task of :class:`Inline`: run when its result is first asked for."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self._call: tuple[Callable[..., Any], tuple[Any, ...]] | None = (fn, args)

    def result(self) -> Any:
        if self._call is None:
            from concurrent.futures import CancelledError

            raise CancelledError
        fn, args = self._call
        self._call = None
        return fn(*args)

    def cancel(self) -> bool:
        self._call = None
        return True

    def abandon(self) -> Any:
        self._call = None


class Inline:
    """Every task in this process, one at a time, in the order results are asked for."""

    workers: int = 1
    window: int = 1
    dashboard: str | None = None
    description: str = "this process"

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        return _Deferred(fn, args)

    def share(self, value: Any) -> Any:
        return value


class _PoolTask:
    """A task of :class:`LocalPool`, resubmitted when its worker died."""

    def __init__(self, pool: LocalPool, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.pool, self.fn, self.args, self.deaths = pool, fn, args, 0
        self.future = pool.executor().submit(fn, *args)

    def result(self) -> Any:
        from concurrent.futures.process import BrokenProcessPool

        while True:
            try:
                return self.future.result()
            except BrokenProcessPool as err:
                self.deaths += 1
                if self.deaths >= MAX_WORKER_DEATHS:
                    msg = (f"a worker process died {self.deaths} times running {self.fn.__name__}"
                           f" ({err}); is it out of memory? try fewer --jobs")  # fmt: skip
                    raise WorkerLostError(msg) from None
                self.future = self.pool.executor().submit(self.fn, *self.args)

    def cancel(self) -> bool:
        return bool(self.future.cancel())

    def abandon(self) -> Any:
        if self.future.cancel():
            return None
        try:
            return self.future.result()
        except Exception:  # a dead worker (a Ctrl-C reached it too): nothing to clean
            return None


class LocalPool:
    """``workers`` processes of joblib's loky executor (reused; restarted when broken)."""

    dashboard: str | None = None

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.window = 4 * workers
        self.description = f"{workers} local processes"

    def executor(self) -> Any:
        # joblib's own (reused) executor: a second loky executor in the same process would
        # break joblib.Parallel's; a broken one (a killed worker) is replaced here
        from joblib.executor import get_memmapping_executor

        return get_memmapping_executor(self.workers, timeout=60)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        return _PoolTask(self, fn, args)

    def share(self, value: Any) -> Any:
        return value


class _DaskTask:
    def __init__(self, future: Any, name: str) -> None:
        self.future, self.name = future, name

    def result(self) -> Any:
        from distributed import KilledWorker

        try:
            return self.future.result()
        except KilledWorker as err:
            msg = (
                f"Dask workers died {MAX_WORKER_DEATHS} times running {self.name} ({err}); "
                "are they out of memory? give them more (dask worker --memory-limit)"
            )
            raise WorkerLostError(msg) from None

    def cancel(self) -> bool:
        return False  # a running Dask task goes on anyway: the caller waits for it

    def abandon(self) -> Any:
        try:
            return self.future.result()
        except Exception:
            return None


class DaskExecutor:
    """Tasks on the workers of a ``dask.distributed.Client``."""

    def __init__(self, client: Any, description: str) -> None:
        self.client = client
        self.workers = max(1, len(client.scheduler_info(n_workers=-1)["workers"]))
        # a task's round trip through the scheduler costs ~5-15 ms: keep many in flight
        self.window = max(64, 16 * self.workers)
        self.dashboard = client.dashboard_link
        self.description = description

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        # pure=False: two equal calls are two tasks; a lost worker's task is rescheduled
        return _DaskTask(self.client.submit(fn, *args, pure=False), fn.__name__)

    def share(self, value: Any) -> Any:
        # in a list: a bare set or list would be scattered element by element
        return self.client.scatter([value], broadcast=True, hash=False)[0]


def scheduler_from(option: str | None) -> str | None:
    """The scheduler named by ``--scheduler`` or, failing that, ``$TERRAINCTL_SCHEDULER``."""
    return option or os.environ.get(SCHEDULER_ENV) or None


def default_jobs() -> int:
    """All the cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextmanager
def open_executor(jobs: int | None, scheduler: str | None) -> Iterator[Executor]:
    """The executor for ``--jobs`` / ``--scheduler`` (see the module docstring)."""
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs {jobs}: give a positive number of processes")
    if scheduler is None:
        n = default_jobs() if jobs is None else jobs
        yield Inline() if n == 1 else LocalPool(n)
        return
    with _dask_client(scheduler) as (client, description):
        yield DaskExecutor(client, description)


@contextmanager
def _dask_client(scheduler: str) -> Iterator[tuple[Any, str]]:
    """A connected Client (and a LocalCluster for ``local:N``), closed on exit."""
    if scheduler.startswith("local:"):
        count = scheduler.removeprefix("local:")
        if not count.isdigit() or int(count) < 1:
            msg = f"--scheduler {scheduler}: expected local:N with N >= 1 worker processes"
            raise ConfigError(msg)
        import logging

        import distributed

        cluster_cls: Any = distributed.LocalCluster
        client_cls: Any = distributed.Client
        logging.getLogger("distributed").setLevel(logging.ERROR)  # no INFO lines on stderr
        n = int(count)
        with (
            cluster_cls(n_workers=n, threads_per_worker=1, processes=True,
                        dashboard_address=":0") as cluster,
            client_cls(cluster) as client,
        ):  # fmt: skip
            yield client, f"a LocalCluster of {n} worker processes"
        return
    if "://" not in scheduler:
        msg = (f"--scheduler {scheduler}: expected tcp://HOST:PORT (a `dask scheduler`) "
               "or local:N")  # fmt: skip
        raise ConfigError(msg)
    import distributed

    connect: Any = distributed.Client
    try:
        client = connect(scheduler)
    except (OSError, TimeoutError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        msg = (
            f"--scheduler {scheduler}: no Dask scheduler answers there ({reason}); start one "
            f"with `dask scheduler` or fix the address (--scheduler / ${SCHEDULER_ENV})"
        )
        raise ConfigError(msg) from None
    with client:
        yield client, f"the Dask scheduler at {scheduler}"


@contextmanager
def joblib_on(executor: Executor, jobs: int | None) -> Iterator[int | None]:
    """Inside the body, joblib calls (scikit-learn's ``n_jobs``) run on ``executor``'s Dask
    workers (joblib's dask backend); yields the ``n_jobs`` to pass: -1 (every worker) on
    Dask, else ``jobs`` (None: :func:`fold_parallelism` decides) on joblib's own backend."""
    if not isinstance(executor, DaskExecutor):
        yield jobs
        return
    from joblib import parallel_config

    with parallel_config(backend="dask"):
        yield -1


# tables with fewer rows than this train on threads by default: starting loky's worker
# processes (~2-4 s on a loaded 2-core machine, user time doubled) cost more than their fits
SMALL_TABLE_ROWS = 2000


@contextmanager
def fold_parallelism(jobs: int | None, n_rows: int) -> Iterator[int]:
    """The ``n_jobs`` of ``train``'s joblib calls for a table of ``n_rows`` rows.

    An explicit ``jobs`` (``--jobs N``, or -1 on Dask) is yielded as it is. None (the
    default): all cores, on joblib's threading backend below ``SMALL_TABLE_ROWS`` rows
    (threads start in microseconds; LIBSVM, LAPACK and the tree builders release the GIL),
    else on its loky worker processes. The fitted models do not depend on the choice.
    """
    if jobs is not None:
        yield jobs
        return
    n = default_jobs()
    if n == 1 or n_rows >= SMALL_TABLE_ROWS:
        yield n
        return
    from joblib import parallel_config

    with parallel_config(backend="threading"):
        yield n


def ordered(
    executor: Executor,
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    window: int | None = None,
    on_done: Callable[[int], None] | None = None,
) -> Iterator[Any]:
    """Yield ``fn(*call)`` for every call, in the order of ``calls``.

    At most ``window`` tasks (default: the executor's) run ahead of the one being yielded,
    which bounds the results held in memory. Tasks not yet yielded are cancelled when the
    consumer stops early. ``on_done(i)`` is called as result ``i`` is yielded.
    """
    size = window or executor.window
    pending: deque[Handle] = deque()
    todo = iter(calls)

    def fill() -> None:
        for call in _take(todo, size - len(pending)):
            pending.append(executor.submit(fn, *call))

    try:
        fill()
        index = 0
        while pending:
            value = pending.popleft().result()
            fill()
            if on_done is not None:
                on_done(index)
            index += 1
            yield value
    finally:
        for handle in pending:
            handle.cancel()


def _take(items: Iterator[tuple[Any, ...]], n: int) -> Iterable[tuple[Any, ...]]:
    for _ in range(max(n, 0)):
        try:
            yield next(items)
        except StopIteration:
            return


def drain(handles: Iterable[Handle]) -> list[Any]:
    """Values of the ``handles`` that were already running (:meth:`Handle.abandon`)."""
    return [v for v in (handle.abandon() for handle in handles) if v is not None]
