"""Bas relief by gradient-domain compression (Weyrich et al. 2007; DESIGN.md section 6).

Pipeline: depth map of the scene from the viewpoint (:mod:`spectral_relief.geometry.raycast`)
-> height ``h = -depth`` on the object's pixels -> finite-difference gradients on
the pixel edges, as slopes (height difference / pixel size) -> edges steeper than
the silhouette threshold set to 0 -> gradient magnitudes compressed by
``C(x) = log(1 + alpha x) / alpha`` with their directions kept -> optional
unsharp masking of the gradient field -> Poisson reintegration on the mask with
the background held at 0 -> scaling to the requested relief height.

The Poisson solve uses the package's own solver, a multigrid-preconditioned
conjugate gradient (:func:`poisson_solve`): Galerkin coarse grids built from
bilinear interpolation restricted to the mask, damped-Jacobi smoothing, a
direct solve on the coarsest grid.  It needs no optional dependency and is
faster than CHOLMOD and plain ``spsolve`` on large maps
(docs/benchmarks/basrelief.md; docs/benchmarks/docstring_timings.md).  When the
mask covers the whole image (no background) the problem is the pure Neumann
Poisson problem, solved exactly by a discrete cosine transform.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..errors import MeshError, ParameterError
from .gradients import compressed_gradients, normals
from .params import BasReliefParams, BasReliefResult
from .poisson import divergence_rhs, poisson_solve

# Below this share of the outline's size a view shows no depth to carve
# (the high relief's rule, spectral_relief.relief.scene.FLAT_TOL).
FLAT_TOL = 1e-6

__all__ = ["bas_relief", "bas_relief_from_depth"]


def bas_relief_from_depth(depth, mask=None, *, params: BasReliefParams | None = None,
                          pixel_size: float = 1.0) -> BasReliefResult:
    """Bas relief from a depth image.

    Parameters
    ----------
    depth : (H, W) float array
        Distance from the viewer (larger = farther), in the same units as
        ``pixel_size``.  Values outside the mask are ignored.
    mask : (H, W) bool array, optional
        Object pixels; default: where ``depth`` is finite.
    params : BasReliefParams, optional
        The view-related fields are not used here.
    pixel_size : float
        Size of one pixel in depth units (so that gradients are slopes).

    Returns
    -------
    BasReliefResult

    Raises
    ------
    ParameterError
        Bad shapes, an empty mask, non-finite depth on the mask.
    MeshError
        The scene is flat seen from this view (depth range below ``FLAT_TOL``
        of the outline's size).
    SolverError
        The Poisson solve did not converge (``partial`` holds its last
        iterate).

    Examples
    --------
    >>> import numpy as np
    >>> yy, xx = np.mgrid[:64, :64] / 63.0
    >>> r2 = (xx - .5) ** 2 + (yy - .5) ** 2
    >>> depth = np.where(r2 < .16, 10 - np.sqrt(np.clip(.2 - r2, 0, None)), np.inf)
    >>> res = bas_relief_from_depth(depth, params=BasReliefParams(height=2.0), pixel_size=1 / 63)
    >>> round(float(res.height.max()), 6)
    2.0
    """
    t_start = time.perf_counter()
    params = params or BasReliefParams()
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2 or min(depth.shape) < 2:
        raise ParameterError(f"depth must be a 2D image of at least 2 x 2, got shape {depth.shape}")
    if mask is None:
        mask = np.isfinite(depth)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape:
        raise ParameterError(f"mask shape {mask.shape} differs from depth shape {depth.shape}")
    if not mask.any():
        raise ParameterError("the mask is empty: no object pixel in the depth image")
    if not np.isfinite(depth[mask]).all():
        raise ParameterError("depth has NaN or infinite values inside the mask")
    if not (math.isfinite(pixel_size) and pixel_size > 0):
        raise ParameterError(f"pixel_size must be > 0, got {pixel_size}")

    h_in = np.where(mask, -depth, 0.0)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    outline_pixels = float(max(rows[-1] - rows[0], cols[-1] - cols[0]) + 1)
    seen_range = float(h_in[mask].max() - h_in[mask].min())
    if seen_range <= FLAT_TOL * outline_pixels * pixel_size:
        raise MeshError(
            f"the scene is flat seen from this view: its depth range is {seen_range:.3g}, below "
            f"{FLAT_TOL:g} of its size ({outline_pixels * pixel_size:.6g}); a bas relief would "
            "only magnify rounding: choose a view from the side (--view)")
    # Silhouettes become flat steps; magnitudes compressed, directions kept.
    gx, gy, vx, vy, cx, cy, _, _ = compressed_gradients(
        h_in, mask, pixel_size=pixel_size, alpha=params.alpha, silhouette=params.silhouette,
        detail_strength=params.detail_strength, detail_radius=params.detail_radius)
    clipped_px = np.zeros(mask.shape, bool)
    clipped_px[:, :-1] |= cx
    clipped_px[:-1, :] |= cy
    silhouette_fraction = float(np.count_nonzero(clipped_px & mask) / np.count_nonzero(mask))
    b = divergence_rhs(gx, gy)
    method = "multigrid" if params.solver == "auto" else params.solver
    h, info = poisson_solve(mask, b, method=method, tol=params.solver_tol)
    # h is in pixel units (slopes times pixels).

    if mask.all():
        h = h - h.min()
    lo = min(0.0, float(h[mask].min()))
    span = float(h[mask].max()) - lo
    # --width is the plate's long side, margin included, as for relief (whose
    # plate is its outline): the number a CAM user sizes the stock from.  The
    # heightfield's plate spans the pixel centres, (W - 1) pixels.
    plate_pixels = float(max(mask.shape) - 1)
    out_pixel = params.width / plate_pixels if params.width is not None else pixel_size
    if span > 0:
        scale = params.height / span
    else:
        scale = 0.0
    out = np.where(mask, (h - lo) * scale, -lo * scale)
    background = float(-lo * scale) if not mask.all() else 0.0

    in_range = float(h_in[mask].max() - h_in[mask].min())
    out_range = float(np.ptp(out))
    # Normals: output rescaled to the input's range (so a pure scale would give 0).
    dev_mean = dev_p95 = float("nan")
    if out_range > 0 and in_range > 0:
        n_in, ok = normals(h_in, mask, pixel_size)
        rescaled = out * (in_range / out_range)
        n_out, _ = normals(rescaled, mask, pixel_size)
        if n_in.shape[0]:
            keep = ~clipped_px[:-1, :-1][ok[:-1, :-1]]
            cosang = np.clip(np.einsum("ij,ij->i", n_in, n_out), -1.0, 1.0)
            ang = np.degrees(np.arccos(cosang))[keep]
            if ang.size:
                dev_mean, dev_p95 = float(ang.mean()), float(np.percentile(ang, 95))
    metrics = dict(
        shape=list(mask.shape),
        mask_pixels=int(mask.sum()),
        input_range=in_range,
        output_range=out_range,
        # Depth compression in pixel units, so that model and output units cancel.
        range_ratio=((out_range / out_pixel) / (in_range / pixel_size)) if in_range > 0
        else float("nan"),
        silhouette_fraction=silhouette_fraction,
        height_scale=scale,
        normal_deviation_mean_deg=dev_mean,
        normal_deviation_p95_deg=dev_p95,
        solver=info["solver"],
        solve_iterations=info["iterations"],
        solve_residual=info["residual"],
        solve_time_s=info["time_s"],
        total_time_s=time.perf_counter() - t_start,
    )
    return BasReliefResult(height=out, mask=mask, pixel_size=float(out_pixel),
                           background_level=background, metrics=metrics, params=params)


def bas_relief(V, F, *, params: BasReliefParams | None = None) -> BasReliefResult:
    """Bas relief of the mesh ``(V, F)`` seen along ``params.view``.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex positions, in model units.
    F : (m, 3) int array
        Triangles, indices into ``V``.
    params : BasReliefParams, optional
        Default ``BasReliefParams()``; ``view="auto"`` picks the view with
        :func:`~spectral_relief.geometry.autoview.auto_view`.

    Returns
    -------
    BasReliefResult
        With ``depth_map`` set and ``metrics["depth_map_time_s"]``,
        ``metrics["model_pixel_size"]`` and ``metrics["view"]`` (the view
        used, a name or three floats).

    Raises
    ------
    MeshError
        Invalid mesh arrays, or a scene that is flat from this view.
    ParameterError
        A view or camera setting the depth map rejects.
    RenderError
        The ray casting failed (open3d).
    SolverError
        The Poisson solve did not converge.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [.5, .5, .5]], float)
    >>> F = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    >>> res = bas_relief(V, F, params=BasReliefParams(resolution=32, height=1.0))
    >>> res.height.shape, round(float(res.height.max()), 6)
    ((32, 32), 1.0)
    """
    from ..geometry.depthmap import depth_map

    params = params or BasReliefParams()
    t0 = time.perf_counter()
    view = params.view
    if isinstance(view, str) and view.strip().lower() == "auto":
        from ..geometry.autoview import auto_view
        from ..mesh import check_mesh_arrays

        view, _ = auto_view(*check_mesh_arrays(V, F))
    dm = depth_map(V, F, view=view, up=params.up, resolution=params.resolution,
                   projection=params.projection, fov=params.fov, margin=params.margin)
    t_dm = time.perf_counter() - t0
    res = bas_relief_from_depth(dm.depth, dm.mask, params=params, pixel_size=dm.pixel_size)
    res.metrics["depth_map_time_s"] = t_dm
    res.metrics["model_pixel_size"] = dm.pixel_size
    res.metrics["view"] = view if isinstance(view, str) else [float(x) for x in view]
    return replace(res, depth_map=dm)
