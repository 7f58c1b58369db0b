"""Finding a job's input files and naming their outputs.

Output files are named by ``[output] pattern`` (default ``{stem}.{step}.{ext}``):

- ``{stem}`` the input file name without its extension, ``{name}`` with it;
- ``{step}`` the step's command (``clean``; ``smooth1``, ``smooth2`` when a
  command appears twice), ``{n}`` the step's number (1, 2, ...);
- ``{ext}`` the output's extension: ``[output] format``, else the input's, or the
  step's ``suffix`` (``png`` for ``render``).

Files found under an input *folder* keep their sub-folder below the output
folder (``scans/a/x.obj`` -> ``out/a/x.clean.obj``); files given by name or glob
go to the output folder itself.  Two inputs that would write the same output
are an error found before anything runs.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import ParameterError
from .job import Job
from .jobtext import find_line

__all__ = ["Input", "discover", "output_names"]

_GLOB_CHARS = set("*?[")


@dataclass(frozen=True)
class Input:
    """One input mesh of a job.

    Attributes
    ----------
    path : Path
        Absolute path of the mesh.
    key : str
        What the manifest records it under: relative to the job's folder
        when inside it (POSIX separators), else absolute.
    reldir : str
        The sub-folder of the output folder its outputs go to ("" for the
        folder itself).
    """

    path: Path
    key: str
    reldir: str

    def stat(self) -> dict:
        """Return the size and modification time: what resume compares to trust a record.

        Returns
        -------
        dict
            ``size`` (bytes) and ``mtime_ns``.

        Raises
        ------
        OSError
            When the file is gone.
        """
        st = self.path.stat()
        return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _key(path: Path, base: Path) -> str:
    try:
        return path.relative_to(base).as_posix()
    except ValueError:
        return path.as_posix()


def discover(job: Job) -> list[Input]:
    """Find the job's input files, in a stable order (sorted within each ``paths`` entry).

    Parameters
    ----------
    job : Job

    Returns
    -------
    list of Input
        Each file once, in the order of ``job.input_paths``.

    Raises
    ------
    ParameterError
        When an entry names a missing file or folder, a glob matches nothing, no
        input is found at all, or two inputs would write the same output.
    """
    line = find_line(job.lines.get("_text", ""), "input", "paths")
    where = f"{job.path}:{line}: [input]" if line else f"{job.path}: [input]"
    out_root = job.output_folder
    found: dict[Path, Input] = {}

    def add(p: Path, reldir: str) -> None:
        p = p.resolve()
        if out_root == p or out_root in p.parents:
            return  # never feed the batch its own outputs
        found.setdefault(p, Input(path=p, key=_key(p, job.base), reldir=reldir))

    for entry in job.input_paths:
        target = Path(entry) if os.path.isabs(entry) else job.base / entry
        if _GLOB_CHARS & set(entry):
            hits = sorted(Path(h) for h in glob.glob(str(target), recursive=job.recursive))
            hits = [h for h in hits if h.is_file()]
            if not hits:
                raise ParameterError(f"{where}: '{entry}' matches no file")
            for h in hits:
                add(h, "")
        elif target.is_dir():
            walker = target.rglob("*") if job.recursive else target.glob("*")
            for h in sorted(walker):
                if (h.is_file() and h.suffix.lower() in job.extensions
                        and not h.name.startswith(".")):
                    add(h, h.parent.relative_to(target).as_posix().strip("."))
        elif target.is_file():
            add(target, "")
        else:
            raise ParameterError(f"{where}: '{entry}' does not exist (paths are relative to "
                                 f"{job.base})")
    inputs = list(found.values())
    if not inputs:
        raise ParameterError(
            f"{where}: no input mesh found (extensions {', '.join(job.extensions)})")
    _check_collisions(job, inputs)
    return inputs


def output_names(job: Job, inp: Input) -> list[str | None]:
    """Name, per step, the output file relative to the output folder.

    Parameters
    ----------
    job : Job
    inp : Input

    Returns
    -------
    list of (str or None)
        One per step of ``job``; None where the step writes no file.
    """
    names: list[str | None] = []
    mesh_ext = job.format or inp.path.suffix.lower().lstrip(".") or "ply"
    for s in job.steps:
        if not s.writes_output:
            names.append(None)
            continue
        ext = s.suffix or mesh_ext
        name = job.pattern.format(stem=inp.path.stem, name=inp.path.name, step=s.label,
                                  n=s.number, ext=ext)
        names.append(f"{inp.reldir}/{name}" if inp.reldir else name)
    return names


def _check_collisions(job: Job, inputs: list[Input]) -> None:
    line = find_line(job.lines.get("_text", ""), "output", "pattern")
    where = f"{job.path}:{line}: [output]" if line else f"{job.path}: [output]"
    owner: dict[str, str] = {}
    input_paths = {i.path for i in inputs}
    for inp in inputs:
        for name in output_names(job, inp):
            if name is None:
                continue
            if (job.output_folder / name).resolve() in input_paths:
                raise ParameterError(f"{where}: {inp.key} would be overwritten by its own output "
                                     f"{name}; choose another folder or pattern")
            if name in owner and owner[name] != inp.key:
                raise ParameterError(
                    f"{where}: {owner[name]} and {inp.key} would both write {name}; "
                    "put {name} (the input's file name) in the pattern")
            owner[name] = inp.key
