"""Self-checks of finished results, made before anything is written (issue 17, case 3).

A result that fails the package's own checks is an error, not a file: the
commands call these functions just before they write.  Each raises with the
measured value in its message.

- :func:`check_eigenpairs`: relative residuals and M-orthonormality.
- :func:`check_foreground`: a rendered image shows something besides its
  background.
- :func:`check_relief`: finite vertices and the depth within the budget.
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError, SolverError

__all__ = ["check_eigenpairs", "check_foreground", "check_relief",
           "MAX_RESIDUAL", "MAX_ORTHONORMALITY_ERROR", "DEPTH_TOLERANCE"]

#: Largest relative residual |L phi - lambda M phi| / |lambda M phi| accepted
#: (the solvers converge to 1e-8..1e-10; 1e-5 leaves room for round-off on
#: badly scaled meshes).
MAX_RESIDUAL = 1e-5
#: Largest entry of |Phi^T M Phi - I| accepted.
MAX_ORTHONORMALITY_ERROR = 1e-6
#: A relief may exceed its depth budget by this share of the budget.
DEPTH_TOLERANCE = 1e-3


def check_eigenpairs(residuals, orthonormality_error: float, *, name: str = "the mesh",
                     max_residual: float = MAX_RESIDUAL,
                     max_orthonormality: float = MAX_ORTHONORMALITY_ERROR) -> None:
    """Raise SolverError unless the eigenpairs pass their residual and orthonormality checks.

    Parameters
    ----------
    residuals : (k,) float array
        Relative residuals of the pairs.
    orthonormality_error : float
        Largest entry of ``|Phi^T M Phi - I|``.
    name : str
        The mesh, for the message.
    max_residual : float
        Largest relative residual accepted.
    max_orthonormality : float
        Largest orthonormality error accepted.

    Raises
    ------
    SolverError
        With the measured values, when a residual is not finite or above
        ``max_residual``, or the orthonormality error above
        ``max_orthonormality``.
    """
    res = np.asarray(residuals, dtype=np.float64)
    worst = float(np.max(res)) if res.size else 0.0
    if res.size and not np.isfinite(res).all():
        worst = float("nan")
    if not np.isfinite(orthonormality_error) or orthonormality_error > max_orthonormality:
        raise SolverError(
            f"{name}: the eigenvectors are not M-orthonormal (error {orthonormality_error:.3g}, "
            f"limit {max_orthonormality:.0e}); the mesh is probably degenerate (coincident "
            "vertices, zero-area faces): run 'spectral-relief clean' on it first")
    if not np.isfinite(worst) or worst > max_residual:
        raise SolverError(
            f"{name}: eigenpair residual {worst:.3g} is above the limit {max_residual:.0e}; "
            "try --method dense or another --sigma, or clean the mesh first")


def check_foreground(image: np.ndarray, *, background=(255, 255, 255), name: str = "the mesh",
                     min_fraction: float = 1e-4) -> float:
    """Raise RenderError unless ``image`` has pixels other than its background.

    Parameters
    ----------
    image : (h, w, 3) or (h, w, 4) uint8 array
        The rendered image.
    background : 3 ints
        The background colour (0-255).
    name : str
        The mesh, for the message.
    min_fraction : float
        Least share of foreground pixels.

    Returns
    -------
    float
        The share of foreground pixels.

    Raises
    ------
    RenderError
        When the share is below ``min_fraction`` (an empty image).
    """
    img = np.asarray(image)
    rgb = img[..., :3].reshape(-1, 3)
    fg = np.any(rgb != np.asarray(background, dtype=rgb.dtype), axis=1)
    frac = float(fg.mean()) if fg.size else 0.0
    if frac < min_fraction:
        raise RenderError(
            f"{name}: the render has no foreground ({int(fg.sum())} of {fg.size} pixels differ "
            "from the background): the mesh shows no area from this view (degenerate or "
            "collapsed geometry?); check it with 'spectral-relief info'")
    return frac


def check_relief(surface_vertices: np.ndarray, *, depth: float | None, solid_vertices=None,
                 name: str = "the relief", tolerance: float = DEPTH_TOLERANCE) -> None:
    """Raise SolverError unless a finished relief is finite and within its depth budget.

    Parameters
    ----------
    surface_vertices : (n, 3) float array
        The relief surface in the relief frame (depth is z, the plane z = 0).
    depth : float or None
        The depth budget in the same units; None: no budget to check.
    solid_vertices : (p, 3) float array, optional
        The printable solid, checked for finite coordinates.
    name : str
        The relief, for the message.
    tolerance : float
        Allowed excess over the budget, as a share of it.

    Raises
    ------
    SolverError
        Non-finite coordinates, an empty surface, or a depth outside
        ``[-tolerance * depth, depth * (1 + tolerance)]`` (the measured range
        in the message).
    """
    V = np.asarray(surface_vertices, dtype=np.float64)
    if V.shape[0] == 0:
        raise SolverError(f"{name}: the relief has no vertices in front of the plane; "
                          "try a larger --depth or --plane-offset 0")
    bad = int(np.count_nonzero(~np.isfinite(V).all(axis=1)))
    if solid_vertices is not None:
        bad += int(np.count_nonzero(~np.isfinite(np.asarray(solid_vertices)).all(axis=1)))
    if bad:
        raise SolverError(f"{name}: {bad} vertices of the result are NaN or infinite; the "
                          "solve failed (degenerate mesh?): run 'spectral-relief clean' first")
    if depth is None:
        return
    z = V[:, 2]
    lo, hi = float(z.min()), float(z.max())
    slack = tolerance * depth
    if lo < -slack or hi > depth + slack:
        raise SolverError(f"{name}: the relief's depth range [{lo:.6g}, {hi:.6g}] is outside "
                          f"the budget [0, {depth:.6g}] (tolerance {tolerance:.0e} of it)")
