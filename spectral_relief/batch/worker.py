"""What runs on a Dask worker: the job's steps on one input file.

Each step is a sub-command of the CLI run in-process, with stdout captured::

    spectral_relief.cli.registry.steps_group().main(
        args=[NAME, INPUT, "-o", OUT, ...opts, "--json"])

Its JSON report becomes the step's metrics. The package's errors (and any
other exception) mean "failed on this input": the task returns a failed record
instead of raising, so Dask does not retry it. Only the loss of the worker
process (crash, memory limit) makes Dask retry.

Outputs of all steps are written under temporary names (``.NAME.part.EXT``,
hidden, in the output's folder) and renamed to their final names only when
every step succeeded, so an interrupted or failed input leaves no file that
looks like a result.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import time
from pathlib import Path
from typing import cast

__all__ = ["process_input", "write_thumbnail", "part_name", "is_partial", "sha256_of",
           "main_thread_setup", "MainThreadImports"]

#: Inputs this worker process has run (for recycling after ``tasks_per_worker``).
_TASKS_DONE = 0


def main_thread_setup() -> None:
    """Import pymeshlab in the calling thread, which must be the process's main thread.

    pymeshlab's plugin manager is a static object whose Qt objects belong to
    the thread that first imported pymeshlab.  Dask runs tasks in a worker
    thread; when that thread ends, Qt frees its thread data, and at process
    exit the plugin manager's destructor writes into the freed block
    (``QThreadData::deref``): the heap corruption behind ``malloc_consolidate():
    unaligned fastbin chunk detected`` (docs/architecture.md, "Native libraries
    in threads").  Importing pymeshlab in the main thread first gives those
    objects a thread that lives as long as the process.
    """
    from ..meshio import meshlab as _meshlab

    _meshlab.pymeshlab()


def _worker_plugin_base():
    try:
        from distributed.diagnostics.plugin import WorkerPlugin
    except ImportError:  # pragma: no cover - distributed is a dependency of batch
        return object
    return WorkerPlugin


class MainThreadImports(_worker_plugin_base()):  # type: ignore[misc] # base found at import
    """Dask worker plugin: :func:`main_thread_setup` on each worker, before any task.

    A worker plugin's ``setup`` runs on the worker's event loop, which is the
    worker process's main thread.  :func:`.cluster.local_cluster` gives it to
    every worker it starts (``Worker(plugins=...)``, restarts included).  For
    workers of an external scheduler, start them with this plugin, or
    ``client.register_plugin(MainThreadImports())``.
    """

    name = "spectral-relief-main-thread-imports"

    def setup(self, worker) -> None:
        """Run :func:`main_thread_setup` (called by the worker, once).

        Parameters
        ----------
        worker : distributed.Worker
            The worker starting up (unused).
        """
        main_thread_setup()


def part_name(final: Path) -> Path:
    """Name the temporary file an output is written under before its rename.

    Parameters
    ----------
    final : Path

    Returns
    -------
    Path
        ``.NAME.partEXT`` in the same folder (hidden).
    """
    return final.with_name(f".{final.name}.part{final.suffix}")


def is_partial(path: Path) -> bool:
    """Tell temporary files of the batch and of io.save from results.

    Parameters
    ----------
    path : Path

    Returns
    -------
    bool
        True for ``.X.part.EXT`` (the batch) and ``.X.NNN.tmp.EXT``
        (io.save): never results, always safe to remove.
    """
    n = path.name
    return n.startswith(".") and (".part" in n or ".tmp" in n)


def sha256_of(path: Path) -> str:
    """Hash a file with SHA-256, 1 MiB at a time.

    Parameters
    ----------
    path : Path

    Returns
    -------
    str
        The hexadecimal digest.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _invoke(args: list[str]) -> tuple[dict | None, str | None, str | None, str]:
    """Run one CLI sub-command in this process.

    Returns ``(report, error_type, error, stderr)``; ``report`` is the parsed
    JSON the command printed (None on failure).
    """
    import click

    from ..cli.registry import steps_group
    from ..errors import SpectralReliefError

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rv = steps_group().main(args=args, prog_name="spectral-relief", standalone_mode=False)
    except SpectralReliefError as exc:
        return None, type(exc).__name__, _one_line(str(exc)) or type(exc).__name__, err.getvalue()
    except click.ClickException as exc:
        return None, type(exc).__name__, _one_line(exc.format_message()), err.getvalue()
    except MemoryError:
        return None, "MemoryError", "out of memory", err.getvalue()
    except Exception as exc:  # noqa: BLE001 - a bug or an unwrapped native error: this input failed
        return (None, type(exc).__name__, f"internal error: {type(exc).__name__}: "
                f"{_one_line(str(exc))}", err.getvalue())
    if isinstance(rv, int) and rv != 0:
        return None, "ExitCode", f"the command exited with code {rv}", err.getvalue()
    text = out.getvalue()
    try:
        report = json.loads(text) if text.strip() else {}
    except json.JSONDecodeError:
        report = {"stdout": text[-2000:]}
    if not isinstance(report, dict):
        report = {"value": report}
    return report, None, None, err.getvalue()


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _rename_paths(report: dict, names: dict[str, str]) -> dict:
    """Write final (recorded) names where a report mentions temporary or absolute paths."""
    text = json.dumps(report)
    # longest first, so a path is not replaced inside a longer one
    for src in sorted(names, key=len, reverse=True):
        text = text.replace(json.dumps(src)[1:-1], json.dumps(names[src])[1:-1])
    return json.loads(text)


def process_input(task: dict) -> dict:
    """Run the steps of ``task`` on its input; return the manifest record.

    ``task`` holds plain data (paths as strings): ``input`` (absolute path),
    ``key``, ``out`` (output folder), ``steps`` (list of dicts with ``run``,
    ``args``, ``label``, ``output`` (relative name or None) and
    ``mesh_output``), ``job`` (the job signature), ``input_stat``,
    ``thumbnail`` (None or ``{"path", "size"}``) and the recycling settings
    ``tasks_per_worker`` and ``recycle_memory``.

    Parameters
    ----------
    task : dict
        As above (:func:`spectral_relief.batch.runner` builds it).

    Returns
    -------
    dict
        The manifest record (:mod:`.manifest`): ``status`` ``"ok"`` or
        ``"failed"`` with ``error``, ``error_type`` and ``failed_step``.
        A failing step does not raise.

    Raises
    ------
    distributed.Reschedule
        When this worker process is used up: the task goes back to the
        scheduler and the process is replaced.
    """
    global _TASKS_DONE
    _recycle_if_used_up(task)
    if task.get("memory_limit"):
        from ..operators.memory import LIMIT_ENV

        # the commands' memory guards compare their estimates with this limit
        os.environ[LIMIT_ENV] = str(int(task["memory_limit"]))
    t_start = time.perf_counter()
    from threadpoolctl import threadpool_limits

    src = Path(task["input"])
    out_root = Path(task["out"])
    record: dict = {
        "input": task["key"], "status": "ok", "job": task["job"],
        "input_stat": task["input_stat"], "steps": [], "outputs": [],
        "thumbnail": None, "error": None, "error_type": None, "failed_step": None,
    }
    timings: dict = {"steps": []}
    current = last_mesh = src
    names = {str(src): task["key"]}          # paths as they should read in reports
    parts: list[tuple[Path, Path]] = []       # (temporary, final)
    try:
        # one thread per worker process: native pools would oversubscribe the cores
        with threadpool_limits(1):
            for i, step in enumerate(task["steps"]):
                args = [step["run"], str(current)]
                final = tmp = None
                if step["output"] is not None:
                    final = out_root / step["output"]
                    tmp = part_name(final)
                    final.parent.mkdir(parents=True, exist_ok=True)
                    tmp.unlink(missing_ok=True)
                    args += ["-o", str(tmp)]
                    names[str(tmp)] = step["output"]
                args += list(step["args"]) + ["--json"]
                t0 = time.perf_counter()
                report, etype, error, stderr = _invoke(args)
                timings["steps"].append(round(time.perf_counter() - t0, 4))
                if report is None:
                    for path_text in sorted(names, key=len, reverse=True):
                        error = cast(str, error).replace(path_text, names[path_text])
                    record.update(status="failed", error=f"{step['label']}: {error}",
                                  error_type=etype, failed_step=i + 1)
                    break
                if tmp is not None and not tmp.is_file():
                    record.update(status="failed", error_type="MissingOutput", failed_step=i + 1,
                                  error=f"{step['label']}: the command reported success but wrote "
                                        "no output file")
                    break
                record["steps"].append({"run": step["run"], "label": step["label"],
                                        "output": step["output"],
                                        "metrics": _rename_paths(report, names)})
                if tmp is not None:
                    final = cast(Path, final)  # set with tmp
                    parts.append((tmp, final))
                    if step["mesh_output"]:
                        current = tmp  # a chain: this output is the next step's input
                        last_mesh = final
        if record["status"] == "ok":
            for tmp, final in parts:
                os.replace(tmp, final)
            for _, final in parts:
                record["outputs"].append({"path": final.relative_to(out_root).as_posix(),
                                          "size": final.stat().st_size, "sha256": sha256_of(final)})
            if task.get("thumbnail"):
                write_thumbnail(record, last_mesh, out_root, task["thumbnail"])
    finally:
        for tmp, _ in parts:
            tmp.unlink(missing_ok=True)
    timings["total"] = round(time.perf_counter() - t_start, 4)
    record["timings"] = timings
    record["worker"] = {"pid": os.getpid()}
    _TASKS_DONE += 1
    return record


def write_thumbnail(record: dict, mesh_path: Path, out_root: Path, spec: dict, *,
                    key: str = "thumbnail") -> None:
    """Render a small image of ``mesh_path`` for the report and set ``record[key]``.

    Failures only note it (``record[key + "_error"]``); nothing is raised.

    Parameters
    ----------
    record : dict
        The manifest record, updated in place.
    mesh_path : Path
        The mesh to draw (an iso view).
    out_root : Path
        The output folder.
    spec : dict
        ``{"path": relative PNG path, "size": [width, height]}``.
    key : str, default "thumbnail"
        The record's field for the PNG's path.
    """
    try:
        from .. import render
        from ..meshio.io import load
    except ImportError as exc:
        record[f"{key}_error"] = f"no renderer: {exc}"
        return
    target = out_root / spec["path"]
    tmp = part_name(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        m = load(mesh_path)
        # an oblique view reads for any mesh, flat ones included
        img = render.render_mesh(m.V, m.F, view="iso", size=tuple(spec["size"]))
        render.save_png(img, tmp)
        os.replace(tmp, target)
        record[key] = spec["path"]
    except Exception as exc:  # noqa: BLE001 - a missing thumbnail must not fail the input
        record[f"{key}_error"] = f"{type(exc).__name__}: {_one_line(str(exc))}"
    finally:
        tmp.unlink(missing_ok=True)


def _used_up(task: dict) -> str | None:
    """Say why this worker process should be replaced before running another input.

    None: it may go on.  pymeshlab leaks over long loops (DESIGN.md section 8).
    """
    n, mem = task.get("tasks_per_worker"), task.get("recycle_memory")
    if n and _TASKS_DONE >= n:
        return f"recycling after {_TASKS_DONE} inputs"
    if mem:
        import psutil

        rss = psutil.Process().memory_info().rss
        if rss > mem:
            return f"recycling at {rss / 2**20:.0f} MiB resident"
    return None


def _recycle_if_used_up(task: dict) -> None:
    """Hand the task back and replace this worker process when it is used up.

    Checked when a task *starts*, so the process holds no running work: the
    task goes back to the scheduler (``Reschedule``, not a failure, no retry
    used), the worker closes without its nanny, and the nanny starts a fresh
    process (the mechanism of Dask's own ``lifetime`` restarts).
    """
    reason = _used_up(task)
    if reason is None:
        return
    try:
        from distributed import Reschedule, get_worker

        w = get_worker()
    except (ImportError, ValueError):
        return  # not on a Dask worker (a direct call): nothing to recycle
    if not getattr(w, "_spectral_relief_recycling", False):
        w._spectral_relief_recycling = True  # type: ignore[attr-defined] # our mark
        w.loop.add_callback(_retire_and_exit, w, reason)
    raise Reschedule()


async def _retire_and_exit(w, reason: str) -> None:
    """Stop getting tasks, move finished results away, then end the process.

    ``os._exit`` ends the process once its results are safe: Dask's own
    close would cancel work.  It no longer hides a crash at exit: the heap
    corruption that used to abort pymeshlab workers at exit is removed at its
    cause (:func:`main_thread_setup`); the tests check that workers exit
    without a glibc message.
    """
    import asyncio
    import logging

    logging.getLogger("distributed.worker").info("spectral-relief: %s (%s)", reason, w.address)
    try:
        await w.scheduler.retire_workers(workers=[w.address], close_workers=False, remove=False,
                                         stimulus_id=f"spectral-relief-recycle-{time.time()}")
    except Exception:  # noqa: BLE001 - exit anyway; the nanny starts a new process
        pass
    # results of earlier inputs that are still here (not yet fetched by the
    # client, which releases each one once recorded) would be lost and run again
    deadline = time.monotonic() + 30.0
    while len(w.data) and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.1)
    os._exit(0)
