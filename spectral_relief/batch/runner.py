"""Running a job on Dask: submission, results, resume, interrupts.

- Local cluster (default, :mod:`.cluster`): single-threaded worker processes,
  ``retries`` lost workers tolerated per input, then the input is recorded as
  failed (``WorkerLost``).  Workers are replaced after ``tasks_per_worker``
  inputs or above ``recycle_memory`` (see :mod:`.worker`).
- Existing scheduler (``--scheduler`` / ``[cluster] scheduler``): the workers
  must see the same file system paths and have spectral_relief installed; their
  thread and memory settings are the cluster's own.
- Each input is one task; only file paths travel, never arrays.  A failure on
  an input is a record, not an exception, so the batch goes on.
- Ctrl-C: the futures are cancelled, the cluster closed, temporary files and
  outputs without a record removed; the manifest holds every finished input.
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .cluster import child_pids, default_workers, local_cluster, reap_children
from .inputs import Input, discover, output_names
from .job import Job
from .manifest import (
    MANIFEST_NAME,
    ManifestWriter,
    read_manifest,
    record_is_complete,
    write_manifest,
)
from .worker import is_partial

__all__ = ["run_batch", "remove_partials", "BatchSummary", "REPORT_NAME", "THUMBS_DIR"]

REPORT_NAME = "report.html"
THUMBS_DIR = "thumbs"


@dataclass
class BatchSummary:
    """What a batch run did.

    ``total`` inputs in the job; ``skipped`` were complete from an earlier run
    (resume); ``ran`` were processed now; ``ok``/``failed`` count the records of
    all inputs after this run; ``pending`` have no record (interrupted run).

    Attributes
    ----------
    total, skipped, ran, ok, failed, pending : int
        Input counts, as above.
    interrupted : bool
        Whether the run was cut off (Ctrl-C).
    seconds : float
        Wall time of the run.
    workers : int
        Dask workers used.
    manifest : str
        Path of the manifest.
    report : str or None
        Path of the HTML report, None when none was written.
    failures : list of dict
        ``input``, ``error`` and ``error_type`` of each failed input.
    """

    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    pending: int
    interrupted: bool
    seconds: float
    workers: int
    manifest: str
    report: str | None
    failures: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        """Return the summary as a plain dict (for JSON).

        Returns
        -------
        dict
            The fields by name (``dataclasses.asdict``: ``failures`` deep-copied).
        """
        from dataclasses import asdict

        return asdict(self)


def _task(job: Job, inp: Input, names: list[str | None]) -> dict:
    """Describe one input's work as plain data, sent to a worker."""
    steps = [{"run": s.run, "args": list(s.args), "label": s.label, "output": n,
              "mesh_output": s.output_is_mesh} for s, n in zip(job.steps, names)]
    thumb = before = None
    if job.thumbnails:
        from .thumbs import RELIEF_STEPS

        base = f"{inp.reldir}/{inp.path.name}" if inp.reldir else inp.path.name
        thumb = {"path": f"{THUMBS_DIR}/{base}.png", "size": list(job.thumbnail_size)}
        if any(s.run in RELIEF_STEPS for s in job.steps):
            before = {"path": f"{THUMBS_DIR}/{base}.before.png", "size": list(job.thumbnail_size)}
    recycle = job.recycle_memory
    if recycle is None and job.memory:
        recycle = int(0.6 * job.memory)  # well before the nanny's kill at 95 %
    return {"input": str(inp.path), "key": inp.key, "out": str(job.output_folder),
            "steps": steps, "job": job.signature(), "input_stat": inp.stat(),
            "thumbnail": thumb, "thumbnail_before": before,
            "tasks_per_worker": job.tasks_per_worker,
            "recycle_memory": recycle, "memory_limit": job.memory}


def _expected(job: Job, inp: Input) -> list[str]:
    return [n for n in output_names(job, inp) if n is not None]


