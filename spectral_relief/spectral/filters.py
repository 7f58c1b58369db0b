"""Spectral filters: transfer functions on a Laplacian eigenbasis, and smoothing.

A filter multiplies the spectral coefficients ``X = Phi^T M S`` of a
per-vertex signal ``S`` (coordinates, or anything else) by gains
``h(lambda)`` and rebuilds ``Phi h(Lambda) X`` (DESIGN.md section 5).
Frequencies beyond the basis are dropped (gain 0) unless ``keep_residual``
is set, which keeps the part of the signal the basis cannot hold
(gain 1 above ``lambda_k``: right for filters that pass high frequencies,
such as a band-pass used for detail enhancement).

Transfer functions (gain arrays over a basis' eigenvalues):

- :func:`ideal_lowpass` -- keep the first ``m`` pairs (ideal cut).
- :func:`heat_kernel` -- ``exp(-t lambda)``, the heat flow for time ``t``
  (units of area: with the cotangent Laplacian ``t`` scales with the mesh
  size squared).
- :func:`butterworth` -- smooth low-, high- or band-pass of order ``n``:
  ``1 / sqrt(1 + (lambda / high)^(2n))`` times
  ``1 / sqrt(1 + (low / lambda)^(2n))``.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..errors import ParameterError

__all__ = ["ideal_lowpass", "heat_kernel", "butterworth", "apply_filter", "smooth"]


def ideal_lowpass(eigenvalues, m: int) -> np.ndarray:
    """Return gains 1 for the first ``m`` pairs, 0 after.

    Parameters
    ----------
    eigenvalues : (k,) float array
    m : int
        ``1 <= m``; values above ``k`` keep everything.

    Returns
    -------
    (k,) float array

    Raises
    ------
    ParameterError
        When ``m < 1``.
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    if int(m) < 1:
        raise ParameterError(f"lowpass m must be >= 1, got {m}")
    g = np.zeros(lam.size)
    g[: int(m)] = 1.0
    return g


def heat_kernel(eigenvalues, t: float) -> np.ndarray:
    """Return the heat kernel's gains ``exp(-t lambda)``.

    Parameters
    ----------
    eigenvalues : (k,) float array
        Negative values (round-off) count as 0.
    t : float
        The heat time, ``t >= 0``.

    Returns
    -------
    (k,) float array
        In (0, 1].

    Raises
    ------
    ParameterError
        When ``t`` is negative or not finite.
    """
    if not (np.isfinite(t) and t >= 0):
        raise ParameterError(f"heat time t must be >= 0, got {t}")
    lam = np.maximum(np.asarray(eigenvalues, dtype=np.float64), 0.0)
    return np.exp(-t * lam)


