"""Runs on Dask (dask.distributed): a client of an existing cluster or of a local one.

``kapka sweep`` and ``kapka validate --scheduler`` hand their runs to :func:`dask_client`'s
client as tasks. A local cluster is sized to the machine without oversubscription: a worker
process per run up to the number of cores, one Dask thread per worker (a run is one task),
and the cores shared out among the workers' Numba threads (:func:`share_cores`).

A task whose worker dies (killed, out of memory) is run once more, on a worker the nanny
started anew or another one; if that worker dies too, the task fails with Dask's KilledWorker
(``distributed.scheduler.allowed-failures`` = 1, set here for a local cluster; on an existing
cluster its own configuration decides). A worker is given only the task it runs
(``worker-saturation`` = 1.0), so that its death costs no other case a try. A task that
raises is retried once as well (``retries=1`` at submission).
"""

from __future__ import annotations

import contextlib
import logging
import os

ALLOWED_FAILURES = 1  # worker deaths a task survives: it runs at most twice
RETRIES = 1  # reruns of a task that raised
THREADS_VARIABLE = "KAPKA_WORKER_THREADS"  # a local worker's share of the cores


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started; one line that says why."""


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise ClusterError(
            f"runs on Dask need dask.distributed: pip install -e '.[sweep]' ({exc})"
        ) from None
    return distributed


def local_layout(tasks: int, workers: int | None = None) -> tuple[int, int]:
    """(workers, Numba threads per worker) of a local cluster for ``tasks`` runs: ``workers``
    or one per run up to the cores, the cores shared out among them."""
    cores = os.cpu_count() or 1
    count = workers or max(1, min(tasks, cores))
    return count, max(1, cores // count)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, tasks: int = 1):
    """A Client of the cluster at ``scheduler`` (``tcp://host:8786``), or of a local cluster
    (:func:`local_layout`) that lives as long as the ``with`` block."""
    distributed = _distributed()
    import dask

    settings = {
        "distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
        # a worker holds only the task it runs, so that its death touches no other case
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with dask.config.set(settings):
        if scheduler:
            try:
                client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            with client:
                yield client
            return
        count, threads = local_layout(tasks, workers)
        cluster = distributed.LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=True,
            env={THREADS_VARIABLE: str(threads)},
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
        with cluster, distributed.Client(cluster) as client:
            yield client


def share_cores() -> None:
    """Numba's threads in a task on a worker of :func:`dask_client`'s local cluster: its
    share of the cores (THREADS_VARIABLE), set with ``numba.set_num_threads``.

    The share is not passed as NUMBA_NUM_THREADS: a spawned worker imports its parent's main
    module, and with it Numba, before the nanny sets the worker's environment, so a cached
    parallel kernel launched Numba's pool at the cores' count, and the first compile after
    that read the new NUMBA_NUM_THREADS and raised "Cannot set NUMBA_NUM_THREADS to a
    different value once the threads have been launched" (tests/test_sweep.py); two workers
    of a thread per core each also ran 6-20x slower than one at a time."""
    wanted = int(os.environ.get(THREADS_VARIABLE, 0) or 0)
    if wanted > 0:
        import numba

        numba.set_num_threads(min(wanted, numba.config.NUMBA_NUM_THREADS))


def dashboard(client) -> str:
    """Where the cluster's Dask dashboard is, or why there is none."""
    link = getattr(client, "dashboard_link", None)
    return link or "none (the scheduler runs no dashboard)"


def failure(exc: BaseException) -> str:
    """A task's failure in one line: a worker that died twice, or the task's own error."""
    if type(exc).__name__ == "KilledWorker":
        return (
            f"its worker died twice (killed, or out of memory); Dask gave up on it "
            f"after {ALLOWED_FAILURES + 1} tries"
        )
    return f"{type(exc).__name__}: {exc}".splitlines()[0]
