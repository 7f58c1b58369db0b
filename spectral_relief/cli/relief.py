"""``spectral-relief relief``: a high relief of a 3D scene."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import click

from .common import emit, json_option
from .relief_options import help_all_option, params_from_options, relief_options

if TYPE_CHECKING:
    from ..relief.params import ReliefParams


@click.command("relief")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Output mesh (.stl, .ply, .obj, .off): the relief surface, or with --base "
                   "the printable solid.")
@relief_options
@click.option("--surface", "surface_out", type=click.Path(dir_okay=False, path_type=str),
              default=None, help="With --base: also write the relief surface here.")
@click.option("--no-repair", is_flag=True, hidden=True,
              help="Use the mesh as loaded (default: repair first).")
@click.option("--render", "render_png", type=click.Path(dir_okay=False, path_type=str),
              default=None, help="Also write a before/after render (PNG).")
@json_option
@click.option("-v", "--verbose", is_flag=True, hidden=True,
              help="Print the full report (every metric); the default is a short summary "
                   "that names this option on its last line.")
@help_all_option
def command(mesh, output, surface_out, no_repair, render_png, as_json, verbose, **opts):
    """Turn the 3D scene MESH into a high relief and write it to OUTPUT.

    The relief faces the viewer along +z of its frame; --view names the side
    the viewer stands on (the same convention in relief, basrelief and
    render). The advanced and spectral-solver options are listed by
    --help-all.
    """
    from ..meshio.io import load, save
    from ..meshio.outputs import IMAGE_EXTS, MESH_EXTS, check_outputs
    from ..meshops.description import check_surface
    from ..meshops.repairing import repair
    from ..relief import high_relief
    from .selfcheck import check_relief

    params = params_from_options(opts)
    # Check the outputs before any work, so nothing is computed for a file
    # that cannot be written.
    check_outputs(("-o", output, MESH_EXTS), ("--surface", surface_out, MESH_EXTS),
                  ("--render", render_png, IMAGE_EXTS))
    src = load(mesh)
    check_surface(src.vertices, src.faces, name=mesh)
    repair_report = None
    if not no_repair:
        src, rep = repair(src)
        repair_report = rep.as_dict()
    memory_guard(mesh, src.n_vertices, params)
    show = sys.stderr.isatty()
    progress = (lambda stage: click.echo(f"relief: {stage} ...", err=True)) if show else None
    res = high_relief(src.vertices, src.faces, params=params, progress=progress)
    m = res.metrics
    if "view_auto" in m:
        click.echo(f"relief: view auto -> {m['view']} (least extent along "
                   f"{m['view_auto']['axis']}, the side showing more surface)", err=True)
    clipped = m["visible_clipped"] / max(m["visible_vertices"], 1)
    if clipped > 0.05:
        click.echo(f"relief: warning: the plane (offset {params.plane_offset:g}) cut off "
                   f"{100 * clipped:.0f}% of the visible vertices", err=True)
    main = res.solid if res.solid is not None else res.surface
    check_relief(res.surface.vertices, depth=params.depth, name=mesh,
                 solid_vertices=None if res.solid is None else res.solid.vertices)
    save(main, output)
    if surface_out:
        save(res.surface, surface_out)
    if render_png:
        from ..render import render_mesh, render_sheet, save_png

        before = render_mesh(src.vertices @ res.rotation.T, src.faces, view="front",
                             light="raking:30", size=(640, 480))
        after = render_mesh(res.surface.vertices, res.surface.faces, view="front",
                            light="raking:30", size=(640, 480))
        save_png(render_sheet([before, after], ["input", "relief"], columns=2), render_png)
    report = {"input": mesh, "output": output, "repair": repair_report, **m}
    if as_json or verbose:
        emit(report, as_json=as_json)
    else:
        click.echo("\n".join(summary_lines(report, main.vertices, surface_out)))


def summary_lines(report: dict, V, surface_out: str | None = None) -> list[str]:
    """Format the default output of ``relief``: at most 12 lines.

    The lines give the outputs, size, view, solver, time and key quality
    figures; ``--json``/``--verbose`` give all.

    Parameters
    ----------
    report : dict
        The command's report (as ``--json`` prints it).
    V : (n, 3) float array
        The written mesh's vertices (its size is reported).
    surface_out : str, optional
        The path of the surface written beside a solid.

    Returns
    -------
    list of str
    """
    import numpy as np

    unit = "mm" if report.get("units") == "mm" else "model units"
    size = np.ptp(np.asarray(V), axis=0) if len(V) else np.zeros(3)
    outputs = report["output"] + (f", surface {surface_out}" if surface_out else "")
    view = report.get("view")
    auto = " (auto)" if "view_auto" in report else ""
    nd = report.get("normal_deviation") or {}
    lines = [
        f"relief: {report['input']} -> {outputs}",
        f"size: {size[0]:.4g} x {size[1]:.4g} x {size[2]:.4g} {unit} (x, y, depth)",
        f"view: {view}{auto}",
        ("solver: envelope (the bas relief's compression of the visible envelope)"
         if report.get("method") == "envelope" else
         f"solver: {report.get('solver_choice', report.get('solver'))} (seed), "
         f"{report.get('constraints')} constraints, k = {report.get('attenuation_points')}"),
        f"time: {report.get('total_time', float('nan')):.2f} s, "
        f"peak memory {report.get('peak_memory_mib', float('nan')):.0f} MiB",
        f"depth: {report.get('output_depth_range', float('nan')):.4g} {unit} "
        f"(ratio to the input's {report.get('depth_ratio', float('nan')):.3g})",
        f"visible still visible: {100 * (report.get('visible_still_visible') or 0):.1f} %, "
        f"depth order kept: {100 * (report.get('depth_order_preserved') or 0):.1f} %",
        f"normal deviation: mean {nd.get('mean_deg', float('nan')):.1f} deg, "
        f"p95 {nd.get('p95_deg', float('nan')):.1f} deg",
    ]
    fid = report.get("fidelity")
    if fid:
        lines.append(f"looks like the input: appearance {fid['appearance']:.3f} (shading SSIM, "
                     f"1 = same), roughness gain {fid['roughness_gain']:.2f}, "
                     f"steps gain {fid['steps_gain']:.2f}, needles {fid['needles']}")
    lines += [
        "full report: --verbose or --json",
    ]
    return lines


def memory_guard(name: str, n: int, params: ReliefParams) -> None:
    """Fail before the relief allocates when it would not fit in memory.

    Estimates the run of the solver that will run (``auto`` resolved as the
    session resolves it; the envelope's hidden rebuild as a direct solve) with
    :func:`spectral_relief.operators.memory.estimate_relief` and raises
    :class:`~spectral_relief.errors.MemoryLimitError` (exit 1; in a batch a
    failed record) when it exceeds what the machine, or the batch
    worker's memory limit, leaves.

    Parameters
    ----------
    name : str
        The input, named in the error.
    n : int
        Vertices of the mesh.
    params : ReliefParams

    Raises
    ------
    MemoryLimitError
        When the estimate exceeds the memory left.
    """
    from ..operators.memory import estimate_relief, require
    from ..relief.solver_choice import relief_solver_for
    from ..relief.spectral_solver import basis_kind

    if params.method == "envelope":
        # One factorisation of the hidden block and the stages' arrays
        # (operators.memory: measured up to 8.9M vertices).
        require(estimate_relief(n, solver="envelope"),
                what=f"{name}: relief of {n} vertices (method envelope)",
                hint="decimate the mesh (spectral-relief clean --decimate)")
        return
    solver, _ = relief_solver_for(n, params)
    own = basis_kind(n, params.basis) == "exact"
    spectral = estimate_relief(n, solver="spectral", basis_size=params.basis_size,
                               proxy_vertices=params.proxy_vertices, own_basis=own)
    est = spectral if solver == "spectral" else estimate_relief(n, solver=solver)
    hint = "decimate the mesh (spectral-relief clean --decimate)"
    if solver != "spectral" and spectral < est:
        hint = "use --solver spectral or " + hint
    require(est, what=f"{name}: relief of {n} vertices (solver {solver})", hint=hint)