def butterworth(eigenvalues, *, low: float | None = None, high: float | None = None,
                order: int = 2) -> np.ndarray:
    """Butterworth-like gains in eigenvalue units.

    Parameters
    ----------
    eigenvalues : (k,) float array
    low : float, optional
        Lower cut-off frequency (eigenvalue); frequencies well below it are removed
        (including the constant, lambda = 0).  None: no lower cut (low-pass).
    high : float, optional
        Upper cut-off; frequencies well above it are removed.  None: high-pass.
    order : int
        Steepness; the gain is 1/sqrt(2) at each cut-off.

    Returns
    -------
    (k,) float array

    Raises
    ------
    ParameterError
        When neither cut-off is given, a cut-off is not > 0, ``low >= high``
        or ``order < 1``.
    """
    if low is None and high is None:
        raise ParameterError("butterworth needs low, high or both")
    if order < 1:
        raise ParameterError(f"order must be >= 1, got {order}")
    for name, v in (("low", low), ("high", high)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ParameterError(f"{name} cut-off must be > 0, got {v}")
    if low is not None and high is not None and low >= high:
        raise ParameterError(f"band-pass needs low < high, got low={low}, high={high}")
    lam = np.maximum(np.asarray(eigenvalues, dtype=np.float64), 0.0)
    g = np.ones(lam.size)
    if high is not None:
        g /= np.sqrt(1.0 + (lam / high) ** (2 * order))
    if low is not None:
        with np.errstate(divide="ignore"):
            r = np.where(lam > 0, low / np.where(lam > 0, lam, 1.0), np.inf)
        g /= np.sqrt(1.0 + r ** (2 * order))
    return g


def apply_filter(basis, signal, gains, *, keep_residual: bool = False) -> np.ndarray:
    """Filter a per-vertex signal on a basis.

    Parameters
    ----------
    basis : SpectralBasis
    signal : (n,) or (n, d) float array
    gains : (j,) float array, j <= k
        Gain per pair (pairs beyond ``j`` get 0).
    keep_residual : bool
        Add back ``S - Phi Phi^T M S``, the part the basis cannot represent.

    Returns
    -------
    (n,) or (n, d) float array
        Vertices outside the eigenproblem (unreferenced, zero mass) keep their
        input value.

    Raises
    ------
    ParameterError
        When ``signal`` does not have ``n`` rows or is not finite, or
        ``gains`` is not a vector of at most ``k`` values.
    """
    S = basis._signal(signal)
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim != 1 or g.size > basis.k:
        raise ParameterError(f"gains must be a vector of at most {basis.k} values, "
                             f"got shape {g.shape}")
    X = basis.project(S)
    j = g.size
    gX = X[:j] * (g[:, None] if X.ndim == 2 else g)
    out = basis.reconstruct(gX)
    if keep_residual:
        out = out + (S - basis.reconstruct(X))
    outside = basis.mass.diagonal() == 0
    if outside.any():
        out[outside] = S[outside]
    return out


def smooth(V, F, *, basis=None, k: int | None = None, lowpass: int | None = None,
           heat: float | None = None, bandpass: tuple[float, float] | None = None,
           order: int = 2, signal=None, keep_residual: bool = False,
           laplacian: str = "cotan", **basis_options) -> np.ndarray:
    """Spectral smoothing of the coordinates (or of any per-vertex signal).

    Exactly one of ``lowpass``, ``heat``, ``bandpass`` selects the filter.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    basis : SpectralBasis, optional
        A basis of this mesh; computed when absent.
    k : int, optional
        Pairs of the computed basis; default ``lowpass`` for the ideal
        low-pass, else 200, at most the number of referenced vertices.
    lowpass : int
        Keep the first ``m`` frequencies.
    heat : float
        Heat-kernel time ``t`` (gain ``exp(-t lambda)``).
    bandpass : (low, high)
        Butterworth band in eigenvalue units; ``None`` for either end leaves
        it open.
    order : int
        Butterworth order.
    signal : (n,) or (n, d) float array, optional
        What to filter; default the coordinates ``V``.
    keep_residual : bool
        See :func:`apply_filter`.
    laplacian : {"cotan", "uniform"}
    **basis_options
        Passed to :func:`~spectral_relief.spectral.basis.compute_basis` (``cache``,
        ``method``, ``backend``, ...).

    Returns
    -------
    (n, 3) or signal-shaped float array

    Raises
    ------
    ParameterError
        When not exactly one filter is given, the basis does not fit the
        mesh, ``lowpass`` exceeds the basis size, or as :func:`apply_filter`.
    MeshError, SolverError
        As :func:`~spectral_relief.spectral.compute.compute_basis`.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.3]])
    >>> F = [[0, 1, 2], [1, 3, 2]]
    >>> bool(np.allclose(smooth(V, F, lowpass=4), V))
    True
    """
    from .compute import compute_basis

    chosen = [name for name, v in (("lowpass", lowpass), ("heat", heat), ("bandpass", bandpass))
              if v is not None]
    if len(chosen) != 1:
        raise ParameterError("give exactly one of lowpass, heat, bandpass "
                             f"(got {chosen or 'none'})")
    V = np.asarray(V, dtype=np.float64)
    n = V.shape[0]
    if basis is None:
        used = int(np.unique(np.asarray(F)).size)  # the eigenproblem leaves out unused vertices
        kk = k if k is not None else (min(int(lowpass), used) if lowpass is not None
                                      else min(used, 200))
        basis = compute_basis(V, F, kk, laplacian=laplacian, **basis_options)
    elif basis.n != n:
        raise ParameterError(f"basis has {basis.n} vertices but the mesh has {n}")
    if lowpass is not None:
        if int(lowpass) > basis.k:
            raise ParameterError(f"lowpass m={lowpass} exceeds the basis size k={basis.k}")
        g = ideal_lowpass(basis.eigenvalues, lowpass)
    elif heat is not None:
        g = heat_kernel(basis.eigenvalues, heat)
    else:
        low, high = cast(tuple[float, float], bandpass)  # the one filter chosen
        g = butterworth(basis.eigenvalues, low=low, high=high, order=order)
    S = V if signal is None else signal
    return apply_filter(basis, S, g, keep_residual=keep_residual)
