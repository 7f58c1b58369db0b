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
import scipy.sparse as sp

from .errors import MeshError, ParameterError, SolverError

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
    "poisson_matrix",
    "poisson_solve",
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
# Poisson problem on a mask
# ---------------------------------------------------------------------------

def _grid_edges(mask: np.ndarray):
    """Index map of mask pixels and the inside-mask edge lists."""
    idx = np.full(mask.shape, -1, dtype=np.int64)
    n = int(np.count_nonzero(mask))
    idx[mask] = np.arange(n)
    a = np.concatenate([idx[:, :-1][mask[:, :-1] & mask[:, 1:]],
                        idx[:-1, :][mask[:-1, :] & mask[1:, :]]])
    b = np.concatenate([idx[:, 1:][mask[:, :-1] & mask[:, 1:]],
                        idx[1:, :][mask[:-1, :] & mask[1:, :]]])
    return idx, n, a, b


def poisson_matrix(mask: np.ndarray) -> sp.csr_matrix:
    """The 5-point Laplacian on the mask pixels, background held at 0.

    Row p: ``deg(p) h_p - sum_{q in mask} h_q``, where ``deg(p)`` counts the
    pixel's neighbours inside the image (background ones included, as known
    zeros; the image border is a free, Neumann boundary).  Unknowns are the
    mask pixels in row-major order.  Symmetric positive definite when the
    mask has a background neighbour in each 4-connected component.
    """
    mask = np.asarray(mask, dtype=bool)
    H, W = mask.shape
    n = int(np.count_nonzero(mask))
    # int32 indices while they fit: half the memory traffic of the build and of
    # every product with the matrix.
    it = np.int32 if 5 * n < 2**31 - 1 else np.int64
    idx = np.full((H + 2, W + 2), -1, dtype=it)
    idx[1:-1, 1:-1][mask] = np.arange(n, dtype=it)
    deg = np.full((H, W), 4.0)
    deg[0, :] -= 1
    deg[-1, :] -= 1
    deg[:, 0] -= 1
    deg[:, -1] -= 1
    # Built directly in CSR: the five stencil slots in increasing column order
    # (up, left, centre, right, down), so no COO sort is needed.
    cols = np.empty((n, 5), dtype=it)
    cols[:, 0] = idx[:-2, 1:-1][mask]
    cols[:, 1] = idx[1:-1, :-2][mask]
    cols[:, 2] = np.arange(n, dtype=it)
    cols[:, 3] = idx[1:-1, 2:][mask]
    cols[:, 4] = idx[2:, 1:-1][mask]
    keep = cols >= 0
    counts = keep.view(np.int8).sum(axis=1, dtype=it)
    indptr = np.zeros(n + 1, dtype=it)
    np.cumsum(counts, out=indptr[1:])
    indices = cols[keep]
    del cols
    # Off-diagonals are -1; the diagonal sits after the kept up/left slots.
    data = np.full(indices.size, -1.0)
    data[indptr[:-1] + keep[:, 0] + keep[:, 1]] = deg[mask]
    return sp.csr_matrix((data, indices, indptr), shape=(n, n))


