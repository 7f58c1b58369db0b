"""``spectral-relief tune``: live re-solves of a reduced relief, driven from stdin.

The mesh, its visibility and its spectral basis are prepared once
(:class:`spectral_relief.reduced.ReliefSession`); then every line read on
stdin is one set of parameter changes, solved and written, with one JSON line
per solve on stdout.  A line is either ``key=value`` pairs separated by spaces
or a JSON object, e.g.::

    k=32 depth=0.4 spectral_compression=0.5
    {"beta": 0.2, "plane_offset": 0.1, "output": "b.ply"}

Keys are ReliefParams fields a session can change (k, beta, depth,
spectral_compression, plane_offset, weight, seed, width, base,
solid_resolution, detail_scale, connect, pseudo_weight, basis_size, refine,
refine_patch; dashes may replace underscores), plus ``output`` (a path; default: ``--output`` with
``{i}`` replaced by the line's number).  Changes accumulate from line to line.
Blank lines and lines starting with ``#`` are skipped.  A bad line prints a
JSON line with ``"error"`` and the session goes on; the exit status is then 1.
"""

from __future__ import annotations

import json
import sys
import time

import click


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
    """Parameter changes of one input line (``key=value ...`` or a JSON object)."""
    from ..errors import ParameterError

    line = line.strip()
    if line.startswith("{"):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"not a JSON object: {exc}") from None
        if not isinstance(obj, dict):
            raise ParameterError("a JSON line must be an object")
        items = obj.items()
    else:
        items = []
        for tok in line.split():
            if "=" not in tok:
                raise ParameterError(f"expected key=value, got {tok!r}")
            k, v = tok.split("=", 1)
            items.append((k, _value(v)))
    out = {}
    for k, v in items:
        k = str(k).strip().replace("-", "_")
        if isinstance(v, list):
            v = tuple(v)
        out[k] = v
    return out


@click.command("tune")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True,
              help="Output path pattern; {i} is replaced by the solve's number (from 0).")
@click.option("--k", type=int, default=64, show_default=True, help="Starting k.")
@click.option("--view", default="front", show_default=True, help="View direction (fixed).")
@click.option("--no-perspective", is_flag=True, help="No forced perspective (fixed).")
@click.option("--perspective-strength", type=float, default=0.2, show_default=True)
@click.option("--laplacian", type=click.Choice(["uniform", "cotan"]), default="uniform",
              show_default=True)
@click.option("--weight", type=float, default=10.0, show_default=True,
              help="Starting weight of the attenuation rows.")
@click.option("--basis-size", type=int, default=300, show_default=True)
@click.option("--basis", "basis_kind", type=click.Choice(["auto", "exact", "proxy"]),
              default="auto", show_default=True)
@click.option("--proxy-vertices", type=int, default=20000, show_default=True)
@click.option("--proxy-method", type=click.Choice(["clustering", "clustering+quadric", "quadric"]),
              default="clustering", show_default=True)
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Folder caching the exact basis between runs.")
@click.option("--no-repair", is_flag=True, help="Use the mesh as loaded (default: repair first).")
@click.option("--light", is_flag=True,
              help="Skip the costly metrics (residuals, normals, depth order) for faster re-solves.")
def command(mesh, output, k, view, no_perspective, perspective_strength, laplacian, weight,
            basis_size, basis_kind, proxy_vertices, proxy_method, cache_dir, no_repair, light):
    """Prepare MESH once, then solve a reduced relief for every parameter line on stdin."""
    from pathlib import Path

    from ..cleanup import repair
    from ..errors import SpectralReliefError
    from ..io import _format_of, load, save
    from ..outputs import MESH_EXTS, check_output
    from ..reduced import _SESSION_FIELDS, ReliefSession
    from ..relief import ReliefParams
    from ._common import to_jsonable

    params = ReliefParams(k=k, view=view, perspective=not no_perspective,
                          perspective_strength=perspective_strength, laplacian=laplacian,
                          weight=weight, solver="reduced", basis_size=basis_size,
                          basis=basis_kind, proxy_vertices=proxy_vertices,
                          proxy_method=proxy_method).validate()
    check_output(output.replace("{i}", "0"), MESH_EXTS)
    t0 = time.perf_counter()
    src = load(mesh)
    if not no_repair:
        src = repair(src)[0]
    session = ReliefSession(src.vertices, src.faces, params=params, cache=cache_dir)
    click.echo(f"tune: ready in {time.perf_counter() - t0:.2f} s ({session.m} basis vectors on "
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
            bad = sorted(set(changes) - _SESSION_FIELDS)
            if bad:
                raise SpectralReliefError(f"cannot change {', '.join(bad)} in a session; "
                                          f"changeable: {', '.join(sorted(_SESSION_FIELDS))}")
            from dataclasses import replace

            trial = replace(current, **changes)
            t1 = time.perf_counter()
            res = session.solve(trial, metrics=not light)
            t_solve = time.perf_counter() - t1
            current = trial
            _format_of(Path(out))
            t1 = time.perf_counter()
            save(res.solid if res.solid is not None else res.surface, out)
            t_write = time.perf_counter() - t1
            m = res.metrics
            rec.update({"output": out, "changes": changes, "solve_seconds": t_solve,
                        "reduced_solve_seconds": m["reduced"]["solve_seconds"],
                        "write_seconds": t_write,
                        "output_depth_range": m["output_depth_range"],
                        "depth_ratio": m["depth_ratio"],
                        "differential_residual": m["differential_residual"],
                        "normal_deviation": m["normal_deviation"],
                        "visible_kept_fraction": m["visible_kept_fraction"],
                        "depth_compression": m["depth_compression"]})
        except (SpectralReliefError, TypeError) as exc:
            failed += 1
            rec["error"] = str(exc)
        click.echo(json.dumps(to_jsonable(rec)))
        sys.stdout.flush()
        i += 1
    if failed:
        from ..errors import ParameterError

        raise ParameterError(f"{failed} of {i} parameter lines failed (see their JSON lines)")
