"""A batch step: one ``[[step]]`` table of a job, checked against its sub-command.

Every key of a step is checked against the command's declared click
parameters and types before anything runs, and becomes command-line words:
booleans become flags (``ascii = true`` -> ``--ascii``; ``--x/--no-x``
options take either name), lists become repeated options for ``multiple``
options, consecutive values for ``nargs`` > 1 and one comma-joined word
otherwise.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Callable, NoReturn

from .jobtext import find_line

__all__ = ["Step", "StepParser", "label_steps"]


class StepParser:
    """The step half of the job parser.

    ``self.fail``, ``self.typed`` and ``self.text`` come from
    :mod:`spectral_relief.batch.job`'s parser, which derives from this.
    """

    text: str
    #: ``typed(table, key, value, types, what)``: ``value`` when it is one of
    #: ``types`` (bool only when listed), else :meth:`fail`.
    typed: Callable[..., Any]

    def fail(self, table: str | None, key: str | None, message: str,
             index: int = 0) -> NoReturn:
        """Raise the job file's error for ``key`` of ``table`` (the subclass's).

        Parameters
        ----------
        table : str or None
            The table (``"step"`` for ``[[step]]``), None for the top level.
        key : str or None
            The key, None for the table itself.
        message : str
            What is wrong and how to fix it.
        index : int, default 0
            Which ``[[step]]`` (0-based).

        Raises
        ------
        ParameterError
            Always, naming the file and line (in the job parser).
        """
        raise NotImplementedError

    def step(self, i: int, raw: Any) -> Step:
        """Check one ``[[step]]`` table against its command's options.

        Parameters
        ----------
        i : int
            Index of the step (0-based).
        raw : Any
            The table as read from TOML.

        Returns
        -------
        Step
            With the option arguments as command-line words; ``label`` is the
            command name until :func:`label_steps` numbers repeats.

        Raises
        ------
        ParameterError
            An unknown command or option, one the batch sets itself, a
            missing required option, a value of the wrong type, or a command
            that has no ``--json`` report or more than one input.
        """
        if not isinstance(raw, dict):
            self.fail(None, "step", "each step must be a table: write [[step]]")
        line = find_line(self.text, "step", None, i)
        run = raw.get("run")
        if run is None:
            self.fail("step", None,
                      "missing 'run' (the sub-command to run, e.g. run = \"clean\")", i)
        if not isinstance(run, str):
            self.fail("step", "run", f"'run' must be a command name, got {run!r}", i)
        import click

        from ..cli.registry import steps_group

        steps = steps_group()
        ctx = click.Context(steps, info_name="spectral-relief")
        names = steps.list_commands(ctx)
        cmd = steps.get_command(ctx, run)
        if cmd is None:
            close = difflib.get_close_matches(run, names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            self.fail("step", "run", f"no command '{run}'{hint}; commands: {', '.join(names)}", i)
        where = f"({run})"
        arguments = [p for p in cmd.params if isinstance(p, click.Argument)]
        if len(arguments) != 1:
            self.fail("step", "run", f"{where}: the command takes {len(arguments)} arguments; "
                      "a batch step needs a command with one input mesh", i)
        options = [p for p in cmd.params if isinstance(p, click.Option)]
        by_key: dict[str, click.Option] = {}
        output_opt = json_opt = None
        p: click.Option | None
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
            self.fail("step", "run",
                      f"{where}: the command has no --json report, so it cannot be a step", i)
        reserved = {"run", "suffix"}
        suffix = raw.get("suffix")
        if suffix is not None:
            if output_opt is None:
                self.fail("step", "suffix",
                          f"{where}: 'suffix' given but the command writes no file", i)
            suffix = self.typed("step", "suffix", suffix, (str,),
                                "an extension like \"ply\"").lstrip(".").lower()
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
                self.fail("step", None,
                          f"{where}: the command needs option --{p.name.replace('_', '-')}", i)
        if output_opt is not None and suffix is None:
            suffix = _NON_MESH_OUTPUT.get(run)
        return Step(run=run, args=tuple(args), label=run, number=i + 1,
                    writes_output=output_opt is not None, suffix=suffix, line=line)

    def option_args(self, p, key: str, value: Any, i: int, where: str) -> list[str]:
        """Turn one TOML key into command-line words, checked against the option's type.

        Parameters
        ----------
        p : click.Option
            The option the key names.
        key : str
            The key as written in the job file.
        value : Any
            Its TOML value (a list for options that take several values).
        i : int
            Index of the step (0-based).
        where : str
            ``"(command)"``, for messages.

        Returns
        -------
        list of str
            E.g. ``["--k", "50"]``; a flag gives its on or off switch.

        Raises
        ------
        ParameterError
            A value of the wrong type or count, or ``false`` for a flag that
            has no off switch.
        """
        import click

        long = next((o for o in p.opts if o.startswith("--")), p.opts[0])
        if isinstance(value, dict):
            self.fail("step", key, f"{where}: '{key}' must be a value, not a table", i)
        if p.is_flag:
            if not isinstance(value, bool):
                self.fail("step", key,
                          f"{where}: '{key}' is a flag: write {key} = true or false", i)
            if p.secondary_opts:
                # --x/--no-x: the key may name either side; true selects the side named
                named_secondary = (f"--{key}" in p.secondary_opts
                                   or f"--{key.replace('_', '-')}" in p.secondary_opts)
                on, off = ((p.secondary_opts[0], long) if named_secondary
                           else (long, p.secondary_opts[0]))
                return [on if value else off]
            if value:
                return [long]
            if p.default:
                self.fail("step", key,
                          f"{where}: '{key}' is on by default and has no off switch", i)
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
                self.fail("step", key,
                          f"{where}: '{key}' takes {p.nargs} values: write a list of {p.nargs}", i)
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


#: Outputs of these commands are not meshes; the default extension of their -o file.
_NON_MESH_OUTPUT = {"render": "png", "compress": "srz"}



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
        """Whether the step writes a mesh (which the next step then reads)."""
        # no suffix: the output takes the mesh format of the input or [output] format
        return self.writes_output and (self.suffix is None or f".{self.suffix}" in MESH_EXTENSIONS)



def _word(v: Any) -> str:
    """Write a TOML scalar as a command-line word (floats keep their exact value)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)



def label_steps(steps: list[Step]) -> list[Step]:
    """``{step}`` labels: the command name, numbered when a command repeats.

    Parameters
    ----------
    steps : list of Step
        The job's steps, in order.

    Returns
    -------
    list of Step
        New steps with ``label`` set: ``run``, or ``run`` followed by its
        1-based occurrence (``relief1``, ``relief2``) when the command repeats.
    """
    from dataclasses import replace

    seen: dict[str, int] = {}
    total = {s.run: sum(t.run == s.run for t in steps) for s in steps}
    out = []
    for s in steps:
        seen[s.run] = seen.get(s.run, 0) + 1
        label = s.run if total[s.run] == 1 else f"{s.run}{seen[s.run]}"
        out.append(replace(s, label=label))
    return out


MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".off")