def _divergence_rhs(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Right-hand side ``b = -div g`` of the normal equations, per pixel.

    From minimising ``sum (h[j+1] - h[j] - gx[j])^2`` (and likewise in y):
    ``b[j] = gx[j-1] - gx[j] + gy[i-1] - gy[i]``.
    """
    H, W = gy.shape[0] + 1, gx.shape[1] + 1
    b = np.zeros((H, W))
    b[:, 1:] += gx
    b[:, :-1] -= gx
    b[1:, :] += gy
    b[:-1, :] -= gy
    return b


def _parents_1d(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation from the points 0, 2, 4, ... to all n points of a line.

    Returns, per fine point, two coarse parents and their weights (the second
    weight is 0 where the point coincides with a coarse one, and a trailing
    odd point copies the last coarse value).
    """
    nc = (n + 1) // 2
    i = np.arange(n)
    p0 = i // 2
    odd = (i % 2 == 1) & (p0 + 1 < nc)
    p1 = np.where(odd, p0 + 1, p0)
    w0 = np.where(odd, 0.5, 1.0)
    w1 = np.where(odd, 0.5, 0.0)
    return p0, p1, w0, w1


def _interpolation(act: np.ndarray, coarse_act: np.ndarray) -> sp.csr_matrix:
    """Bilinear interpolation from the active coarse points to the active fine points.

    Built directly in CSR (rows: fine active points in row-major order; each
    row's up to four parents come in increasing column order), which is
    several times faster than a Kronecker product followed by row and column
    selection on 4 M points.
    """
    H, W = act.shape
    r0, r1, rw0, rw1 = _parents_1d(H)
    c0, c1, cw0, cw1 = _parents_1d(W)
    n = int(np.count_nonzero(act))
    nc = int(np.count_nonzero(coarse_act))
    it = np.int32 if 4 * n < 2**31 - 1 else np.int64
    cidx = np.full(coarse_act.shape, -1, dtype=it)
    cidx[coarse_act] = np.arange(nc, dtype=it)
    cols = np.empty((n, 4), dtype=it)
    # Weights are 1, 1/2, 1/4: exact in float32, the precision of the V-cycle.
    vals = np.empty((n, 4), dtype=np.float32)
    # Row and column takes on the whole grid, then one boolean selection per
    # parent slot: much cheaper than 2D fancy indexing per active point.
    for k, (pr, pc, wr, wc) in enumerate(((r0, c0, rw0, cw0), (r0, c1, rw0, cw1),
                                          (r1, c0, rw1, cw0), (r1, c1, rw1, cw1))):
        cols[:, k] = cidx.take(pr, axis=0).take(pc, axis=1)[act]
        vals[:, k] = np.multiply.outer(wr.astype(np.float32), wc.astype(np.float32))[act]
    keep = (cols >= 0) & (vals > 0)
    indptr = np.zeros(n + 1, dtype=it)
    np.cumsum(keep.view(np.int8).sum(axis=1, dtype=it), out=indptr[1:])
    return sp.csr_matrix((vals[keep], cols[keep], indptr), shape=(n, nc))


def _matvec(A: sp.csr_matrix, x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = A @ x`` into a preallocated buffer.

    Fresh 10-30 MB arrays are slow to touch here (DESIGN.md section 11), and a
    V-cycle makes a dozen per level; scipy's kernel accumulates into ``out``.
    """
    out.fill(0)
    try:
        from scipy.sparse import _sparsetools

        _sparsetools.csr_matvec(A.shape[0], A.shape[1], A.indptr, A.indices, A.data, x, out)
    except (ImportError, AttributeError, TypeError, ValueError):  # private API moved
        out[...] = A @ x
    return out


class _Level:
    __slots__ = ("A", "wd", "P", "R", "x", "r", "t", "b")


class _Multigrid:
    """Galerkin geometric multigrid on a masked grid, used as a CG preconditioner.

    Caches the hierarchy: per level the operator, its damped inverse diagonal,
    the interpolation to the finer level and work buffers; the coarsest level
    is factorised.  The V-cycle runs in float32 (a preconditioner needs no
    more, and it halves the memory traffic that bounds it).  A coarse point is
    kept when its own fine point (the one it is injected into) is active,
    which keeps every interpolation of full column rank and every coarse
    operator positive definite.
    """

    def __init__(self, A: sp.csr_matrix, mask: np.ndarray, *, coarse_size: int = 3000,
                 max_levels: int = 14):
        self.levels: list[_Level] = []
        act = mask
        k = 0
        dt = np.float32
        A = A.astype(dt)
        while True:
            lev = _Level()
            n = A.shape[0]
            dinv = 1.0 / A.diagonal()
            # The fine 5-point operator has rho(D^-1 A) < 2 (Gershgorin, sharp);
            # coarse Galerkin operators get a power-iteration estimate.
            rho = 2.0 if k == 0 else _jacobi_radius(A, dinv)
            lev.wd = (4.0 / (3.0 * rho) * dinv).astype(dt)
            lev.A = A
            lev.P = lev.R = None
            lev.x, lev.r, lev.t, lev.b = (np.zeros(n, dt) for _ in range(4))
            self.levels.append(lev)
            if n <= coarse_size or len(self.levels) >= max_levels or min(act.shape) < 3:
                break
            coarse_act = act[::2, ::2]
            # The whole hierarchy is built in float32, the precision of the cycle.
            P = _interpolation(act, coarse_act)
            lev.P = P
            lev.R = P.T.tocsr()
            A = (lev.R @ (A @ P)).tocsr()
            act = coarse_act
            k += 1
        from scipy.linalg import cho_factor

        self._coarse = cho_factor(self.levels[-1].A.toarray().astype(np.float64), lower=True,
                                  check_finite=False)

    def _cycle(self, k: int) -> np.ndarray:
        """One V-cycle on level k for the right-hand side in ``levels[k].b``."""
        from scipy.linalg import cho_solve

        lev = self.levels[k]
        if k == len(self.levels) - 1:
            lev.x[...] = cho_solve(self._coarse, lev.b.astype(np.float64), check_finite=False)
            return lev.x
        A, wd, x, r, t, b = lev.A, lev.wd, lev.x, lev.r, lev.t, lev.b
        # Two damped-Jacobi sweeps before and after: the cycle is symmetric, as CG needs.
        np.multiply(wd, b, out=x)
        # pre-smoothing, second sweep
        np.subtract(b, _matvec(A, x, t), out=r)
        r *= wd
        x += r
        # coarse-grid correction
        np.subtract(b, _matvec(A, x, t), out=r)
        _matvec(lev.R, r, self.levels[k + 1].b)
        x += _matvec(lev.P, self._cycle(k + 1), t)
        # post-smoothing
        for _ in range(2):
            np.subtract(b, _matvec(A, x, t), out=r)
            r *= wd
            x += r
        return x

    def __call__(self, b: np.ndarray) -> np.ndarray:
        self.levels[0].b[...] = b
        return self._cycle(0).astype(np.float64)


def _jacobi_radius(A: sp.csr_matrix, dinv: np.ndarray, iters: int = 12) -> float:
    """Spectral radius of ``D^-1 A`` by power iteration (seeded), with a safety margin."""
    rng = np.random.default_rng(0)
    x = rng.random(A.shape[0])
    lam = 1.0
    for _ in range(iters):
        y = dinv * (A @ x)
        lam = float(np.linalg.norm(y) / max(np.linalg.norm(x), 1e-300))
        x = y / max(np.linalg.norm(y), 1e-300)
    return 1.05 * lam


def _dct_neumann_solve(b: np.ndarray) -> np.ndarray:
    """Solve the image-wide Neumann Poisson problem ``L h = b`` (mean of h = 0).

    The DCT-II diagonalises the path-graph Laplacian, so the 2D grid Laplacian
    with free borders is diagonal in the 2D DCT basis.
    """
    from scipy.fft import dctn, idctn

    H, W = b.shape
    lam = (2 - 2 * np.cos(np.pi * np.arange(H) / H))[:, None] + \
          (2 - 2 * np.cos(np.pi * np.arange(W) / W))[None, :]
    c = dctn(b, type=2, norm="ortho")
    lam[0, 0] = 1.0
    c /= lam
    c[0, 0] = 0.0  # the constant is free; choose mean 0
    return idctn(c, type=2, norm="ortho")


def poisson_solve(mask: np.ndarray, b: np.ndarray, *, method: str = "auto",
                  tol: float = 1e-10, maxiter: int = 500) -> tuple[np.ndarray, dict]:
    """Solve the masked Poisson problem ``A h = b`` (:func:`poisson_matrix`).

    Parameters
    ----------
    mask : (H, W) bool array
    b : (H, W) float array
        Right-hand side per pixel (only mask pixels are used).
    method : {"auto", "multigrid", "direct"}
        ``"multigrid"``/``"auto"``: multigrid-preconditioned CG to relative
        residual ``tol``; ``"direct"``: CHOLMOD if available, else SuperLU in
        symmetric mode.  A mask that covers the whole image (pure Neumann
        problem, h defined up to a constant) is solved by DCT with mean 0.
    tol : float
    maxiter : int

    Returns
    -------
    h : (H, W) float array
        Solution on the mask, 0 on the background.
    info : dict
        ``solver``, ``iterations``, ``residual`` (relative), ``time_s``.

    Raises
    ------
    SolverError
        When CG does not reach ``tol`` (``partial`` holds the last iterate).
    """
    from threadpoolctl import threadpool_limits

    # The work is memory-bound sparse kernels and a small dense factorisation:
    # BLAS threads only fight here (the coarsest 1023 x 1023 Cholesky took 3.1 s
    # with default threads while other jobs shared the 2 cores).
    with threadpool_limits(limits=1, user_api="blas"):
        return _poisson_solve(mask, b, method=method, tol=tol, maxiter=maxiter)


def _poisson_solve(mask, b, *, method, tol, maxiter):
    t0 = time.perf_counter()
    mask = np.asarray(mask, dtype=bool)
    out = np.zeros(mask.shape)
    n = int(mask.sum())
    if n == 0:
        return out, dict(solver="none", iterations=0, residual=0.0, time_s=0.0)
    if n == mask.size:
        h = _dct_neumann_solve(np.where(mask, b, 0.0))
        A = poisson_matrix(mask)
        res = _rel_residual(A, h.ravel(), b.ravel() - b.mean())
        return h, dict(solver="dct", iterations=1, residual=res, time_s=time.perf_counter() - t0)
    # Crop to the mask's bounding box plus one pixel: the rest is background.
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, mask.shape[0])
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, mask.shape[1])
    # The crop is exact: a crop edge that is not an image edge is a row or
    # column of background, so no mask pixel loses a neighbour to it.
    m = mask[r0:r1, c0:c1]
    A = poisson_matrix(m)
    rhs = b[r0:r1, c0:c1][m]
    if method == "direct":
        x, name = _direct_solve(A, rhs), "direct"
        iters = 1
    elif method in ("auto", "multigrid"):
        x, iters = _mg_cg(A, m, rhs, tol=tol, maxiter=maxiter)
        name = "multigrid-cg"
    else:
        raise ParameterError(f"method must be 'auto', 'multigrid' or 'direct', got {method!r}")
    res = _rel_residual(A, x, rhs)
    sub = np.zeros(m.shape)
    sub[m] = x
    out[r0:r1, c0:c1] = sub
    if method != "direct" and not res <= 10 * tol:
        raise SolverError(f"Poisson solve did not converge: relative residual {res:.2e} "
                          f"after {iters} iterations (tolerance {tol:.1e})", partial=out)
    return out, dict(solver=name, iterations=iters, residual=res, time_s=time.perf_counter() - t0)


def _rel_residual(A, x, b) -> float:
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(A @ x - b) / nb) if nb > 0 else float(np.linalg.norm(A @ x))


def _mg_cg(A, mask, b, *, tol, maxiter):
    """Preconditioned conjugate gradients with one multigrid V-cycle per iteration."""
    nb = float(np.linalg.norm(b))
    if nb == 0:
        return np.zeros_like(b), 0
    mg = _Multigrid(A, mask)
    x = np.zeros_like(b)
    r = b.copy()
    z = mg(r)
    p = z.copy()
    Ap = np.empty_like(b)
    rz = float(r @ z)
    it = 0
    for it in range(1, maxiter + 1):
        _matvec(A, p, Ap)
        step = rz / float(p @ Ap)
        # In place: fresh 30 MB temporaries per step cost more than the arithmetic.
        x += step * p
        r -= step * Ap
        if np.linalg.norm(r) <= tol * nb:
            break
        z = mg(r)
        rz_new = float(r @ z)
        p *= rz_new / rz
        p += z
        rz = rz_new
    return x, it


def _direct_solve(A, b):
    """Sparse Cholesky through the project's backends (CHOLMOD, else SuperLU)."""
    try:
        from .solve import factorize
    except ImportError:  # pragma: no cover - solve.py is part of the package
        factorize = None
    if factorize is not None:
        return np.asarray(factorize(A.tocsc()).solve(b)).reshape(-1)
    from scipy.sparse.linalg import splu

    # Symmetric mode with no pivoting (DESIGN.md section 11).
    lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options=dict(SymmetricMode=True))
    return lu.solve(b)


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

    b = _divergence_rhs(gx, gy)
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
