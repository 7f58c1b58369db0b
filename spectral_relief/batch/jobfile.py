"""Job files: parse and validate a batch job (TOML) up front, into a :class:`.job.Job`.

A job names its inputs, the pipeline (one or more ``[[step]]`` tables, each
running a sub-command of the CLI with its options by long name), the output
folder and naming pattern, and the cluster to run on::

    [input]
    paths = ["scans/", "extra/*.ply"]   # folders, files or globs
    recursive = true                    # descend into folders (and ** in globs)
    extensions = [".obj", ".ply"]       # for folders; default obj, ply, stl, off

    [output]
    folder = "out/"
    pattern = "{stem}.{step}.{ext}"     # {stem} {name} {step} {n} {ext}
    format = "ply"                      # mesh outputs' extension; default: the input's

    [[step]]
    run = "clean"                       # a sub-command of spectral-relief
    decimate = 0.5                      # its options by long name: --decimate 0.5

    [cluster]                           # optional
    scheduler = "tcp://host:8786"       # absent: a local cluster
    workers = 2                         # local cluster: worker processes
    memory = "4GiB"                     # per worker; a worker above it is restarted
    retries = 2                         # worker losses tolerated per input
    tasks_per_worker = 50               # recycle a worker after this many inputs
    recycle_memory = "3GiB"             # ... or above this resident size (default 60 % of memory)

    [report]                            # optional
    thumbnails = true                   # a thumbnail per mesh (default; false: none)
    thumbnail_size = [160, 120]

Booleans become flags (``ascii = true`` -> ``--ascii``; ``--x/--no-x`` options
take either name), lists become repeated options for ``multiple`` options,
consecutive values for ``nargs`` > 1 and one comma-joined word otherwise.
A step's ``suffix = "png"`` sets the extension of its output file.  Every key
is checked against the command's declared click parameters and types before
anything runs.

Every error names the job file and the line of the offending key, like a
compiler: ``job.toml:7: [[step]] 1 (clean): unknown option 'decimat' ...``.
Paths in the job are relative to the job file's folder.
"""

from __future__ import annotations

import difflib
import re
import string
import sys
from pathlib import Path
from typing import NoReturn

from ..errors import ParameterError
from ..meshio.outputs import check_output_folder
from .job import Job
from .jobtext import find_line, parse_size
from .steps import MESH_EXTENSIONS, Step, StepParser, label_steps

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["load_job", "parse_job", "DEFAULT_PATTERN"]

DEFAULT_PATTERN = "{stem}.{step}.{ext}"
_PLACEHOLDERS = {"stem", "name", "step", "n", "ext"}

_TABLE_KEYS = {
    "input": {"paths", "recursive", "extensions"},
    "output": {"folder", "pattern", "format"},
    "cluster": {"scheduler", "workers", "memory", "retries", "tasks_per_worker",
                "recycle_memory"},
    "report": {"thumbnails", "thumbnail_size"},
}


