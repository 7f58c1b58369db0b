"""The Dask cluster a batch runs on, and the worker processes it leaves behind.

:func:`local_cluster` starts worker processes with one thread each and native
thread pools at one thread (``OMP_NUM_THREADS=1`` ...: DESIGN.md 8), a memory
limit per worker (the nanny restarts a worker above 95 % of it) and a number
of lost workers tolerated per input.  :func:`default_workers` sizes it;
:func:`child_pids` and :func:`reap_children` make sure no worker process
outlives the batch.
"""

from __future__ import annotations

import logging
import os
from typing import Any

from .job import Job

__all__ = ["local_cluster", "default_workers", "child_pids", "reap_children", "WORKER_ENV",
           "restore_environ"]


#: Environment of local worker processes: one native thread each (DESIGN.md 8).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}



def restore_environ(saved: dict[str, str]) -> None:
    """Make ``os.environ`` equal to ``saved`` again.

    distributed's nanny sets its pre-spawn environment in *this* process
    before it spawns a worker (``os.environ.update``: :data:`WORKER_ENV`,
    ``MALLOC_TRIM_THRESHOLD_``, ``PYTHONHASHSEED``, ``__DASK_PARENT_PID``), so
    a batch run from Python would leave ``OMP_NUM_THREADS=1`` behind, and
    every solve after it on one thread (issue 25).

    Parameters
    ----------
    saved : dict of str to str
        ``dict(os.environ)`` from before the cluster started.
    """
    for name in set(os.environ) - set(saved):
        del os.environ[name]
    for name, value in saved.items():
        if os.environ.get(name) != value:
            os.environ[name] = value


def local_cluster(n_workers: int, *, memory: int | None = None, retries: int = 2):
    """Start a ``distributed.LocalCluster`` set up for batch work.

    What :func:`run_batch` starts when no scheduler is given: ``n_workers``
    processes with one thread each, native thread pools limited to one thread,
    ``memory`` bytes per worker (the nanny restarts a worker above 95 % of it;
    default: the machine's memory shared out), a lost worker retried
    ``retries`` times per input.  The caller closes it, which also puts back the
    caller's environment (the nannies change it in this process:
    :func:`restore_environ`).

    Parameters
    ----------
    n_workers : int
        Worker processes.
    memory : int, optional
        Memory limit per worker, in bytes; default ``"auto"`` (Dask's share).
    retries : int, default 2
        Times an input whose worker was lost is tried again before
        ``KilledWorker``.

    Returns
    -------
    distributed.LocalCluster
        A subclass whose nannies survive their workers' recycling; the
        caller closes it.
    """
    import dask
    from distributed import LocalCluster

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.update(WORKER_ENV)
    with dask.config.set({
        "distributed.nanny.pre-spawn-environ": env,
        # worker loss: try the input again this many times, then KilledWorker
        "distributed.scheduler.allowed-failures": retries,
        # one input at a time per single-threaded worker
        "distributed.scheduler.worker-saturation": 1.0,
        # records are tiny: no spilling; pausing could stall the batch, so only
        # the kill at 95 % of the limit (then a retry elsewhere) remains
        "distributed.worker.memory.target": False,
        "distributed.worker.memory.spill": False,
        "distributed.worker.memory.pause": False,
        "distributed.worker.memory.terminate": 0.95,
    }):
        from .worker import MainThreadImports

        # each worker process imports pymeshlab in its main thread when it starts
        # (restarts included), before any task: imported in a task thread it
        # corrupts the heap at exit (docs/architecture.md, "Reliability")
        saved = dict(os.environ)
        cluster = _recycling_cluster_class(LocalCluster)(
            n_workers=n_workers, threads_per_worker=1, processes=True,
            plugins={MainThreadImports()}, memory_limit=memory if memory else "auto",
            dashboard_address=None, silence_logs=logging.ERROR, env=dict(WORKER_ENV))
    cluster.caller_env = saved
    return cluster



def _recycling_cluster_class(LocalCluster: Any) -> Any:
    """``LocalCluster`` whose nannies are not closed when their worker goes away.

    A recycled worker (:func:`.worker._recycle_if_used_up`) exits, and its
    nanny starts a fresh process under the same name.  ``SpecCluster`` also
    starts a timer per removed worker (``distributed.deploy.lost-worker-timeout``,
    15 s) that closes the *nanny* for good when no worker of that name is
    registered when it fires.  With recycling every few inputs, a timer from
    an earlier removal fired during a later restart gap and closed a nanny:
    the cluster shrank to one worker (seen in CI on a loaded machine,
    ``test_worker_recycling``).  Here a removed worker is only dropped from
    the cluster's view; the nanny, which restarts it, stays.  Its ``close``
    also puts back the caller's environment (:func:`restore_environ`).
    """
    from distributed.deploy.cluster import Cluster

    class BatchCluster(LocalCluster):
        #: the caller's environment, put back by close()
        caller_env: dict[str, str] = {}

        def _update_worker_status(self, op, msg):
            Cluster._update_worker_status(self, op, msg)

        def close(self, *args, **kwargs):
            try:
                return super().close(*args, **kwargs)
            finally:
                restore_environ(self.caller_env)

    return BatchCluster



def default_workers(job: Job, n_inputs: int) -> int:
    """Choose the number of local workers for a job.

    One per CPU, fewer when ``job.memory`` per worker would exceed 80 % of
    the machine's memory, never more than there are inputs.

    Parameters
    ----------
    job : Job
    n_inputs : int
        Inputs still to run.

    Returns
    -------
    int
        At least 1.
    """
    n = os.cpu_count() or 1
    if job.memory:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        n = min(n, max(1, int(total * 0.8 // job.memory)))
    return max(1, min(n, n_inputs))



def child_pids() -> set[int]:
    """List the process ids of all descendants of this process.

    Returns
    -------
    set of int
    """
    import psutil

    return {c.pid for c in psutil.Process().children(recursive=True)}



def reap_children(before: set[int], timeout: float = 10.0) -> None:
    """Wait for the worker processes started since ``before`` to end.

    Those still alive after ``timeout`` are killed; multiprocessing's resource
    tracker is left alone.

    Parameters
    ----------
    before : set of int
        :func:`child_pids` taken before the cluster started.
    timeout : float, default 10.0
        Seconds to wait before killing.
    """
    import psutil

    procs = []
    for c in psutil.Process().children(recursive=True):
        if c.pid in before:
            continue
        try:
            if any("resource_tracker" in part for part in c.cmdline()):
                continue
        except psutil.Error:
            continue
        procs.append(c)
    _, alive = psutil.wait_procs(procs, timeout=timeout)
    for c in alive:
        try:
            c.kill()
        except psutil.Error:
            pass
    psutil.wait_procs(alive, timeout=5)
