"""The validated batch job: what a job file asks for, with its paths resolved.

:class:`Job` is what :func:`spectral_relief.batch.jobfile.load_job` and
:func:`~spectral_relief.batch.jobfile.parse_job` build from a job file (its
format is described there); the cluster, the input discovery, the workers
and the runner read it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from .jobtext import find_line
from .steps import Step

__all__ = ["Job", "Step"]


@dataclass(frozen=True)
class Job:
    """A validated batch job.  Paths are absolute (resolved against the job's folder).

    Built by :func:`.jobfile.load_job` or :func:`.jobfile.parse_job` from the TOML tables
    ``[input]``, ``[output]``, ``[cluster]``, ``[report]`` and ``[[step]]``.

    Attributes
    ----------
    path, base : Path
        The job file and its folder (against which relative paths are resolved).
    input_paths : tuple of str
        ``[input] paths``: folders, files or globs.
    recursive : bool
        Whether folders are searched recursively.
    extensions : tuple of str
        Lower-case mesh extensions looked for in folders (``".obj"``, ...).
    output_folder : Path
    pattern : str
        ``[output] pattern``, e.g. ``"{stem}.{step}.{ext}"``.
    format : str or None
        Output mesh extension; None keeps the input's.
    steps : tuple of Step
    scheduler : str or None
        Address of a Dask scheduler; None starts a local cluster.
    workers : int or None
        Local workers; None chooses (:func:`.cluster.default_workers`).
    memory, recycle_memory : int or None
        Memory limit per worker, and the resident size above which a worker
        is replaced, in bytes.
    retries : int
        Times an input whose worker was lost is tried again.
    tasks_per_worker : int or None
        Inputs a worker process runs before it is replaced.
    thumbnails, thumbnail_size : bool, (int, int)
        Whether the report shows thumbnails, and their width and height in pixels.
    lines : dict
        The job's text (``"_text"``), for the lines quoted in errors.
    """

    path: Path
    base: Path
    input_paths: tuple[str, ...]
    recursive: bool
    extensions: tuple[str, ...]
    output_folder: Path
    pattern: str
    format: str | None
    steps: tuple[Step, ...]
    scheduler: str | None = None
    workers: int | None = None
    memory: int | None = None
    retries: int = 2
    tasks_per_worker: int | None = None
    recycle_memory: int | None = None
    thumbnails: bool = True
    thumbnail_size: tuple[int, int] = (160, 120)
    lines: dict = field(default_factory=dict, compare=False, repr=False)

    def signature(self) -> str:
        """Hash everything that decides the outputs (steps, naming, format, thumbnails).

        A manifest record made under another signature is not trusted on resume.

        Returns
        -------
        str
            16 hexadecimal digits of a SHA-256.
        """
        data = {"steps": [[s.run, list(s.args), s.label, s.suffix] for s in self.steps],
                "pattern": self.pattern, "format": self.format, "thumbnails": self.thumbnails,
                "thumbnail_size": list(self.thumbnail_size)}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def line_of(self, table: str, key: str | None = None, index: int = 0) -> int:
        """Find the line (1-based) of ``key`` in ``[table]`` (the header when ``key`` is None).

        Parameters
        ----------
        table, key : str (key optional)
        index : int, default 0
            Which ``[[table]]`` of an array of tables.

        Returns
        -------
        int
            0 when not found.
        """
        return find_line(self.lines.get("_text", ""), table, key, index)