def load_job(path) -> Job:
    """Read and validate a job file.

    Parameters
    ----------
    path : str or path-like
        The TOML job file.

    Returns
    -------
    Job

    Raises
    ------
    ParameterError
        For a missing file, invalid TOML or an invalid job; the message starts
        with ``FILE:LINE:``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such job file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read the job file ({exc})") from exc
    return parse_job(text, path=path)


def parse_job(text: str, *, path="job.toml") -> Job:
    """Validate the job given as TOML ``text``.

    Parameters
    ----------
    text : str
        The TOML of a job file.
    path : str or path-like, default "job.toml"
        Names the job in errors and anchors its relative paths.

    Returns
    -------
    Job

    Raises
    ------
    ParameterError
        Invalid TOML or an invalid job; the message starts with
        ``FILE:LINE:``.  See :func:`load_job`.
    """
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column \d+\)", msg)
        line = m.group(1) if m else "?"
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
        raise ParameterError(f"{path}:{line}: invalid TOML: {msg}") from None
    return _Parser(text, path).job(data)


class _Parser(StepParser):
    def __init__(self, text: str, path: Path):
        self.text = text
        self.path = path
        self.base = path.resolve().parent

    def fail(self, table: str | None, key: str | None, message: str,
             index: int = 0) -> NoReturn:
        line = find_line(self.text, table, key, index)
        where = f"[[{table}]] {index + 1}" if table == "step" else (f"[{table}]" if table else "")
        prefix = f"{self.path}:{line}: " if line else f"{self.path}: "
        sep = " " if message.startswith("(") else ": "
        raise ParameterError(prefix + (f"{where}{sep}" if where else "") + message)

    def check_keys(self, table: str, data: dict) -> None:
        if not isinstance(data, dict):
            self.fail(None, table, f"'{table}' must be a table, like [{table}]")
        allowed = _TABLE_KEYS[table]
        for k in data:
            if k not in allowed:
                close = difflib.get_close_matches(k, sorted(allowed), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.fail(table, k, f"unknown key '{k}'{hint}; known: {', '.join(sorted(allowed))}")

    def typed(self, table, key, value, types, what):
        if isinstance(value, bool) and bool not in types:
            self.fail(table, key, f"'{key}' must be {what}, got {value!r}")
        if not isinstance(value, types):
            self.fail(table, key, f"'{key}' must be {what}, got {value!r}")
        return value

    def job(self, data: dict) -> Job:
        for k, _v in data.items():
            if k == "step":
                continue
            if k not in _TABLE_KEYS:
                known = sorted(set(_TABLE_KEYS) | {"step"})
                close = difflib.get_close_matches(k, known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                line = find_line(self.text, k, None) or find_line(self.text, None, k)
                raise ParameterError(f"{self.path}:{line}: unknown table '{k}'{hint}; "
                                     f"known: {', '.join(known)}")
        inp = data.get("input")
        if inp is None:
            raise ParameterError(f"{self.path}: the job has no [input] table (paths = [...])")
        self.check_keys("input", inp)
        if "paths" not in inp:
            self.fail("input", None, "missing 'paths' (folders, files or globs)")
        paths = inp["paths"]
        if isinstance(paths, str):
            paths = [paths]
        if (not isinstance(paths, list) or not paths
                or not all(isinstance(p, str) and p for p in paths)):
            self.fail("input", "paths",
                      "'paths' must be a non-empty list of folders, files or globs")
        recursive = self.typed("input", "recursive", inp.get("recursive", False), (bool,),
                               "true or false")
        exts = inp.get("extensions", list(MESH_EXTENSIONS))
        if not isinstance(exts, list) or not all(isinstance(e, str) and e for e in exts):
            self.fail("input", "extensions",
                      "'extensions' must be a list like [\".obj\", \".ply\"]")
        exts = tuple(("." + e.lstrip(".")).lower() for e in exts)

        out = data.get("output")
        if out is None:
            raise ParameterError(f"{self.path}: the job has no [output] table (folder = \"...\")")
        self.check_keys("output", out)
        if "folder" not in out:
            self.fail("output", None, "missing 'folder'")
        folder = self.typed("output", "folder", out["folder"], (str,), "a folder path")
        try:  # before any work: the batch creates the folder, its parent must allow it
            check_output_folder(self.base / folder, option="folder", create=True)
        except ParameterError as exc:
            self.fail("output", "folder", str(exc).removeprefix("folder: "))
        pattern = self.typed("output", "pattern", out.get("pattern", DEFAULT_PATTERN), (str,),
                             "a string")
        fmt = out.get("format")
        if fmt is not None:
            fmt = self.typed("output", "format", fmt, (str,),
                             "a mesh extension").lower().lstrip(".")
            if f".{fmt}" not in MESH_EXTENSIONS:
                self.fail("output", "format", f"'format' must be one of "
                          f"{', '.join(e[1:] for e in MESH_EXTENSIONS)}, got {fmt!r}")

        raw_steps = data.get("step")
        if raw_steps is None:
            raise ParameterError(f"{self.path}: the job has no [[step]] (run = \"info\", ...)")
        if not isinstance(raw_steps, list):
            self.fail(None, "step", "'step' must be an array of tables: write [[step]]")
        steps = [self.step(i, s) for i, s in enumerate(raw_steps)]
        steps = label_steps(steps)
        self.check_pattern(pattern, steps)

        cl = data.get("cluster", {})
        self.check_keys("cluster", cl)
        sched = cl.get("scheduler")
        if sched is not None:
            self.typed("cluster", "scheduler", sched, (str,), "an address like tcp://host:8786")
        workers = cl.get("workers")
        if workers is not None:
            self.typed("cluster", "workers", workers, (int,), "a positive integer")
            if workers < 1:
                self.fail("cluster", "workers", f"'workers' must be >= 1, got {workers}")
        memory = recycle = None
        for key in ("memory", "recycle_memory"):
            if key in cl:
                try:
                    val = parse_size(cl[key])
                except ParameterError as exc:
                    self.fail("cluster", key, str(exc))
                if key == "memory":
                    memory = val
                else:
                    recycle = val
        retries = self.typed("cluster", "retries", cl.get("retries", 2), (int,), "an integer >= 0")
        if retries < 0:
            self.fail("cluster", "retries", f"'retries' must be >= 0, got {retries}")
        tpw = cl.get("tasks_per_worker")
        if tpw is not None:
            self.typed("cluster", "tasks_per_worker", tpw, (int,), "a positive integer")
            if tpw < 1:
                self.fail("cluster", "tasks_per_worker",
                          f"'tasks_per_worker' must be >= 1, got {tpw}")

        rep = data.get("report", {})
        self.check_keys("report", rep)
        thumbs = self.typed("report", "thumbnails", rep.get("thumbnails", True), (bool,),
                            "true or false")
        tsize = rep.get("thumbnail_size", [160, 120])
        if (not isinstance(tsize, list) or len(tsize) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and 16 <= x <= 2048
                           for x in tsize)):
            self.fail("report", "thumbnail_size",
                      "'thumbnail_size' must be [width, height] in pixels (16-2048)")

        return Job(path=self.path.resolve(), base=self.base, input_paths=tuple(paths),
                   recursive=recursive, extensions=exts,
                   output_folder=(self.base / folder).resolve(), pattern=pattern, format=fmt,
                   steps=tuple(steps), scheduler=sched, workers=workers, memory=memory,
                   retries=retries, tasks_per_worker=tpw, recycle_memory=recycle,
                   thumbnails=thumbs, thumbnail_size=(tsize[0], tsize[1]),
                   lines={"_text": self.text})

    def check_pattern(self, pattern: str, steps: list[Step]) -> None:
        try:
            fields = [f for _, f, _, _ in string.Formatter().parse(pattern) if f is not None]
        except ValueError as exc:
            self.fail("output", "pattern", f"bad pattern {pattern!r}: {exc}")
        for f in fields:
            if f not in _PLACEHOLDERS:
                self.fail("output", "pattern", f"unknown placeholder {{{f}}} in {pattern!r}; "
                          f"known: {', '.join('{' + p + '}' for p in sorted(_PLACEHOLDERS))}")
        if "/" in pattern or "\\" in pattern:
            self.fail("output", "pattern", "the pattern names a file, not a path: no '/' in it")
        if not ({"stem", "name"} & set(fields)):
            self.fail("output", "pattern", "the pattern needs {stem} or {name}, or all inputs "
                      "would write the same file")
        if sum(s.writes_output for s in steps) > 1 and not ({"step", "n"} & set(fields)):
            self.fail("output", "pattern",
                      "several steps write files: the pattern needs {step} or {n}")


