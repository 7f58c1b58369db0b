"""Batch processing on Dask: run CLI pipelines over folders of meshes.

A job file (TOML, see :mod:`spectral_relief.batch.jobfile`) names the inputs, the
steps (sub-commands of ``spectral-relief`` with their options) and the output
folder.  :func:`run_batch` runs each input as one Dask task, on a local
cluster of single-threaded worker processes or on an existing scheduler,
writes ``manifest.jsonl`` as results arrive (resumable) and ``report.html``.

>>> from spectral_relief.batch import load_job, run_batch   # doctest: +SKIP
>>> summary = run_batch(load_job("job.toml"))                 # doctest: +SKIP

Modules: ``job`` (the validated job), ``jobfile`` (parsing, validation),
``inputs`` (discovery, output names), ``worker`` (what runs on a worker),
``manifest``, ``runner``, ``report``.
Dask is imported only when a batch runs.
"""

from __future__ import annotations

from .job import Job
from .jobfile import load_job, parse_job
from .jobtext import parse_size
from .manifest import MANIFEST_NAME, read_manifest
from .runner import REPORT_NAME, BatchSummary, run_batch
from .steps import Step

__all__ = ["Job", "Step", "load_job", "parse_job", "parse_size", "run_batch", "BatchSummary",
           "read_manifest", "MANIFEST_NAME", "REPORT_NAME"]
