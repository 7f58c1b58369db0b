"""``spectral-relief relief``: a high relief of a 3D scene."""

from __future__ import annotations

import sys

import click

from ._common import emit, json_option, parse_vector


def _view(ctx, param, value):
    if value is None or "," not in value:
        return value
    return parse_vector(ctx, param, value)


def _beta(ctx, param, value):
    try:
        vals = tuple(float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter("give a number, or k numbers separated by commas") from None
    return vals[0] if len(vals) == 1 else vals


@click.command("relief")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Output mesh (.stl, .ply, .obj, .off): the relief surface, or with --base "
                   "the printable solid.")
@click.option("--k", type=int, default=64, show_default=True,
              help="Attenuation points (k-means clusters); more flatten more.")
@click.option("--beta", default="0.1", show_default=True, callback=_beta,
              help="Depth scale of the attenuation points (> 0); one value or k values a,b,...")
@click.option("--view", default="front", show_default=True, callback=_view,
              help="View direction: front|back|left|right|top|bottom or X,Y,Z "
                   "(front looks along -z).")
@click.option("--viewpoint", default=None, callback=parse_vector, metavar="X,Y,Z",
              help="Viewer position in the input's coordinates (default: on the view axis, "
                   "2.5 diagonals away).")
@click.option("--vanishing", default=None, callback=parse_vector, metavar="X,Y,Z",
              help="Vanishing point of the forced perspective, in the input's coordinates.")
@click.option("--no-perspective", is_flag=True, help="No forced perspective.")
@click.option("--perspective-strength", type=float, default=0.2, show_default=True,
              help="Without --vanishing: how much the back of the scene shrinks, in (0, 1).")
@click.option("--plane-offset", type=float, default=0.0, show_default=True,
              help="Move the relief plane into the scene, as a fraction of the visible depth "
                   "range, in [0, 1).")
@click.option("--depth", type=float, default=None,
              help="Depth budget (model units; mm with --width).")
@click.option("--width", type=float, default=None, help="Physical width in mm.")
@click.option("--base", type=float, default=None,
              help="Write a printable solid with a backing plate this thick (output units).")
@click.option("--solid-resolution", type=int, default=512, show_default=True,
              help="Grid points on the long side of the solid's top surface.")
@click.option("--surface", "surface_out", type=click.Path(dir_okay=False, path_type=str),
              default=None, help="With --base: also write the relief surface here.")
@click.option("--laplacian", type=click.Choice(["uniform", "cotan"]), default="uniform",
              show_default=True, help="Operator of the differential coordinates.")
@click.option("--constraints", type=click.Choice(["hard", "soft"]), default="hard",
              show_default=True)
@click.option("--weight", type=float, default=10.0, show_default=True,
              help="Weight of soft constraints.")
@click.option("--connect", type=click.Choice(["none", "nearest"]), default="none",
              show_default=True, help="Tie separate parts to their nearest parts.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of k-means.")
@click.option("--backend", type=click.Choice(["auto", "cholmod", "superlu"]), default="auto",
              show_default=True, help="Sparse direct solver.")
@click.option("--solver", type=click.Choice(["full", "reduced"]), default="full",
              show_default=True,
              help="Solve on the full sparse system, or in a truncated spectral basis "
                   "(soft constraints with --weight).")
@click.option("--basis-size", type=int, default=300, show_default=True,
              help="Reduced solver: basis vectors m.")
@click.option("--spectral-compression", type=float, default=0.0, show_default=True,
              help="Reduced solver: flatten the low frequencies of the depth by up to this "
                   "share, in [0, 1]; detail keeps its depth.")
@click.option("--basis", "basis_kind", type=click.Choice(["auto", "exact", "proxy"]),
              default="auto", show_default=True,
              help="Reduced solver: the mesh's own eigenbasis, or one lifted from a decimated "
                   "proxy (auto: exact up to 60,000 vertices).")
@click.option("--proxy-vertices", type=int, default=20000, show_default=True,
              help="Reduced solver: vertices of the proxy.")
@click.option("--proxy-method", type=click.Choice(["clustering", "clustering+quadric", "quadric"]),
              default="clustering", show_default=True,
              help="Reduced solver: decimation of the proxy.")
@click.option("--refine", type=int, default=None,
              help="Reduced solver: cycles of exact patch solves around the attenuation points "
                   "after the basis solve (0: none; default 2 with an exact basis, 0 with a "
                   "proxy basis).")
@click.option("--refine-patch", type=float, default=2.0, show_default=True,
              help="Reduced solver: vertices per refinement patch, in multiples of n / m.")
@click.option("--no-repair", is_flag=True, help="Use the mesh as loaded (default: repair first).")
@click.option("--no-reseat", is_flag=True,
              help="Clip the reconstruction as it is, even where it sinks visible parts behind "
                   "the plane (default: move it forward so no visible vertex is lost).")
@click.option("--render", "render_png", type=click.Path(dir_okay=False, path_type=str),
              default=None, help="Also write a before/after render (PNG).")
@json_option
def command(mesh, output, k, beta, view, viewpoint, vanishing, no_perspective,
            perspective_strength, plane_offset, depth, width, base, solid_resolution,
            surface_out, laplacian, constraints, weight, connect, seed, backend, solver,
            basis_size, spectral_compression, basis_kind, proxy_vertices, proxy_method,
            refine, refine_patch, no_repair, no_reseat, render_png, as_json):
    """Turn the 3D scene MESH into a high relief and write it to OUTPUT."""
    from ..cleanup import repair
    from ..io import _format_of, load, save
    from ..outputs import IMAGE_EXTS, MESH_EXTS, check_outputs
    from ..selfcheck import check_relief
    from ..relief import ReliefParams, high_relief
    from pathlib import Path

    params = ReliefParams(
        k=k, beta=beta, view=view, viewpoint=viewpoint, perspective=not no_perspective,
        vanishing=vanishing, perspective_strength=perspective_strength,
        plane_offset=plane_offset, depth=depth, width=width, base=base, laplacian=laplacian,
        constraints=constraints, weight=weight, connect=connect, seed=seed,
        solid_resolution=solid_resolution, backend=backend, solver=solver,
        basis_size=basis_size, spectral_compression=spectral_compression, basis=basis_kind,
        proxy_vertices=proxy_vertices, proxy_method=proxy_method, refine=refine,
        refine_patch=refine_patch, reseat=not no_reseat).validate()
    # Check the outputs' formats before any work, so nothing is written on bad input.
    check_outputs(("-o", output, MESH_EXTS), ("--surface", surface_out, MESH_EXTS),
                  ("--render", render_png, IMAGE_EXTS))
    _format_of(Path(output))
    if surface_out:
        _format_of(Path(surface_out))
    src = load(mesh)
    repair_report = None
    if not no_repair:
        src, rep = repair(src)
        repair_report = rep.as_dict()
    show = sys.stderr.isatty()
    progress = (lambda stage: click.echo(f"relief: {stage} ...", err=True)) if show else None
    res = high_relief(src.vertices, src.faces, params=params, progress=progress)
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
    report = {"input": mesh, "output": output, "repair": repair_report, **res.metrics}
    emit(report, as_json=as_json)
