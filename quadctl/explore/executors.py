"""Where a sweep's chunks run: in-process, a local process pool, or a Dask cluster (the same results)."""

from __future__ import annotations

import contextlib
import logging
import math
import multiprocessing
import re
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

from quadctl.errors import ConfigError
from quadctl.explore.results import SampleResult
from quadctl.explore.samples import evaluate_chunks, evaluate_overlapped

__all__ = ["run_local", "run_process", "run_dask", "split_tasks", "dask_worker_setup", "BLAS_THREADS"]

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def run_local(payload: str, chunks: list[list[int]], tick: Callable[[int], None]) -> Iterator[list[SampleResult]]:
    # Single-threaded BLAS while the sweep runs, as in the pool's workers: OpenBLAS's threads spin on the
    # second core through every small product of the analysis, where the chunks' flights run meanwhile
    # (quadctl.explore.samples.evaluate_overlapped), and the process's own setting comes back when the
    # sweep ends.
    with _single_threaded_blas():
        for c, res in zip(chunks, evaluate_overlapped(payload, chunks), strict=True):
            tick(len(c))
            yield res


def _single_threaded_blas() -> AbstractContextManager[Any]:
    """Limit every BLAS this process has loaded, and the one scipy.linalg brings, to one thread; the
    limiter restores them on exit (a pool worker keeps it). Both numpy and scipy carry an OpenBLAS of
    their own, and threadpoolctl reaches only libraries already loaded: limited before the analysis
    first imported scipy.linalg, scipy's kept two threads that spun on both cores."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency; without it the pool still works, slower
        return contextlib.nullcontext()
    import scipy.linalg  # noqa: F401 - its BLAS loaded, so that the limit reaches it

    return threadpool_limits(1)


def split_tasks(chunks: list[list[int]], workers: int) -> list[list[list[int]]]:
    """Chunks grouped into about 16 tasks per worker: each task reuses its recording buffers over its
    chunks, and 16 keep the workers evenly loaded to the end."""
    per = max(1, math.ceil(len(chunks) / (16 * workers)))
    return [chunks[a : a + per] for a in range(0, len(chunks), per)]


def run_process(
    payload: str, chunks: list[list[int]], workers: int, tick: Callable[[int], None]
) -> Iterator[list[SampleResult]]:
    from concurrent.futures import ProcessPoolExecutor

    # Single-threaded BLAS in the workers: two workers each spinning two BLAS threads on two cores only
    # get in each other's way (oversubscribed, the pool is slower than one process).
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_single_threaded_blas)
    work = split_tasks(chunks, workers)
    with pool:
        futures = [pool.submit(evaluate_chunks, payload, t) for t in work]
        try:
            for f, t in zip(futures, work, strict=True):
                res = f.result()
                tick(sum(len(c) for c in t))
                yield res
        except BaseException:
            # A sample's ConfigError (an invalid draw) or an interrupt ends the sweep: the tasks not yet
            # started are dropped rather than run before the pool can close.
            pool.shutdown(cancel_futures=True)
            raise


def dask_worker_setup() -> None:
    """Run on each worker of a local cluster: only CRITICAL log messages (a heartbeat racing the
    shutdown logs a traceback on the user's terminal, dask/distributed#7192, and a task's failure
    reaches the client as the exception itself; LocalCluster's silence_logs sets only the nanny's
    logger), and single-threaded BLAS as in the process pool (a forked worker has its BLAS set up
    already, so the environment variables the cluster passes do not reach it)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    _single_threaded_blas()


#: A Dask scheduler address: ``[protocol://]host:port`` (distributed's own address form).
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx|inproc)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):\d{1,5}$")


def check_scheduler(address: str) -> None:
    """Refuse, before any work, a ``--scheduler`` that is not ``[protocol://]host:port``.

    Raises
    ------
    ConfigError
        Naming ``--scheduler`` and the form expected.
    """
    if not _ADDRESS.fullmatch(address) or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise ConfigError("--scheduler", "expected a Dask scheduler address like tcp://host:8786", address)


def run_dask(
    payload: str, chunks: list[list[int]], scheduler: str | None, workers: int, tick: Callable[[int], None]
) -> Iterator[list[SampleResult]]:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError("--executor", "dask needs the distributed extra: pip install 'quadctl[distributed]'") from exc
    cluster = None
    if scheduler is None:
        import dask

        # No dashboard, so nothing reads the workers' statistical profiler, which samples every worker
        # thread's stack periodically: on this Python-heavy work it costs a quarter of the sweep
        # (benchmarks/bench_sweep.py). The nannies hand the workers the config they start with.
        # The workers start as the process pool's do, with the platform's default start method
        # (fork on Linux before Python 3.14) rather than Dask's spawn: a forked worker has this
        # process's imports and compiled kernels, so the cluster starts and closes several times
        # faster and its first task ends sooner (a worker spawned afresh also runs its tasks slower;
        # benchmarks/bench_sweep.py compares the executors).
        config = {
            "distributed.worker.profile.enabled": False,
            "distributed.worker.multiprocessing-method": multiprocessing.get_all_start_methods()[0],
        }
        with dask.config.set(config):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                env=dict.fromkeys(BLAS_THREADS, "1"),
            )
        client = Client(cluster)
        client.run(dask_worker_setup)
    else:
        check_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, ValueError, TypeError) as exc:  # unreachable, refused, or an address Dask cannot parse
            raise ConfigError("--scheduler", f"cannot reach the Dask scheduler ({exc})", scheduler) from None
    try:
        # An existing cluster: as many tasks per thread it offers as the local pool gives a worker.
        work = split_tasks(chunks, workers if scheduler is None else max(1, sum(client.nthreads().values())))
        futures = [client.submit(evaluate_chunks, payload, t, pure=False) for t in work]
        for f, t in zip(futures, work, strict=True):
            res = f.result()
            tick(sum(len(c) for c in t))
            yield res
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
