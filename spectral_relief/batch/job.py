"""Job files: parse and validate a batch job (TOML) up front.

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
import hashlib
import json
import re
import string
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from .jobtext import find_line, parse_size
from ..outputs import check_output_folder

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["Job", "Step", "load_job", "parse_job", "parse_size", "MESH_EXTENSIONS",
           "DEFAULT_PATTERN"]

MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".off")
DEFAULT_PATTERN = "{stem}.{step}.{ext}"
#: Outputs of these commands are not meshes; the default extension of their -o file.
_NON_MESH_OUTPUT = {"render": "png", "compress": "srz"}
#: Sub-commands that cannot be a step (the batch itself would recurse).
_NOT_STEPS = {"batch"}
_PLACEHOLDERS = {"stem", "name", "step", "n", "ext"}

_TABLE_KEYS = {
    "input": {"paths", "recursive", "extensions"},
    "output": {"folder", "pattern", "format"},
    "cluster": {"scheduler", "workers", "memory", "retries", "tasks_per_worker",
                "recycle_memory"},
    "report": {"thumbnails", "thumbnail_size"},
}


@dataclass(frozen=True)
class Step:
    """One step of the pipeline: a CLI sub-command and its option arguments.

    ``args`` are the command-line words built from the TOML keys (without the
    input, ``-o OUTPUT`` and ``--json``, which the batch adds); ``label`` is
    what ``{step}`` expands to; ``suffix`` the extension of the step's output
    file (None when the command writes no file).
    """

    run: str
    args: tuple[str, ...]
    label: str
    number: int
    writes_output: bool
    suffix: str | None
    line: int

    @property
    def output_is_mesh(self) -> bool:
        # no suffix: the output takes the mesh format of the input or [output] format
        return self.writes_output and (self.suffix is None or f".{self.suffix}" in MESH_EXTENSIONS)


@dataclass(frozen=True)
class Job:
    """A validated batch job.  Paths are absolute (resolved against the job's folder)."""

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
        """Hash of everything that decides the outputs (steps, naming, format).

        A manifest record made under another signature is not trusted on resume.
        """
        data = {"steps": [[s.run, list(s.args), s.label, s.suffix] for s in self.steps],
                "pattern": self.pattern, "format": self.format, "thumbnails": self.thumbnails,
                "thumbnail_size": list(self.thumbnail_size)}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def line_of(self, table: str, key: str | None = None, index: int = 0) -> int:
        """Line (1-based) of ``key`` in ``[table]`` (the table header when ``key`` is None)."""
        return find_line(self.lines.get("_text", ""), table, key, index)


# ---------------------------------------------------------------------------
# Parsing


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
    """Validate the job given as TOML ``text``; ``path`` names it in errors and
    anchors its relative paths.  See :func:`load_job`."""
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


class _Parser:
    def __init__(self, text: str, path: Path):
        self.text = text
        self.path = path
        self.base = path.resolve().parent

    def fail(self, table: str | None, key: str | None, message: str, index: int = 0):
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
        for k, v in data.items():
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
        if not isinstance(paths, list) or not paths or not all(isinstance(p, str) and p for p in paths):
            self.fail("input", "paths", "'paths' must be a non-empty list of folders, files or globs")
        recursive = self.typed("input", "recursive", inp.get("recursive", False), (bool,), "true or false")
        exts = inp.get("extensions", list(MESH_EXTENSIONS))
        if not isinstance(exts, list) or not all(isinstance(e, str) and e for e in exts):
            self.fail("input", "extensions", "'extensions' must be a list like [\".obj\", \".ply\"]")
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
        pattern = self.typed("output", "pattern", out.get("pattern", DEFAULT_PATTERN), (str,), "a string")
        fmt = out.get("format")
        if fmt is not None:
            fmt = self.typed("output", "format", fmt, (str,), "a mesh extension").lower().lstrip(".")
            if f".{fmt}" not in MESH_EXTENSIONS:
                self.fail("output", "format", f"'format' must be one of "
                          f"{', '.join(e[1:] for e in MESH_EXTENSIONS)}, got {fmt!r}")

        raw_steps = data.get("step")
        if raw_steps is None:
            raise ParameterError(f"{self.path}: the job has no [[step]] (run = \"info\", ...)")
        if not isinstance(raw_steps, list):
            self.fail(None, "step", "'step' must be an array of tables: write [[step]]")
        steps = [self.step(i, s) for i, s in enumerate(raw_steps)]
        steps = _label_steps(steps)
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
                self.fail("cluster", "tasks_per_worker", f"'tasks_per_worker' must be >= 1, got {tpw}")

        rep = data.get("report", {})
        self.check_keys("report", rep)
        thumbs = self.typed("report", "thumbnails", rep.get("thumbnails", True), (bool,), "true or false")
        tsize = rep.get("thumbnail_size", [160, 120])
        if (not isinstance(tsize, list) or len(tsize) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and 16 <= x <= 2048 for x in tsize)):
            self.fail("report", "thumbnail_size", "'thumbnail_size' must be [width, height] in pixels (16-2048)")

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
            self.fail("output", "pattern", "several steps write files: the pattern needs {step} or {n}")

    def step(self, i: int, raw: Any) -> Step:
        if not isinstance(raw, dict):
            self.fail(None, "step", "each step must be a table: write [[step]]")
        line = find_line(self.text, "step", None, i)
        run = raw.get("run")
        if run is None:
            self.fail("step", None, "missing 'run' (the sub-command to run, e.g. run = \"clean\")", i)
        if not isinstance(run, str):
            self.fail("step", "run", f"'run' must be a command name, got {run!r}", i)
        import click
        from ..cli import cli

        ctx = click.Context(cli, info_name="spectral-relief")
        names = [n for n in cli.list_commands(ctx) if n not in _NOT_STEPS]
        cmd = cli.get_command(ctx, run) if run not in _NOT_STEPS else None
        if cmd is None:
            close = difflib.get_close_matches(run, names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            self.fail("step", "run", f"no command '{run}'{hint}; commands: {', '.join(names)}", i)
        where = f"({run})"
        arguments = [p for p in cmd.params if isinstance(p, click.Argument)]
        if len(arguments) != 1:
            self.fail("step", "run", f"{where}: the command takes {len(arguments)} arguments; a batch "
                      "step needs a command with one input mesh", i)
        options = [p for p in cmd.params if isinstance(p, click.Option)]
        by_key: dict[str, click.Option] = {}
        output_opt = json_opt = None
        for p in options:
            if "-o" in p.opts or "--output" in p.opts:
                output_opt = p
            if "--json" in p.opts:
                json_opt = p
            for o in list(p.opts) + list(p.secondary_opts):
                if o.startswith("--"):
                    by_key.setdefault(o[2:], p)
                    by_key.setdefault(o[2:].replace("-", "_"), p)
            if p.name and not any(o.startswith("--") for o in p.opts):
                by_key.setdefault(p.name, p)  # a short-only option (eigen's and compress's -k)
        if json_opt is None:
            self.fail("step", "run", f"{where}: the command has no --json report, so it cannot be a step", i)
        reserved = {"run", "suffix"}
        suffix = raw.get("suffix")
        if suffix is not None:
            if output_opt is None:
                self.fail("step", "suffix", f"{where}: 'suffix' given but the command writes no file", i)
            suffix = self.typed("step", "suffix", suffix, (str,), "an extension like \"ply\"").lstrip(".").lower()
        args: list[str] = []
        given: set[str] = set()
        for key, value in raw.items():
            if key in reserved:
                continue
            p = by_key.get(key)
            if p is None:
                known = sorted(k for k, q in by_key.items() if q not in (output_opt, json_opt)
                               and k.replace("_", "-") == k and not q.hidden and k != "help")
                close = difflib.get_close_matches(key, known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.fail("step", key, f"{where}: unknown option '{key}'{hint}; options: "
                          f"{', '.join(known) or 'none'}", i)
            if p is output_opt or p is json_opt:
                self.fail("step", key, f"{where}: '{key}' is set by the batch (outputs follow "
                          "[output] folder and pattern; reports are always JSON)", i)
            given.add(p.name)
            args += self.option_args(p, key, value, i, where)
        for p in options:
            if p.required and p.name not in given and p is not output_opt:
                self.fail("step", None, f"{where}: the command needs option --{p.name.replace('_', '-')}", i)
        if output_opt is not None and suffix is None:
            suffix = _NON_MESH_OUTPUT.get(run)
        return Step(run=run, args=tuple(args), label=run, number=i + 1,
                    writes_output=output_opt is not None, suffix=suffix, line=line)

    def option_args(self, p, key: str, value: Any, i: int, where: str) -> list[str]:
        """Command-line words for one TOML key, checked against the option's type."""
        import click

        long = next((o for o in p.opts if o.startswith("--")), p.opts[0])
        if isinstance(value, dict):
            self.fail("step", key, f"{where}: '{key}' must be a value, not a table", i)
        if p.is_flag:
            if not isinstance(value, bool):
                self.fail("step", key, f"{where}: '{key}' is a flag: write {key} = true or false", i)
            if p.secondary_opts:
                # --x/--no-x: the key may name either side; true selects the side named
                named_secondary = f"--{key}" in p.secondary_opts or f"--{key.replace('_', '-')}" in p.secondary_opts
                on, off = (p.secondary_opts[0], long) if named_secondary else (long, p.secondary_opts[0])
                return [on if value else off]
            if value:
                return [long]
            if p.default:
                self.fail("step", key, f"{where}: '{key}' is on by default and has no off switch", i)
            return []
        def check(words, shown):
            # the option's own type decides what is valid (paths are checked by the command)
            if isinstance(p.type, (click.Path, click.File)):
                return
            try:
                if isinstance(p.type, click.Tuple):
                    p.type.convert(tuple(words), p, None)
                else:
                    for w in words:
                        p.type.convert(w, p, None)
            except click.BadParameter as exc:
                self.fail("step", key, f"{where}: {key} = {shown!r}: {exc.format_message()}", i)

        def scalar(v) -> str:
            if isinstance(v, (dict, list)):
                self.fail("step", key, f"{where}: '{key}' holds a nested value {v!r}", i)
            return _word(v)

        if p.nargs != 1:
            if not isinstance(value, list) or len(value) != p.nargs:
                self.fail("step", key, f"{where}: '{key}' takes {p.nargs} values: write a list of {p.nargs}", i)
            words = [scalar(v) for v in value]
            check(words, value)
            return [long, *words]
        if isinstance(value, list) and not value:
            self.fail("step", key, f"{where}: '{key}' is an empty list", i)
        if p.multiple:
            out = []
            for v in (value if isinstance(value, list) else [value]):
                w = scalar(v)
                check([w], v)
                out += [long, w]
            return out
        # a single-valued option: a list becomes one comma-separated word
        w = ",".join(scalar(v) for v in value) if isinstance(value, list) else scalar(value)
        check([w], value)
        return [long, w]


def _word(v: Any) -> str:
    """A TOML scalar as a command-line word (floats keep their exact value)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _label_steps(steps: list[Step]) -> list[Step]:
    """``{step}`` labels: the command name, numbered when a command repeats."""
    from dataclasses import replace

    seen: dict[str, int] = {}
    total = {s.run: sum(t.run == s.run for t in steps) for s in steps}
    out = []
    for s in steps:
        seen[s.run] = seen.get(s.run, 0) + 1
        label = s.run if total[s.run] == 1 else f"{s.run}{seen[s.run]}"
        out.append(replace(s, label=label))
    return out
