"""The check that an eigenbasis holds *every* eigenvalue below its last one.

Residuals cannot see a missing pair: each returned pair may be exact while a
copy of a repeated eigenvalue is absent.  A single-vector Krylov method
(ARPACK) starts with one direction per eigenspace; further copies of a
repeated eigenvalue enter its basis only through rounding, and it stops once
``k`` Ritz values have converged, whether or not a copy is still on its way.
On the 40,962-vertex icosphere at k = 36, one BLAS thread instead of two
changes that rounding, and one copy of the 5-fold eigenvalue 29.9799 (a part
of the 11-fold l = 5 cluster) is replaced by 41.96.

:func:`complete_pairs` counts the eigenvalues of ``L x = lambda M x`` below a
shift ``s`` just above the last one returned: by Sylvester's law of inertia
the count is the number of negative pivots of an ``L D L^T`` factorisation of
``L - s M`` (:func:`spectral_relief.operators.backends.inertia`), which no
cluster can fool. Its cost grows faster than the eigensolve's (CHOLMOD's
simplicial ``L D L^T`` has no BLAS-3 and runs on one thread, one count per
call; measured: docs/benchmarks/docstring_timings.md), so above
``INERTIA_MAX_N`` vertices a deflated shift-invert probe on the M-orthogonal
complement of the returned vectors, from a fresh random start and with the
eigensolver's factor, looks for an eigenvalue below the last one instead: a
cluster cannot hide from it (one copy is enough to see a miss), only a start
vector exactly orthogonal to the missing eigenvector could. A miss is repaired
by the same deflated solve (the missing pairs are the lowest of the
complement), and the count is taken again; a miss that stays is a
:class:`SolverError`.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError

__all__ = ["complete_pairs", "INERTIA_MAX_N"]

INERTIA_MAX_N = 60_000  # above this the L D L^T count costs more than it is worth (see above)
_ROUNDS = 8  # a repair by single-vector ARPACK can miss copies among the missing, too
_PROBE_TOL = 1e-4


def complete_pairs(L, M, lam: np.ndarray, phi: np.ndarray, *, solve, sigma: float, tol: float,
                   seed: int = 0, count: str = "auto") -> tuple[np.ndarray, np.ndarray, dict]:
    """Check that ``lam`` holds every eigenvalue below ``lam[-1]``; repair a miss.

    Parameters
    ----------
    L, M : (n, n) sparse matrices
        The pencil (``M`` positive definite).
    lam : (k,) float array
        Returned eigenvalues, ascending.
    phi : (n, k) float array
        Their M-orthonormal eigenvectors.
    solve : callable or None
        ``b -> (L - sigma M)^-1 b`` (the eigensolver's factor), for the
        repair; ``None``: a miss is an error.
    sigma : float
        The factor's shift.
    tol : float
        The eigensolver's tolerance; eigenvalues closer than
        ``max(1e-6, 100 tol)`` relative to the last one count as ties (the
        probe: ``1e-4``).
    seed : int
        Seed of the probe's start vector.
    count : {"auto", "inertia", "probe"}
        ``"auto"``: the inertia count up to ``INERTIA_MAX_N`` vertices, else
        the probe.

    Returns
    -------
    lam : (k,) float array
    phi : (n, k) float array
        The lowest ``k`` pairs, repaired if a pair was missing.
    info : dict
        ``check`` ("inertia" or "probe"), ``below`` (the eigenvalue count at
        the shift, inertia only), ``shift``, ``missed`` (pairs the solver
        missed), ``rounds`` and ``seconds``.

    Raises
    ------
    SolverError
        A miss that the repair could not mend, or a count below ``k`` (the
        returned pairs are not distinct eigenpairs).
    """
    t0 = time.perf_counter()
    n, k = phi.shape
    if count == "auto":
        count = "inertia" if n <= INERTIA_MAX_N else "probe"
    info: dict = {"check": count, "missed": 0, "rounds": 0}
    if k >= n:  # every eigenvalue is there
        info["seconds"] = time.perf_counter() - t0
        return lam, phi, info
    scale = max(abs(float(lam[-1])), 10.0 * abs(sigma))
    gap = max(1e-6, 100.0 * tol) * scale
    for rnd in range(_ROUNDS + 1):
        top = float(lam[-1])
        if count == "inertia":
            missing = _inertia_missing(L, M, lam, top, gap, info)
        else:
            missing = None  # unknown until the probe has looked
        if missing == 0:
            break
        if rnd == _ROUNDS or solve is None:
            what = "some" if missing is None else str(missing)
            raise SolverError(f"the eigensolver missed {what} of the lowest {k} eigenpairs and "
                              f"{rnd} repairs did not find them; raise maxiter or use "
                              "method='dense'")
        # Exactly the missing count (the probe: one): asking for more converges
        # copies of the next cluster too, 2-4x the time (the 40k icosphere).
        want = min(n - k - 1, missing or 1)
        if want < 1:
            break
        if count == "probe":
            # The lowest eigenvalue of the complement, roughly: its Ritz value
            # is an upper bound, so one below the last eigenvalue proves a
            # miss.  To 1e-4 it costs about one restart (2.3 s at 164k
            # vertices, 4.6 s to 1e-6 when the cut goes through a cluster),
            # so the probe's resolution is 1e-4: closer copies count as ties.
            mu, _ = _deflated(L, M, phi, 1, solve, sigma, seed + 1 + rnd, tol=_PROBE_TOL)
            if not mu[0] < top - max(gap, _PROBE_TOL * scale):
                break
        mu, psi = _deflated(L, M, phi, want, solve, sigma, seed + 1 + rnd, tol=min(tol, 1e-10))
        new = mu < top - gap  # eigenvalues below the last one that the basis lacks
        if count == "probe" and not new.any():
            break
        if not new.any():
            raise SolverError(f"the eigenvalue count says {missing} of the lowest {k} pairs are "
                              "missing, but a deflated solve found none; use method='dense'")
        info["missed"] += int(new.sum())
        info["rounds"] = rnd + 1
        lam = np.concatenate([lam, mu[new]])
        phi = np.hstack([phi, psi[:, new]])
        order = np.argsort(lam, kind="stable")[:k]
        lam, phi = lam[order], phi[:, order]
    info["seconds"] = time.perf_counter() - t0
    return lam, np.ascontiguousarray(phi), info


def _inertia_missing(L, M, lam, top, gap, info) -> int:
    """Pairs below ``top - gap`` that the basis lacks, from one or two counts."""
    from ..operators.backends import inertia

    k = lam.size
    for key in ("shift_low", "below_low"):  # from an earlier round
        info.pop(key, None)
    s = top + gap
    below = inertia(L - s * M)
    info.update(shift=s, below=below)
    if below == k:
        return 0
    if below < k:
        raise SolverError(f"the basis has {k} eigenvalues up to {top:.6g} but the operator only "
                          f"{below}: the solver returned repeated vectors; use method='dense'")
    # More eigenvalues below s than returned: a tie across the cut (copies of
    # lam[-1] beyond k, not a miss) or a miss; a count below the tie decides.
    s_lo = top - gap
    below_lo = inertia(L - s_lo * M)
    info.update(shift_low=s_lo, below_low=below_lo)
    return max(0, below_lo - int(np.count_nonzero(lam < s_lo)))


def _deflated(L, M, phi, want, solve, sigma, seed, *, tol):
    """Lowest ``want`` pairs on the M-orthogonal complement of ``phi``.

    Shift-invert ARPACK with ``Q (L - sigma M)^-1 Q^T`` (``Q = I - phi phi^T M``):
    the returned vectors sit in its null space, so the largest of what remains
    is the lowest eigenvalue the basis does not hold.
    """
    from scipy.sparse.linalg import LinearOperator, eigsh

    n = phi.shape[0]
    M = sp.csr_matrix(M)
    Mphi = np.asarray(M @ phi)

    def op(b):
        b = np.asarray(b).reshape(-1)
        y = solve(b - Mphi @ (phi.T @ b))
        return y - phi @ (Mphi.T @ y)

    v0 = np.random.default_rng(seed).standard_normal(n)
    v0 -= phi @ (Mphi.T @ v0)
    OPinv = LinearOperator((n, n), matvec=op, dtype=np.float64)
    ncv = min(n - phi.shape[1], max(2 * want + 1, 20))
    mu, psi = eigsh(L, k=want, M=M, sigma=sigma, which="LM", OPinv=OPinv, v0=v0, tol=tol, ncv=ncv)
    order = np.argsort(mu)
    return mu[order], psi[:, order]
