"""``spectral-relief clean``: repair and optionally decimate a mesh."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("clean")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Output mesh file (.obj, .ply, .stl, .off).")
@click.option("--decimate", "target_faces", type=click.IntRange(min=1), default=None,
              metavar="FACES", help="Decimate to at most FACES faces (quadric edge collapse).")
@click.option("--ratio", type=click.FloatRange(0, 1, min_open=True), default=None,
              help="Decimate to this fraction of the faces, in (0, 1].")
@click.option("--method", type=click.Choice(["quadric", "clustering"]), default="quadric",
              show_default=True, help="Decimation method (clustering is fast, lower quality).")
@click.option("--min-component", type=click.IntRange(min=0), default=None, metavar="N",
              help="Remove connected components with fewer than N faces.")
@click.option("--close-holes", type=click.IntRange(min=0), default=None, metavar="SIZE",
              help="Close holes with at most SIZE boundary edges.")
@click.option("--ascii", "ascii_", is_flag=True, help="Write PLY/STL as text, not binary.")
@json_option
def command(mesh, output, target_faces, ratio, method, min_component, close_holes, ascii_, as_json):
    """Repair MESH (duplicates, degenerate faces, non-manifold parts), optionally
    decimate it, and write the result to OUTPUT.
    """  # noqa: D205 - the --help text, kept as it reads
    from ..errors import ParameterError
    from ..meshio.io import load, save
    from ..meshio.outputs import MESH_EXTS, check_output
    from ..meshops import decimate, describe, repair

    if target_faces is not None and ratio is not None:
        raise ParameterError("give either --decimate FACES or --ratio R, not both")
    check_output(output, MESH_EXTS)
    src = load(mesh)
    fixed, report = repair(src, min_component=min_component, close_holes=close_holes)
    out = fixed
    decimated = target_faces is not None or ratio is not None
    if decimated:
        out = decimate(fixed, target_faces=target_faces, ratio=ratio, method=method)
        if method == "quadric":
            # Collapses can pinch the surface; a last repair keeps it manifold.
            out, _ = repair(out)
    save(out, output, binary=not ascii_)
    d = describe(out)
    emit({
        "input": mesh, "output": output,
        "repair": report.as_dict(),
        "decimated": decimated,
        "vertices": d.vertices, "faces": d.faces,
        "non_manifold_edges": d.non_manifold_edges,
        "non_manifold_vertices": d.non_manifold_vertices,
        "components": d.components,
    }, as_json=as_json)
