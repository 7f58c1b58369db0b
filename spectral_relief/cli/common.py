"""Helpers shared by the sub-commands: output of reports, common options."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import click
import numpy as np

__all__ = ["emit", "json_option", "to_jsonable", "progress_enabled", "parse_vector", "parse_view"]

json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print the result as JSON on stdout.")


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and dataclasses into JSON types.

    Parameters
    ----------
    obj : Any
        Nested dicts, lists, tuples, dataclasses, numpy arrays and scalars.

    Returns
    -------
    Any
        The same structure in JSON types: dict keys become strings, tuples
        and arrays lists, non-finite floats None.
    """
    from dataclasses import asdict, is_dataclass

    if is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def emit(report: dict, *, as_json: bool, title: str | None = None) -> None:
    """Print ``report`` as JSON (``--json``) or as aligned ``key: value`` lines.

    Parameters
    ----------
    report : dict
        The command's result (converted by :func:`to_jsonable`).
    as_json : bool
        JSON, indented by 2, on stdout; else one aligned line per key, nested
        dicts indented.
    title : str, optional
        A first line, for the text form only.
    """
    data = to_jsonable(report)
    if as_json:
        click.echo(json.dumps(data, indent=2, sort_keys=False))
        return
    if title:
        click.echo(title)
    _print_tree(data, indent=0)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _print_tree(data: Any, indent: int) -> None:
    pad = "  " * indent
    if not isinstance(data, dict):
        click.echo(pad + _fmt(data))
        return
    width = max((len(str(k)) for k in data), default=0)
    for k, v in data.items():
        if isinstance(v, dict):
            click.echo(f"{pad}{k}:")
            _print_tree(v, indent + 1)
        else:
            click.echo(f"{pad}{str(k) + ':':<{width + 1}} {_fmt(v)}")


def progress_enabled() -> bool:
    """Tell whether to show progress bars: they go to stderr, and only when it is a terminal.

    Returns
    -------
    bool
    """
    return sys.stderr.isatty()


def parse_vector(ctx, param, value):
    """Parse ``"x,y,z"`` into a tuple of three floats (a click callback; None stays None).

    Parameters
    ----------
    ctx, param
        The click context and parameter (unused).
    value : str or None

    Returns
    -------
    (float, float, float) or None

    Raises
    ------
    click.BadParameter
        When ``value`` is not three comma-separated numbers.
    """
    if value is None:
        return None
    try:
        v = tuple(float(x) for x in value.split(","))
    except ValueError:
        v = ()
    if len(v) != 3:
        raise click.BadParameter("give three numbers x,y,z")
    return v


def parse_view(ctx, param, value):
    """Parse ``--view`` (a click callback): a name stays a name, ``"x,y,z"`` becomes a vector.

    Parameters
    ----------
    ctx, param
        The click context and parameter.
    value : str or None

    Returns
    -------
    str, (float, float, float) or None

    Raises
    ------
    click.BadParameter
        A vector that is not three numbers.
    """
    if value is None or "," not in value:
        return value
    return parse_vector(ctx, param, value)
