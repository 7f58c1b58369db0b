"""Before/after thumbnails for the batch report.

The worker (:func:`spectral_relief.batch.worker.process_input`) renders the
last mesh of an input's steps; for steps that turn a mesh into a relief, the
report also shows the input it started from.  :func:`process_with_before`
runs the worker's function and then renders that *before* picture, in the
same worker process, with the same renderer and view.
"""

from __future__ import annotations

from pathlib import Path

from .worker import process_input, write_thumbnail

__all__ = ["RELIEF_STEPS", "process_with_before"]

#: Steps whose output is a relief of their input: their rows show a before/after pair.
RELIEF_STEPS = ("relief", "basrelief")


def process_with_before(task: dict) -> dict:
    """Run :func:`process_input`, then draw the input's own thumbnail.

    The thumbnail is drawn when ``task["thumbnail_before"]`` (``{"path",
    "size"}``) is set and the input succeeded; failures only note it
    (``record["thumbnail_before_error"]``).

    Parameters
    ----------
    task : dict
        As for :func:`~spectral_relief.batch.worker.process_input`.

    Returns
    -------
    dict
        The manifest record, with ``thumbnail_before`` when drawn.
    """
    record = process_input(task)
    spec = task.get("thumbnail_before")
    if not spec or record.get("status") != "ok":
        return record
    # the view and size of the worker's own thumbnail, so the pair compares
    write_thumbnail(record, Path(task["input"]), Path(task["out"]), spec, key="thumbnail_before")
    return record
