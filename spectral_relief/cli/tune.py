"""``spectral-relief tune``: live re-solves of a relief, driven from stdin.

The mesh, its visibility and the solver's factorisation (or basis) are
prepared once (:class:`spectral_relief.relief.ReliefSession`, the same driver
``relief`` runs, so a line's output equals ``relief`` with the same options);
then every line read on stdin is one set of parameter changes, solved and
written, with one JSON line per solve on stdout.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterable
from typing import Any

import click

from .relief_options import help_all_option, params_from_options, relief_options


def _value(text: str):
    low = text.lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        pass
    if "," in text:
        try:
            return tuple(float(x) for x in text.split(","))
        except ValueError:
            pass
    return text


def parse_line(line: str) -> dict:
    """Parse the parameter changes of one input line (``key=value ...`` or a JSON object).

    Parameters
    ----------
    line : str
        ``key=value`` tokens (values: none/null, true/false, numbers,
        comma-separated numbers, else strings) or one JSON object.

    Returns
    -------
    dict
        Keys with ``-`` turned into ``_``; lists become tuples.

    Raises
    ------
    ParameterError
        When the line is neither.
    """
    from ..errors import ParameterError

    line = line.strip()
    if line.startswith("{"):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"not a JSON object: {exc}") from None
        if not isinstance(obj, dict):
            raise ParameterError("a JSON line must be an object")
        items: Iterable[tuple[Any, Any]] = obj.items()
    else:
        pairs: list[tuple[str, Any]] = []
        for tok in line.split():
            if "=" not in tok:
                raise ParameterError(f"expected key=value, got {tok!r}")
            name, text = tok.split("=", 1)
            pairs.append((name, _value(text)))
        items = pairs
    out = {}
    for k, v in items:
        k = str(k).strip().replace("-", "_")
        if isinstance(v, list):
            v = tuple(v)
        out[k] = v
    return out


def _tune_help() -> str:
    from ..relief.params import SESSION_FIELDS

    keys = ", ".join(sorted(SESSION_FIELDS))
    return f"""Prepare MESH once, then solve a relief for every parameter line on stdin.

\b
Each line is key=value pairs separated by spaces, or a JSON object:
    k=32 depth=0.4 beta=0.2
    {{"plane_offset": 0.1, "output": "b.ply"}}
Each line ADDS to the one before: a key keeps its value until a later line
changes it. Keys (dashes may replace underscores): {keys}; and output (a
path; default: --output with {{i}} replaced by the line's number). Blank lines
and lines starting with # are skipped. A bad line prints a JSON line with
"error" and the session goes on; the exit status is then 1. The other
options (method, view, perspective, laplacian, solver, basis) are fixed for the
session: give them on the command line. With the default solver a line's
surface equals what relief writes with the same options."""


@click.command("tune", help=_tune_help())
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True,
              help="Output path pattern; {i} is replaced by the solve's number (from 0).")
@relief_options
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              hidden=True, help="Spectral solver: folder caching the exact basis between runs.")
@click.option("--no-repair", is_flag=True, hidden=True,
              help="Use the mesh as loaded (default: repair first).")
@click.option("--no-metrics", is_flag=True,
              help="Skip the costly metrics (residuals, normals, depth order, visibility) for "
                   "faster re-solves.")
@click.option("--light", is_flag=True, hidden=True,
              help="Deprecated name of --no-metrics (render's --light is the lighting).")
@help_all_option
def command(mesh, output, cache_dir, no_repair, no_metrics, light, **opts):  # noqa: D103
    # No docstring: the --help text is ``_tune_help()``, given to click.command.
    from dataclasses import replace
    from pathlib import Path

    from ..errors import ParameterError, SpectralReliefError
    from ..meshio.io import format_of, load, save
    from ..meshio.outputs import MESH_EXTS, check_output
    from ..meshops.description import check_surface
    from ..meshops.repairing import repair
    from ..relief import ReliefSession
    from ..relief.params import SESSION_FIELDS
    from .common import to_jsonable

    if light:
        click.echo("tune: --light is deprecated (it skips metrics, it does not light); "
                   "use --no-metrics", err=True)
        no_metrics = True
    params = params_from_options(opts)
    check_output(output.replace("{i}", "0"), MESH_EXTS)
    t0 = time.perf_counter()
    src = load(mesh)
    check_surface(src.vertices, src.faces, name=mesh)
    if not no_repair:
        src = repair(src)[0]
    session = ReliefSession(src.vertices, src.faces, params=params, cache=cache_dir)
    click.echo(f"tune: ready in {time.perf_counter() - t0:.2f} s ({session.solver_choice}, "
               f"{src.n_vertices} vertices); reading parameter lines", err=True)
    current = params
    failed = 0
    i = 0
    for line in sys.stdin:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        rec: dict = {"index": i}
        try:
            changes = parse_line(line)
            out = changes.pop("output", None) or output.replace("{i}", str(i))
            bad = sorted(set(changes) - SESSION_FIELDS)
            if bad:
                raise ParameterError(f"cannot change {', '.join(bad)} in a session; "
                                     f"changeable: {', '.join(sorted(SESSION_FIELDS))}")
            trial = replace(current, **changes)
            format_of(Path(out))
            t1 = time.perf_counter()
            res = session.solve(trial, metrics=not no_metrics)
            t_solve = time.perf_counter() - t1
            current = trial
            t1 = time.perf_counter()
            save(res.solid if res.solid is not None else res.surface, out)
            t_write = time.perf_counter() - t1
            m = res.metrics
            rec.update({"output": out, "changes": changes, "solve_seconds": t_solve,
                        "write_seconds": t_write, "solver": m["solver"],
                        "output_depth_range": m["output_depth_range"],
                        "depth_ratio": m["depth_ratio"],
                        "differential_residual": m["differential_residual"],
                        "normal_deviation": m["normal_deviation"],
                        "visible_still_visible": m["visible_still_visible"],
                        "depth_compression": m["depth_compression"]})
            if "reduced" in m:
                rec["reduced_solve_seconds"] = m["reduced"]["solve_seconds"]
        except (SpectralReliefError, TypeError) as exc:
            failed += 1
            rec["error"] = str(exc)
        click.echo(json.dumps(to_jsonable(rec)))
        sys.stdout.flush()
        i += 1
    if failed:
        # bad parameter lines are bad usage: exit code 2 (README, "Exit codes")
        raise ParameterError(f"{failed} of {i} parameter lines failed (see their JSON lines)")