def remove_partials(folder: Path) -> list[Path]:
    """Delete temporary files a killed run left in the output folder.

    Parameters
    ----------
    folder : Path
        The output folder, searched recursively (a missing folder has none).

    Returns
    -------
    list of Path
        The files removed (:func:`.worker.is_partial`).
    """
    removed = []
    if folder.is_dir():
        for p in folder.rglob(".*"):
            if p.is_file() and is_partial(p):
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def _lost_record(task: dict, exc: BaseException, retries: int) -> dict:
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        etype = "WorkerLost"
        msg = (f"the worker process died {retries + 1} times while running this input "
               "(a crash in native code or the worker memory limit)")
    else:
        etype = type(exc).__name__
        msg = f"task error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    return {"input": task["key"], "status": "failed", "job": task["job"],
            "input_stat": task["input_stat"], "steps": [], "outputs": [], "thumbnail": None,
            "error": msg, "error_type": etype, "failed_step": None,
            "timings": {"steps": [], "total": None}, "worker": None}


def run_batch(job: Job, *, scheduler: str | None = None, workers: int | None = None,
              resume: bool = True, retry_failed: bool = False, progress: bool | None = None,
              report: bool = True,
              on_record: Callable[[dict], None] | None = None) -> BatchSummary:
    """Run ``job`` on a Dask cluster and write the manifest and the report.

    Parameters
    ----------
    job : Job
        From :func:`spectral_relief.batch.load_job`.
    scheduler : str, optional
        Address of a running Dask scheduler (overrides the job's
        ``[cluster] scheduler``); without one, a local cluster of worker
        processes (one thread each) is started and closed.
    workers : int, optional
        Local cluster size (overrides ``[cluster] workers``; default: the
        cores, fewer when ``memory`` per worker would not fit).
    resume : bool, default True
        Skip inputs whose manifest record is complete (same job, same input
        file, outputs present with recorded size and hash; or a failure on the
        same input).  False starts a new manifest.
    retry_failed : bool, default False
        Run inputs that failed before again (with ``resume``).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    report : bool, default True
        Write ``report.html`` in the output folder.
    on_record : callable, optional
        Called with each new record as it arrives (in the calling thread).

    Returns
    -------
    BatchSummary
        Interrupted runs (Ctrl-C) return with ``interrupted=True`` after
        cancelling the work, closing the cluster and removing partial files.

    Raises
    ------
    ParameterError
        When the inputs cannot be found or outputs would collide.
    """
    from ..cli.common import progress_enabled

    t0 = time.perf_counter()
    inputs = discover(job)
    out_root = job.output_folder
    out_root.mkdir(parents=True, exist_ok=True)
    remove_partials(out_root)
    mpath = out_root / MANIFEST_NAME
    if not resume and mpath.exists():
        mpath.unlink()
    old = read_manifest(mpath) if resume else {}
    signature = job.signature()

    todo: list[tuple[Input, dict]] = []
    skipped = 0
    for inp in inputs:
        rec = old.get(inp.key)
        if rec is not None and not (retry_failed and rec.get("status") == "failed") and \
                record_is_complete(rec, signature=signature, input_stat=inp.stat(),
                                   out_root=out_root, expected_outputs=_expected(job, inp)):
            skipped += 1
            continue
        todo.append((inp, _task(job, inp, output_names(job, inp))))

    records = dict(old)
    interrupted = False
    n_workers = ran = 0
    if todo:
        interrupted, n_workers, ran = _run(job, todo, records, mpath, scheduler=scheduler,
                                      workers=workers, progress=progress_enabled()
                                      if progress is None else progress, on_record=on_record)
        # the file is the truth: an interrupt can land between a record's write
        # and its entry in memory
        records = read_manifest(mpath)
    # one record per input, in input order (stale keys of other inputs are kept at the end)
    keys = [i.key for i in inputs]
    final = [records[k] for k in keys if k in records]
    final += [r for k, r in records.items() if k not in set(keys)]
    if todo or not mpath.exists() or len(final) != _line_count(mpath):
        write_manifest(mpath, final)
    rpath = None
    if report:
        from .report import write_report

        rpath = str(write_report(out_root / REPORT_NAME, job, inputs, records))
    current = [records[k] for k in keys if k in records]
    failed = [r for r in current if r.get("status") == "failed"]
    ok = sum(r.get("status") == "ok" for r in current)
    return BatchSummary(total=len(inputs), skipped=skipped, ran=ran, ok=ok, failed=len(failed),
                        pending=len(inputs) - len(current), interrupted=interrupted,
                        seconds=round(time.perf_counter() - t0, 3), workers=n_workers,
                        manifest=str(mpath), report=rpath,
                        failures=[{"input": r["input"], "error": r.get("error")} for r in failed])


