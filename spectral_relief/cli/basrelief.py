"""``spectral-relief basrelief``: a bas relief (Weyrich et al. 2007) as a heightmap or a solid."""

from __future__ import annotations

from pathlib import Path

import click

from .common import emit, json_option, parse_vector, parse_view

_MESH_SUFFIXES = (".stl", ".ply", ".obj")


def _detail(ctx, param, value):
    if value is None:
        return None
    try:
        s, r = (float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter("give STRENGTH,RADIUS, e.g. 1.5,4") from None
    return s, r


def _fidelity(V, F, res, solid) -> dict:
    """Compare the written relief with its input, seen along the view (relief.fidelity).

    The input goes into the depth map's camera frame (x right, y up, z toward
    the viewer); a perspective view is compared orthographically, as the
    viewer of the relief sees it.
    """
    import numpy as np

    from ..relief.fidelity import solid_fidelity

    cam = res.depth_map.camera
    P = np.asarray(V, float) @ np.stack([cam.right, cam.up, -np.asarray(cam.forward)], axis=1)
    return solid_fidelity(P, F, solid.V, solid.F, plate=float(res.background_level))


def _load_depth(path: Path, depth_means: str | None, pixel_size: float | None):
    """Depth (distance from the viewer), mask and pixel size from a .npy or .png file."""
    import numpy as np

    from ..errors import MeshFileError, ParameterError
    from ..geometry.heightfield import read_png16

    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise MeshFileError(f"{path}: not a readable .npy array ({exc})") from exc
        arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim != 2:
            raise ParameterError(f"{path}: a depth image must be 2D, got shape {arr.shape}")
        mask = np.isfinite(arr)
        means = depth_means or "distance"
        size = pixel_size if pixel_size is not None else 1.0
    elif suffix == ".png":
        arr, info = read_png16(path)
        # Black is background, as in heightmaps and most depth sensors' images.
        mask = info["gray"] > 0
        means = depth_means or "height"
        if pixel_size is not None:
            size = pixel_size
        elif info["pixel_size"] is not None:
            size = info["pixel_size"]
        else:
            # No scale recorded: let the gray range span the image's long side.
            size = 1.0 / max(arr.shape)
    else:
        raise ParameterError(f"{path}: --from-depth takes a .png or .npy image")
    depth = np.where(mask, arr if means == "distance" else -arr, np.inf)
    return depth, mask, float(size)


@click.command("basrelief")
@click.argument("mesh", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output: .png (16-bit heightmap) or .stl/.ply/.obj (heightfield mesh).")
@click.option("--from-depth", "from_depth", type=click.Path(dir_okay=False, path_type=Path),
              help="Start from a depth image (.png or .npy) instead of a mesh.")
@click.option("--depth-means", type=click.Choice(["distance", "height"]), default=None,
              help="What --from-depth values are: distance from the viewer (default for .npy) "
                   "or height toward the viewer (default for .png, white = near).")
@click.option("--pixel-size", type=click.FloatRange(min=0, min_open=True), default=None,
              help="--from-depth: pixel size in depth units (default: from the PNG's metadata, "
                   "1 for .npy, else 1 / long side).")
@click.option("--view", default="auto", show_default=True, callback=parse_view,
              help="The side the viewer stands on: auto (the axis of least extent, the side "
                   "showing more surface), front|back|left|right|top|bottom, or X,Y,Z pointing "
                   "from the object toward the eye (as in relief and render).")
@click.option("--up", callback=parse_vector, default=None, help="Image up direction x,y,z.")
@click.option("--resolution", type=click.IntRange(8, 16384), default=512, show_default=True,
              help="Pixels on the long side of the depth map.")
@click.option("--alpha", type=click.FloatRange(min=0), default=4.0, show_default=True,
              help="Gradient compression log(1 + alpha x) / alpha (0 = none).")
@click.option("--silhouette", type=click.FloatRange(min=0, min_open=True), default=5.0,
              show_default=True, help="Slope above which an edge is a depth discontinuity.")
@click.option("--detail", callback=_detail, default=None, metavar="S,R",
              help="Unsharp masking of the gradients: strength S, radius R pixels.")
@click.option("--height", type=click.FloatRange(min=0, min_open=True), default=5.0,
              show_default=True, help="Relief height in output units (mm).")
@click.option("--width", type=click.FloatRange(min=0, min_open=True), default=100.0,
              show_default=True,
              help="Size in output units (mm) of the plate's longer side, margin included "
                   "(the same rule as relief --width, whose plate is the outline).")
@click.option("--base", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Mesh output: backing plate thickness (makes a watertight solid).")
@click.option("--orthographic", "projection", flag_value="orthographic", default=True,
              help="Orthographic camera (default).")
@click.option("--fov", type=click.FloatRange(0, 170, min_open=True, max_open=True), default=None,
              help="Perspective camera seeing the scene's bounding sphere under DEG degrees.")
@click.option("--margin", type=click.FloatRange(0, 0.25, max_open=True), default=0.02,
              show_default=True, help="Empty border around the object, fraction of the long side, "
              "inside the --width plate.")
@click.option("--solver", type=click.Choice(["auto", "multigrid", "direct"]), default="auto",
              show_default=True, help="Poisson solver: multigrid-CG, or sparse Cholesky.")
@click.option("--max-triangles", type=click.IntRange(min=4), default=None,
              help="Mesh output: decimate to at most N triangles (quadric edge collapse).")
@click.option("--render", "render_png", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Also write a raking-light render of the relief (PNG).")
@json_option
def command(mesh, output, from_depth, depth_means, pixel_size, view, up, resolution, alpha,
            silhouette, detail, height, width, base, projection, fov, margin, solver,
            max_triangles, render_png, as_json):
    """Make a bas relief of MESH (or of a depth image) and write it to -o.

    The depth map seen from --view is turned into gradients; steps steeper
    than --silhouette are flattened, the other slopes compressed by --alpha,
    and the field is reintegrated (Poisson) and scaled to --height.  A .png
    output is a 16-bit heightmap with its physical scale in the PNG metadata;
    a mesh output is the heightfield, closed into a solid with --base.
    """
    import time

    import numpy as np

    from ..basrelief import BasReliefParams, bas_relief, bas_relief_from_depth
    from ..errors import ParameterError
    from ..meshio.outputs import check_output

    suffix = output.suffix.lower()
    if suffix != ".png" and suffix not in _MESH_SUFFIXES:
        raise ParameterError(f"{output}: the output must end in .png, .stl, .ply or .obj")
    if (mesh is None) == (from_depth is None):
        raise ParameterError("give either a MESH or --from-depth IMAGE (exactly one)")
    if suffix == ".png" and (base is not None or max_triangles is not None):
        raise ParameterError("--base and --max-triangles apply to mesh outputs (.stl/.ply/.obj)")
    check_output(output, (".png",) + tuple(_MESH_SUFFIXES))
    if render_png:
        check_output(render_png, (".png",), option="--render")
    if fov is not None:
        projection = "perspective"
    params = BasReliefParams(
        alpha=alpha, silhouette=silhouette,
        detail_strength=detail[0] if detail else 0.0,
        detail_radius=detail[1] if detail else 4.0,
        height=height, width=width, view=view, up=up, resolution=resolution,
        projection=projection, fov=fov if fov is not None else 30.0, margin=margin,
        solver=solver)

    t0 = time.perf_counter()
    if from_depth is not None:
        depth, mask, size = _load_depth(from_depth, depth_means, pixel_size)
        res = bas_relief_from_depth(depth, mask, params=params, pixel_size=size)
        source = str(from_depth)
    else:
        from ..meshio.io import load
        from ..meshops.description import check_surface

        m = load(mesh)
        check_surface(m.V, m.F, name=str(mesh))
        res = bas_relief(m.V, m.F, params=params)
        source = str(mesh)

    report: dict = {"input": source, "output": str(output),
              "image": {"rows": res.height.shape[0], "cols": res.height.shape[1],
                        "pixel_size_mm": res.pixel_size,
                        # the plate: pixel centre to pixel centre, what --width sets
                        "size_mm": [(res.height.shape[1] - 1) * res.pixel_size,
                                    (res.height.shape[0] - 1) * res.pixel_size],
                        "height_mm": float(np.ptp(res.height)),
                        "background_mm": res.background_level},
              "metrics": res.metrics}
    if suffix == ".png":
        from ..geometry.heightfield import write_png16

        info = write_png16(output, res.height, pixel_size=res.pixel_size, units="mm")
        report["png"] = {k: info[k] for k in ("pixel_size", "z_scale", "z_offset", "units")}
    else:
        from ..geometry.heightfield import heightfield_mesh
        from ..mesh import Mesh
        from ..meshio.io import save
        from ..meshops import decimate, describe

        V, F = heightfield_mesh(res.height, pixel_size=res.pixel_size, base=base)
        out_mesh = Mesh(V, F, name=str(output))
        faces_before = out_mesh.n_faces
        if max_triangles is not None and out_mesh.n_faces > max_triangles:
            out_mesh = decimate(out_mesh, target_faces=max_triangles)
        save(out_mesh, output)
        if res.depth_map is not None:
            report["fidelity"] = _fidelity(m.V, m.F, res, out_mesh)
        d = describe(out_mesh)
        report["mesh"] = {"vertices": out_mesh.n_vertices, "faces": out_mesh.n_faces,
                          "faces_before_decimation": faces_before,
                          "watertight": bool(d.is_closed and d.is_two_manifold),
                          "boundary_edges": d.boundary_edges, "genus": d.genus,
                          "base_mm": base}
    if render_png is not None:
        from ..geometry.heightfield import heightfield_mesh
        from ..render import render_mesh, save_png

        # At most ~512 samples on the long side: the render's own resolution.
        step = max(1, int(np.ceil(max(res.height.shape) / 512)))
        Vr, Fr = heightfield_mesh(res.height[::step, ::step], pixel_size=res.pixel_size * step)
        save_png(render_mesh(Vr, Fr, view="z", light="raking:25", size=(800, 600)), render_png)
        report["render"] = str(render_png)
    report["time_s"] = time.perf_counter() - t0
    emit(report, as_json=as_json, title=f"basrelief: {source} -> {output}")
