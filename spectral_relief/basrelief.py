"""Bas relief by gradient-domain compression (Weyrich et al. 2007; DESIGN.md section 6).

Pipeline: depth map of the scene from the viewpoint (:mod:`spectral_relief.raycast`)
-> height ``h = -depth`` on the object's pixels -> finite-difference gradients on
the pixel edges, as slopes (height difference / pixel size) -> edges steeper than
the silhouette threshold set to 0 -> gradient magnitudes compressed by
``C(x) = log(1 + alpha x) / alpha`` with their directions kept -> optional
unsharp masking of the gradient field -> Poisson reintegration on the mask with
the background held at 0 -> scaling to the requested relief height.

The Poisson solve uses the package's own solver, a multigrid-preconditioned
conjugate gradient (:func:`poisson_solve`): Galerkin coarse grids built from
bilinear interpolation restricted to the mask, damped-Jacobi smoothing, a
direct solve on the coarsest grid.  It needs no optional dependency; on the
2048 x 2048 bunny map (2.3 M unknowns) it took 4.2 s against 18 s for CHOLMOD
and 178 s for plain ``spsolve`` (docs/benchmarks/basrelief.md).  When the
mask covers the whole image (no background) the problem is the pure Neumann
Poisson problem, solved exactly by a discrete cosine transform.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import MeshError, ParameterError
from .grid_poisson import divergence_rhs, poisson_solve

# Below this share of the outline's size a view shows no depth to carve
# (the high relief's rule, spectral_relief.relief.scene.FLAT_TOL).
FLAT_TOL = 1e-6

__all__ = [
    "BasReliefParams",
    "BasReliefResult",
    "bas_relief",
    "bas_relief_from_depth",
    "compress_magnitude",
    "edge_gradients",
]


# ---------------------------------------------------------------------------
# Parameters and result
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BasReliefParams:
    """Parameters of the bas-relief pipeline; the CLI options map one to one.

    Gradients are slopes (height difference over pixel size, dimensionless), so
    ``alpha`` and ``silhouette`` do not depend on the model's units or the
    resolution.

    Attributes
    ----------
    alpha : float, default 4.0
        Strength of the magnitude compression ``log(1 + alpha x) / alpha``,
        >= 0.  0 is no compression; 1-10 is the useful range.
    silhouette : float, default 5.0
        Slope above which an edge is a depth discontinuity and its gradient
        set to 0, > 0 (``inf`` disables it).  5 is a surface at 79 degrees to
        the image plane.
    detail_strength : float, default 0.0
        Unsharp-masking gain on the compressed gradient field, >= 0
        (0 = off; 0.5-3 is the useful range).
    detail_radius : float, default 4.0
        Gaussian radius (sigma) of the unsharp mask, in pixels, > 0.
    height : float, default 5.0
        Relief height (highest point above the lowest), in output units
        (mm for a carving), > 0.
    width : float or None, default 100.0
        Physical size in output units of the longer side of the object's
        outline as seen from the viewer (the high relief's rule); sets the
        output pixel size.  None keeps the model's pixel size (model units).
    view : str or (3,) floats, default "auto"
        The side the viewer stands on (:mod:`spectral_relief.camera`: a view
        vector points from the object toward the eye, in every command);
        ``auto``: the axis of least extent, the side showing more surface.
    up : (3,) tuple or None, default None
        World direction shown upward in the image (None: +y, or -z/+z when
        looking along y).
    resolution : int, default 512
        Pixels on the long side of the depth map, 8-16384.
    projection : {"orthographic", "perspective"}, default "orthographic"
    fov : float, default 30.0
        Perspective only: full angle in degrees under which the scene's
        bounding sphere is seen, in (0, 170).
    margin : float, default 0.02
        Empty border around the object, fraction of the long side, [0, 0.25).
    solver : {"auto", "multigrid", "direct"}, default "auto"
        ``"multigrid"``: multigrid-preconditioned CG (the default for
        ``"auto"``); ``"direct"``: sparse Cholesky (CHOLMOD when
        scikit-sparse is installed, else SuperLU), for checks on small maps.
    solver_tol : float, default 1e-10
        Relative residual at which the iterative solve stops, in (0, 1e-2].
    """

    alpha: float = 4.0
    silhouette: float = 5.0
    detail_strength: float = 0.0
    detail_radius: float = 4.0
    height: float = 5.0
    width: float | None = 100.0
    view: str | tuple = "auto"
    up: tuple | None = None
    resolution: int = 512
    projection: str = "orthographic"
    fov: float = 30.0
    margin: float = 0.02
    solver: str = "auto"
    solver_tol: float = 1e-10

    def __post_init__(self) -> None:
        def bad(name, why):
            raise ParameterError(f"BasReliefParams.{name} = {getattr(self, name)!r}: {why}")

        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            bad("alpha", "must be a finite number >= 0")
        if not (self.silhouette > 0):  # inf allowed
            bad("silhouette", "must be > 0 (inf disables the threshold)")
        if not (math.isfinite(self.detail_strength) and self.detail_strength >= 0):
            bad("detail_strength", "must be >= 0")
        if not (math.isfinite(self.detail_radius) and self.detail_radius > 0):
            bad("detail_radius", "must be > 0 (pixels)")
        if not (math.isfinite(self.height) and self.height > 0):
            bad("height", "must be > 0")
        if self.width is not None and not (math.isfinite(self.width) and self.width > 0):
            bad("width", "must be > 0 or None")
        if not 8 <= int(self.resolution) <= 16384:
            bad("resolution", "must be in [8, 16384]")
        if self.projection not in ("orthographic", "perspective"):
            bad("projection", "must be 'orthographic' or 'perspective'")
        if not 0 < self.fov < 170:
            bad("fov", "must be in (0, 170) degrees")
        if not 0 <= self.margin < 0.25:
            bad("margin", "must be in [0, 0.25)")
        if self.solver not in ("auto", "multigrid", "direct"):
            bad("solver", "must be 'auto', 'multigrid' or 'direct'")
        if not 0 < self.solver_tol <= 1e-2:
            bad("solver_tol", "must be in (0, 1e-2]")


@dataclass(frozen=True)
class BasReliefResult:
    """A bas relief as a heightfield.

    Attributes
    ----------
    height : (H, W) float64 array
        Relief height per pixel in output units, in ``[0, params.height]``;
        the background holds ``background_level`` (0 unless the relief has
        hollows below the background plane).
    mask : (H, W) bool array
        Object pixels.
    pixel_size : float
        Output units per pixel (``params.width / max(H, W)``, or the model's
        pixel size when ``params.width`` is None).
    background_level : float
        Height of the background pixels.
    metrics : dict
        ``input_range`` (model units), ``output_range`` (output units),
        ``range_ratio`` (output over input range, both measured in pixels:
        the depth compression factor), ``silhouette_fraction`` (share of mask pixels with
        an edge clipped by the threshold; the outline against the background
        is not counted), ``normal_deviation_mean_deg``/``_p95_deg`` (inside
        the mask, output rescaled to the input's range, against the
        uncompressed depth map), ``solver``, ``solve_iterations``,
        ``solve_residual``, ``solve_time_s``, ``total_time_s``.
    params : BasReliefParams
    depth_map : DepthMap or None
        The depth map it was made from, when made from a mesh.
    """

    height: np.ndarray
    mask: np.ndarray
    pixel_size: float
    background_level: float
    metrics: dict
    params: BasReliefParams
    depth_map: object = field(default=None, repr=False)


# ---------------------------------------------------------------------------
# Gradients
# ---------------------------------------------------------------------------

def edge_gradients(h: np.ndarray, mask: np.ndarray, *, pixel_size: float = 1.0):
    """Forward differences of ``h`` on the pixel edges, as slopes.

    Parameters
    ----------
    h : (H, W) float array
    mask : (H, W) bool array
    pixel_size : float

    Returns
    -------
    gx : (H, W - 1) float array
        ``(h[:, j+1] - h[:, j]) / pixel_size``; 0 where the edge is not
        inside the mask.
    gy : (H - 1, W) float array
        ``(h[i+1] - h[i]) / pixel_size`` (rows grow downward); 0 outside.
    vx, vy : bool arrays of the same shapes
        Edges with both pixels in the mask.
    """
    vx = mask[:, 1:] & mask[:, :-1]
    vy = mask[1:, :] & mask[:-1, :]
    with np.errstate(invalid="ignore", over="ignore"):
        gx = np.where(vx, (h[:, 1:] - h[:, :-1]) / pixel_size, 0.0)
        gy = np.where(vy, (h[1:, :] - h[:-1, :]) / pixel_size, 0.0)
    return gx, gy, vx, vy


def compress_magnitude(x: np.ndarray, alpha: float) -> np.ndarray:
    """``log(1 + alpha x) / alpha`` for ``x >= 0`` (the identity when alpha is 0).

    Applied to gradient *magnitudes* only: on signed values it is asymmetric
    and undefined below ``-1/alpha``.
    """
    x = np.asarray(x, dtype=np.float64)
    if alpha == 0:
        return x.copy()
    return np.log1p(alpha * x) / alpha


def _neighbour_mean(g: np.ndarray, valid: np.ndarray, shape_other: tuple[int, int],
                    axis: int) -> np.ndarray:
    """Mean of the (up to four) perpendicular edges around each edge of the other family.

    For ``axis=1`` (``g`` = vertical edges ``gy``, ``(H-1, W)``) the result is
    on the horizontal edges ``(H, W-1)``; for ``axis=0`` the roles swap.  Only
    valid edges count; edges with no valid neighbour get 0.
    """
    gv = np.where(valid, g, 0.0)
    w = valid.astype(np.float64)
    if axis == 1:  # vertical edges -> horizontal edge (i, j+1/2)
        pad_g = np.pad(gv, ((1, 1), (0, 0)))
        pad_w = np.pad(w, ((1, 1), (0, 0)))
        s = pad_g[:-1, :-1] + pad_g[:-1, 1:] + pad_g[1:, :-1] + pad_g[1:, 1:]
        c = pad_w[:-1, :-1] + pad_w[:-1, 1:] + pad_w[1:, :-1] + pad_w[1:, 1:]
    else:          # horizontal edges -> vertical edge (i+1/2, j)
        pad_g = np.pad(gv, ((0, 0), (1, 1)))
        pad_w = np.pad(w, ((0, 0), (1, 1)))
        s = pad_g[:-1, :-1] + pad_g[1:, :-1] + pad_g[:-1, 1:] + pad_g[1:, 1:]
        c = pad_w[:-1, :-1] + pad_w[1:, :-1] + pad_w[:-1, 1:] + pad_w[1:, 1:]
    return np.divide(s, c, out=np.zeros(shape_other), where=c > 0)


def _compress_field(gx, gy, vx, vy, alpha: float):
    """Compress the gradient magnitude on every edge, keeping its direction.

    Each edge carries one component of the gradient; the other component is
    the mean of the four perpendicular edges around it (the usual staggered
    grid interpolation), so a constant gradient field stays constant, and
    integrable, up to the image and mask borders.
    """
    if alpha == 0:
        return gx, gy
    oy = _neighbour_mean(gy, vy, gx.shape, axis=1)  # y component at horizontal edges
    ox = _neighbour_mean(gx, vx, gy.shape, axis=0)  # x component at vertical edges
    mx = np.hypot(gx, oy)
    my = np.hypot(gy, ox)
    with np.errstate(invalid="ignore", divide="ignore"):
        fx = np.where(mx > 0, compress_magnitude(mx, alpha) / mx, 1.0)
        fy = np.where(my > 0, compress_magnitude(my, alpha) / my, 1.0)
    return gx * fx, gy * fy


def _unsharp(g: np.ndarray, valid: np.ndarray, *, strength: float, radius: float) -> np.ndarray:
    """``g + strength (g - blur(g))`` with a Gaussian blur normalised over valid edges.

    Normalised convolution keeps the zero gradients of the background and of
    clipped silhouettes from bleeding into the detail.
    """
    from scipy.ndimage import gaussian_filter

    w = valid.astype(np.float64)
    num = gaussian_filter(g * w, radius, mode="constant")
    den = gaussian_filter(w, radius, mode="constant")
    blur = np.divide(num, den, out=np.zeros_like(num), where=den > 1e-12)
    return np.where(valid, g + strength * (g - blur), 0.0)


# ---------------------------------------------------------------------------
# Pipeline
# ---------------------------------------------------------------------------

def _normals(h: np.ndarray, mask: np.ndarray, pixel_size: float):
    gx, gy, vx, vy = edge_gradients(h, mask, pixel_size=pixel_size)
    ok = np.zeros(mask.shape, bool)
    ok[:-1, :-1] = vx[:-1, :] & vy[:, :-1]
    nx = -gx[:-1, :][ok[:-1, :-1]]
    ny = -gy[:, :-1][ok[:-1, :-1]]
    N = np.stack([nx, ny, np.ones_like(nx)], axis=1)
    return N / np.linalg.norm(N, axis=1, keepdims=True), ok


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
    SolverError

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
    gx, gy, vx, vy = edge_gradients(h_in, mask, pixel_size=pixel_size)
    # Silhouettes: edges steeper than the threshold become flat steps.
    cx = vx & (np.abs(gx) > params.silhouette)
    cy = vy & (np.abs(gy) > params.silhouette)
    gx = np.where(cx, 0.0, gx)
    gy = np.where(cy, 0.0, gy)
    clipped_px = np.zeros(mask.shape, bool)
    clipped_px[:, :-1] |= cx
    clipped_px[:-1, :] |= cy
    silhouette_fraction = float(np.count_nonzero(clipped_px & mask) / np.count_nonzero(mask))

    # Magnitude compression, directions kept (Weyrich et al. 2007, sec. 4).
    gx, gy = _compress_field(gx, gy, vx & ~cx, vy & ~cy, params.alpha)

    if params.detail_strength > 0:
        gx = _unsharp(gx, vx & ~cx, strength=params.detail_strength, radius=params.detail_radius)
        gy = _unsharp(gy, vy & ~cy, strength=params.detail_strength, radius=params.detail_radius)

    b = divergence_rhs(gx, gy)
    method = "multigrid" if params.solver == "auto" else params.solver
    h, info = poisson_solve(mask, b, method=method, tol=params.solver_tol)
    # h is in pixel units (slopes times pixels).

    if mask.all():
        h = h - h.min()
    lo = min(0.0, float(h[mask].min()))
    span = float(h[mask].max()) - lo
    out_pixel = params.width / outline_pixels if params.width is not None else pixel_size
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
        n_in, ok = _normals(h_in, mask, pixel_size)
        rescaled = out * (in_range / out_range)
        n_out, _ = _normals(rescaled, mask, pixel_size)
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
    F : (m, 3) int array
    params : BasReliefParams, optional

    Returns
    -------
    BasReliefResult
        With ``depth_map`` set and ``metrics["depth_map_time_s"]``.

    Raises
    ------
    MeshError, ParameterError, RenderError, SolverError

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [.5, .5, .5]], float)
    >>> F = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    >>> res = bas_relief(V, F, params=BasReliefParams(resolution=32, height=1.0))
    >>> res.height.shape, round(float(res.height.max()), 6)
    ((32, 32), 1.0)
    """
    from .raycast import depth_map

    params = params or BasReliefParams()
    t0 = time.perf_counter()
    view = params.view
    if isinstance(view, str) and view.strip().lower() == "auto":
        from ._validate import check_mesh_arrays
        from .relief.scene import auto_view

        view, _ = auto_view(*check_mesh_arrays(V, F))
    dm = depth_map(V, F, view=view, up=params.up, resolution=params.resolution,
                   projection=params.projection, fov=params.fov, margin=params.margin)
    t_dm = time.perf_counter() - t0
    res = bas_relief_from_depth(dm.depth, dm.mask, params=params, pixel_size=dm.pixel_size)
    res.metrics["depth_map_time_s"] = t_dm
    res.metrics["model_pixel_size"] = dm.pixel_size
    res.metrics["view"] = view if isinstance(view, str) else [float(x) for x in view]
    return replace(res, depth_map=dm)