def _line_count(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for line in f if line.strip())


def _run(job: Job, todo, records: dict, mpath: Path, *, scheduler, workers, progress,
         on_record) -> tuple[bool, int, int]:
    """Submit ``todo``, record results as they arrive.

    Returns (interrupted, number of workers, number of records written).
    """
    from distributed import Client, as_completed
    from tqdm import tqdm

    address = scheduler or job.scheduler
    cluster = None
    before: set[int] = set()
    client = None
    futures: dict = {}
    interrupted = False
    n_workers = 0
    bar = None
    n_ok = n_failed = 0
    written: set[str] = set()
    writer = ManifestWriter(mpath)
    try:
        if address:
            client = Client(address, timeout="30s")
        else:
            n_workers = workers or job.workers or default_workers(job, len(todo))
            before = child_pids()
            cluster = local_cluster(n_workers, memory=job.memory, retries=job.retries)
            client = Client(cluster)
        n_workers = n_workers or len(client.scheduler_info().get("workers", {}))
        from .thumbs import process_with_before

        for i, (inp, task) in enumerate(todo):
            fut = client.submit(process_with_before, task,
                                key=f"spectral-relief-batch-{i}-{task['job']}-"
                                f"{abs(hash(inp.key)) % 10**8}", pure=False, retries=job.retries)
            futures[fut] = task
        bar = tqdm(total=len(todo), file=sys.stderr, unit="mesh", disable=not progress,
                   desc="batch", dynamic_ncols=True)
        for fut in as_completed(list(futures)):
            task = futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker and friends: this input failed
                rec = _lost_record(task, exc, job.retries)
            writer.append(rec)
            written.add(task["key"])
            records[rec["input"]] = rec
            # only now is the input off the list whose outputs an interrupt removes
            del futures[fut]
            fut.release()
            if rec.get("status") == "ok":
                n_ok += 1
            else:
                n_failed += 1
            bar.set_postfix_str(f"ok {n_ok}, failed {n_failed}, left {len(futures)}", refresh=False)
            bar.update(1)
            if on_record is not None:
                on_record(rec)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        # a second Ctrl-C must not cut the clean-up short
        old_handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
        try:
            if bar is not None:
                bar.close()
            writer.close()
            if futures and client is not None:
                try:
                    client.cancel(list(futures), force=True)
                except Exception:  # noqa: BLE001 - the cluster may be gone already
                    pass
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
                # a worker hit by the same Ctrl-C may still be finishing its task
                # (renaming outputs); it must be gone before the clean-up below
                reap_children(before)
            if futures:
                on_disk = read_manifest(mpath)

                def vouched(t: dict) -> bool:
                    r = on_disk.get(t["key"])
                    return t["key"] in written or (r is not None and r.get("job") == t["job"]
                                                   and r.get("input_stat") == t["input_stat"])

                _clean_unrecorded(job, [t for t in futures.values() if not vouched(t)])
            remove_partials(job.output_folder)
        finally:
            if old_handler is not None:
                signal.signal(signal.SIGINT, old_handler)
    return interrupted, n_workers, n_ok + n_failed


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _clean_unrecorded(job: Job, tasks: list[dict]) -> None:
    """Remove outputs of inputs whose work was cut off.

    A task may have renamed its files just before the cluster stopped,
    without a record to vouch for them.  (These inputs were submitted because
    no valid record existed.)
    """
    root = job.output_folder
    for task in tasks:
        for s in task["steps"]:
            if s["output"]:
                (root / s["output"]).unlink(missing_ok=True)
        if task.get("thumbnail"):
            (root / task["thumbnail"]["path"]).unlink(missing_ok=True)
