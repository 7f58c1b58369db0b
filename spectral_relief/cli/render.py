"""``spectral-relief render``: a mesh rendered offscreen to a PNG (or a sheet of views)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import emit, json_option, parse_vector


def _size(ctx, param, value):
    try:
        w, h = (int(x) for x in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("give WIDTHxHEIGHT, e.g. 800x600") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise click.BadParameter("each side must be between 16 and 8192 px")
    return w, h


def _view(text: str):
    """Parse one view: a name stays a name, x,y,z becomes a vector."""
    if "," in text:
        return parse_vector(None, None, text)
    return text


def _split_views(text: str) -> list[str]:
    # Views are separated by ';' or ',' — but x,y,z vectors contain commas, so
    # with ',' only names are allowed; vectors in a sheet use ';'.
    parts = text.split(";") if ";" in text else text.split(",")
    return [p.strip() for p in parts if p.strip()]


def _scalars(mesh, spec: str, view):
    """Per-vertex scalars, colour map, symmetric range and label for --color."""
    import numpy as np

    from ..errors import ParameterError
    from ..geometry.camera import eye_direction

    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "none":
        return None
    if kind == "depth":
        # height toward the eye: near is bright
        d = eye_direction(view if not isinstance(view, list) else view[0])
        return mesh.V @ d, "viridis", False, "depth"
    if kind == "eigen":
        try:
            k = int(arg)
        except ValueError:
            raise ParameterError(f"--color eigen:K needs an integer K, got {spec!r}") from None
        if not 0 <= k < mesh.n_vertices:
            raise ParameterError(f"--color eigen:{k}: K must be in 0..{mesh.n_vertices - 1}")
        from ..spectral.compute import compute_basis

        basis = compute_basis(mesh.V, mesh.F, k + 1)
        return np.asarray(basis.eigenvectors)[:, k], "coolwarm", True, f"eigenvector {k}"
    if kind == "curvature":
        from ..render import mean_curvature

        H = mean_curvature(mesh.V, mesh.F)
        # robust range: a few boundary or spike vertices must not wash out the map
        lim = float(np.percentile(np.abs(H), 98)) or 1.0
        return np.clip(H, -lim, lim), "coolwarm", True, "mean curvature"
    if kind == "error":
        if not arg:
            raise ParameterError("--color error:REF needs a reference mesh file")
        from ..meshio.io import load
        from ..render import distance_to_mesh

        ref = load(arg)
        return distance_to_mesh(mesh.V, ref.V, ref.F), "viridis", False, "distance"
    raise ParameterError(
        f"unknown --color {spec!r}; use none, depth, curvature, eigen:K or error:REF")


@click.command("render")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output PNG.")
@click.option("--view", default="z", show_default=True,
              help="z, -z, x, -x, y, -y, iso, or a vector x,y,z from the object toward the eye.")
@click.option("--size", default="800x600", show_default=True, callback=_size,
              help="Image size WIDTHxHEIGHT (per view with --sheet).")
@click.option("--light", default="raking:25", show_default=True,
              help="raking:ELEVATION[:AZIMUTH] (grazing light, cast shadows), studio, "
                   "headlight, flat.")
@click.option("--color", "color", default="none", show_default=True,
              help="none, depth, curvature (mean), eigen:K (K-th Laplacian eigenvector) or "
                   "error:REF (distance to a reference mesh).")
@click.option("--colorbar/--no-colorbar", default=True, show_default=True,
              help="Draw a colour bar when --color is not none.")
@click.option("--sheet", default=None,
              help="Several views side by side, e.g. z,x,iso (use ';' between x,y,z vectors).")
@click.option("--projection", type=click.Choice(["orthographic", "perspective"]),
              default="orthographic", show_default=True)
@click.option("--up", default=None, help="Image up direction x,y,z (default +y).")
@json_option
def command(mesh: Path, output: Path, view: str, size, light: str, color: str, colorbar: bool,
            sheet: str | None, projection: str, up: str | None, as_json: bool) -> None:
    """Render MESH offscreen (no display needed) to the PNG file OUTPUT."""
    import time

    from ..meshio.io import load
    from ..meshio.outputs import IMAGE_EXTS, check_output
    from ..render import parse_light, render_mesh, render_sheet, save_png
    from .selfcheck import check_foreground

    t0 = time.perf_counter()
    parse_light(light)  # bad options fail before the mesh is loaded
    check_output(output, IMAGE_EXTS)
    m = load(mesh)
    views = [_view(v) for v in _split_views(sheet)] if sheet else [_view(view)]
    sc = _scalars(m, color, views[0])
    up_vec = parse_vector(None, None, up)
    kwargs = dict(projection=projection, size=size, light=light, up=up_vec)
    if sc is not None:
        from ..render.colormap import scalar_range

        s, cmap, symmetric, label = sc
        lo, hi = scalar_range(s, symmetric=symmetric)
        kwargs.update(scalars=s, cmap=cmap, vmin=lo, vmax=hi, colorbar=colorbar,
                      colorbar_label=label)
    images = []
    for v in views:
        if sc is not None and color.startswith("depth") and len(views) > 1:
            from ..geometry.camera import eye_direction

            kwargs["scalars"] = m.V @ eye_direction(v)
        images.append(render_mesh(m.V, m.F, view=v, **kwargs))
        # an empty image is an error, not a result (each panel: a sheet's titles are not a mesh)
        check_foreground(images[-1], name=f"{mesh} (view {v})")
    if len(images) == 1:
        image = images[0]
    else:
        image = render_sheet(images, [str(v) if isinstance(v, str)
                                      else ",".join(f"{x:g}" for x in v) for v in views])
    save_png(image, output)
    emit({"output": str(output), "mesh": str(mesh), "vertices": m.n_vertices,
          "faces": m.n_faces, "views": [str(v) for v in views],
          "image_size": list(image.shape[1::-1]), "light": light, "color": color,
          "seconds": round(time.perf_counter() - t0, 3)},
         as_json=as_json, title=None)
