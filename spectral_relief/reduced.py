"""Reduced-form relief: the relief solved in a truncated spectral basis (DESIGN.md 5).

The relief is written ``V' = Phi X + R`` with ``Phi`` (n x m) a low-frequency
basis, ``X0 = Phi^T M V`` the coordinates' spectral coefficients and
``R = V - Phi X0`` the detail the basis cannot hold; equivalently
``V' = V + Phi Y`` with ``Y = X - X0``.  The detail ``R`` is kept as it is; the
solve moves only the low frequencies.

Energy
------
The reduced solve minimises the seed's soft energy (the full solver's
``constraints="soft"``) restricted to the subspace, with the attenuation
points as weighted rows:

    E(Y) = |L (V + Phi Y) - delta|^2 + w^2 sum_i |(V + Phi Y)_i - c'_i|^2
           (+ omega^2 sum over pseudo-edges |(V'_i - V'_j) - o_ij|^2),

with ``delta = L V``.  Its normal equations are the m x m system

    (G + w^2 Phi_C^T Phi_C) Y = w^2 Phi_C^T (C' - V_C),   G = (L Phi)^T (L Phi),

which is DESIGN.md's ``(Lambda^2 + w^2 Phi_C^T Phi_C) X = Lambda^2 X0 +
w^2 Phi_C^T (C' - R_C)`` when ``Phi`` holds eigenvectors of ``L`` with ``M = I``
(then ``G = Lambda^2``); here ``G`` is the Galerkin matrix of the relief's own
operator, so the same code serves the uniform or cotangent ``L`` and a basis
that is not ``L``'s eigenbasis (a cotangent basis, or one lifted from a proxy,
:mod:`spectral_relief.prolongation`).  Only depth is solved: the targets keep
the vertices' x and y, so the full solution keeps them exactly too.

**Hard vs soft.** The full solver's default ``constraints="hard"`` fixes the
attenuation points exactly; its response to a moved point is a discrete
harmonic Green's function, with a logarithmic spike at the point that no
low-frequency basis can hold.  The reduced form therefore solves the soft
energy with ``ReliefParams.weight`` and is the same problem as the full solve
with ``constraints="soft"`` and the same weight: with ``m = n`` and no
spectral compression the two agree to round-off (tested to 1e-6).  Against
the hard solve it differs by the spikes' share (see docs/benchmarks/reduced.md).

Refinement
----------
The Galerkin solution is the best in the basis for the energy, not for the
depth: each attenuation point's response has a sharp part no low-frequency
function holds, and the constraint rows, which see it, shift the basis
coefficients to make up for it (on the bunny at m = 300 the Galerkin depth is
1.56 % of the range away from the full solve, the best approximation in the
same basis 0.13 %).  ``ReliefParams.refine`` cycles of a two-level Schwarz
method fix most of it: an exact solve of the full soft system on a patch
around every attenuation point, then the m x m correction
(:meth:`ReliefSession._refine`).

Spectral depth compression
--------------------------
After the solve the depth ``z`` (clamped at the plane) is split, in the basis,
into a smooth base ``b = Phi h(Lambda) Phi^T M z`` with the heat-like filter
``h(lambda) = 1 / (1 + t lambda)``, ``t = (detail_scale * diagonal)^2`` (the
spectral form of :func:`depth_budget.compress_depth`'s implicit smoothing,
truncated to m frequencies), and the detail ``z - b``.  The strength ``s``
scales the base by ``1 - s`` (the curve ``g(lambda) = 1 - s h(lambda)`` on the
coefficients); a depth budget then scales it further by bisection, and only
when even a flat base leaves the detail too deep is the detail scaled.

:class:`ReliefSession` keeps the scene (frame, perspective, visibility), the
basis and its Galerkin matrices and the k-means labels per ``k``; a new set of
(k, beta, depth, compression strength, plane offset, weight) costs an
m x m solve, the products with ``Phi`` and the clip and metrics.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import replace
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .errors import ParameterError, SolverError
from .parts import nearest_component_pairs

__all__ = ["Subspace", "ReducedSystem", "ReliefSession", "spectral_depth_split",
           "heat_gains", "ritz"]


class Subspace:
    """A basis ``Phi = P @ W`` of per-vertex functions on one mesh.

    ``P`` (n x q, sparse) is a prolongation from a coarser mesh
    (:func:`spectral_relief.prolongation.prolongation_matrix`) or None for the
    identity; ``W`` (q x m, dense) holds the coefficients.  ``Phi`` is never
    formed for a lifted basis: products go through ``P`` and ``W``, so memory
    stays O(q m + n).

    Parameters
    ----------
    W : (q, m) float array
    eigenvalues : (m,) float array
        Frequencies of the columns (exact eigenvalues or Ritz values), ascending.
    prolongation : (n, q) sparse matrix, optional
    info : dict, optional
    """

    def __init__(self, W, eigenvalues, *, prolongation=None, info: dict | None = None):
        W = np.asarray(W, dtype=np.float64)
        lam = np.asarray(eigenvalues, dtype=np.float64).reshape(-1)
        if W.ndim != 2 or W.shape[1] != lam.size:
            raise ParameterError(f"W must have shape (q, {lam.size}), got {W.shape}")
        self.W = W
        self.eigenvalues = lam
        self.P = None if prolongation is None else sp.csr_matrix(prolongation, dtype=np.float64)
        if self.P is not None and self.P.shape[1] != W.shape[0]:
            raise ParameterError(f"prolongation has {self.P.shape[1]} columns, W {W.shape[0]} rows")
        self.info = dict(info or {})
        # Sparse coarse matrices P^T K P already formed, by (kind, id(K)):
        # shared by rotations of the same basis (same P).
        self._coarse: dict = {}

    @classmethod
    def from_basis(cls, basis, m: int | None = None) -> "Subspace":
        """The first ``m`` vectors of a :class:`spectral.SpectralBasis`."""
        m = basis.k if m is None else int(m)
        return cls(basis.eigenvectors[:, :m], basis.eigenvalues[:m],
                   info={**basis.info, "kind": "exact"})

    @property
    def n(self) -> int:
        return int(self.W.shape[0] if self.P is None else self.P.shape[0])

    @property
    def m(self) -> int:
        return int(self.W.shape[1])

    def restrict(self, rows) -> "Subspace":
        """The basis on a subset of the vertices (rows of ``Phi``)."""
        rows = np.asarray(rows)
        if self.P is None:
            return Subspace(self.W[rows], self.eigenvalues, info=self.info)
        return Subspace(self.W, self.eigenvalues, prolongation=self.P[rows], info=self.info)

    def rows(self, idx) -> np.ndarray:
        """``Phi[idx]``, (len(idx), m)."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.P is None:
            return self.W[idx]
        return np.asarray(self.P[idx] @ self.W)

    def apply(self, c) -> np.ndarray:
        """``Phi @ c`` for (m,) or (m, d) coefficients."""
        c = np.asarray(c, dtype=np.float64)
        if self.P is None:
            return self.W @ c
        return self.P @ (self.W @ c)

    def apply_t(self, x) -> np.ndarray:
        """``Phi^T @ x`` for an (n,) or (n, d) signal."""
        x = np.asarray(x, dtype=np.float64)
        if self.P is None:
            return self.W.T @ x
        return self.W.T @ (self.P.T @ x)

    def gram(self, K) -> np.ndarray:
        """``Phi^T K Phi`` (m x m) for a sparse (n, n) matrix ``K``."""
        if self.P is None:
            G = self.W.T @ (K @ self.W)
        else:
            Kc = sp.csr_matrix(self.P.T @ (K @ self.P))  # Galerkin coarse operator
            G = self.W.T @ (Kc @ self.W)
        return 0.5 * (G + G.T)

    def normal_gram(self, L) -> np.ndarray:
        """``(L Phi)^T (L Phi)`` (m x m)."""
        if self.P is None:
            LW = L @ self.W
            G = LW.T @ LW
        else:
            key = ("normal", id(L))
            if key not in self._coarse:
                LP = sp.csr_matrix(L @ self.P)
                self._coarse[key] = sp.csr_matrix(LP.T @ LP)
            G = self.W.T @ (self._coarse[key] @ self.W)
        return 0.5 * (G + G.T)

    def rotated(self, Y: np.ndarray, eigenvalues: np.ndarray, **info) -> "Subspace":
        """The basis ``Phi @ Y`` with new frequencies."""
        out = Subspace(self.W @ Y, eigenvalues, prolongation=self.P, info={**self.info, **info})
        out._coarse = self._coarse
        return out

    def __repr__(self) -> str:
        kind = "exact" if self.P is None else f"lifted from {self.P.shape[1]} vertices"
        return f"<Subspace {self.m} vectors on {self.n} vertices, {kind}>"


def ritz(space: Subspace, Lc, M, *, rtol: float = 1e-10) -> Subspace:
    """Rayleigh-Ritz: the M-orthonormal basis of the same span with ``Phi^T Lc Phi`` diagonal.

    Solves the m x m problem ``(Phi^T Lc Phi) y = mu (Phi^T M Phi) y``; the
    columns come out M-orthonormal on this mesh, with the Ritz values ``mu``
    (upper bounds of ``Lc``'s eigenvalues) as their frequencies.  Directions
    the mass Gram matrix cannot tell apart (relative eigenvalue below
    ``rtol``: near-dependent columns, e.g. after restricting to a subset of
    vertices) are dropped, so ``m`` may shrink; ``info["ritz_dropped"]`` says
    how many.
    """
    A = space.gram(Lc)
    B = space.gram(M)
    b, U = np.linalg.eigh(B)
    keep = b > rtol * b.max()
    T = U[:, keep] / np.sqrt(b[keep])
    mu, Z = np.linalg.eigh(T.T @ A @ T)
    return space.rotated(T @ Z, np.maximum(mu, 0.0), ritz_dropped=int(np.count_nonzero(~keep)))


def heat_gains(eigenvalues: np.ndarray, t: float) -> np.ndarray:
    """``h(lambda) = 1 / (1 + t lambda)``: the share of each frequency in the smooth base."""
    return 1.0 / (1.0 + t * np.maximum(np.asarray(eigenvalues, dtype=np.float64), 0.0))


def spectral_depth_split(z: np.ndarray, space: Subspace, mass_diag: np.ndarray,
                         t: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth base and detail of the depth in front of the plane, in the basis.

    Parameters
    ----------
    z : (n,) float array
    space : Subspace
        M-orthonormal (see :func:`ritz`).
    mass_diag : (n,) float array
        The lumped mass.
    t : float
        Smoothing scale (squared length).

    Returns
    -------
    base : (n,) float array
        ``max(Phi h(Lambda) Phi^T M max(z, 0), 0)``.
    detail : (n,) float array
        ``max(z, 0) - base``.
    """
    zp = np.maximum(z, 0.0)
    coef = space.apply_t(mass_diag * zp)
    base = np.maximum(space.apply(heat_gains(space.eigenvalues, t) * coef), 0.0)
    return base, zp - base


def _compress(z: np.ndarray, base: np.ndarray, detail: np.ndarray, strength: float,
              depth: float | None) -> tuple[np.ndarray, dict]:
    """Scale the base by ``1 - strength``, then further (bisection) to meet ``depth``."""
    front = z >= 0
    info = {"applied": False, "base_scale": 1.0, "detail_scale_factor": 1.0,
            "spectral_compression": float(strength)}
    if not front.any():
        return z.copy(), info
    from .depth_budget import fit_base_to_budget

    znew, s, dfac = fit_base_to_budget(z[front], base[front], detail[front], depth,
                                       s_max=1.0 - float(strength))
    if s == 1.0 and dfac == 1.0:
        return z.copy(), info
    out = z.copy()
    out[front] = znew
    info.update(applied=True, base_scale=s, detail_scale_factor=dfac)
    return out, info


class ReducedSystem:
    """The m x m reduced relief problem on one mesh, for any constraints.

    Caches ``G = (L Phi)^T (L Phi)``; a solve forms ``Phi_C`` for the
    constrained rows (c x m), and solves one dense m x m system.

    Parameters
    ----------
    L : (n, n) sparse matrix
        The relief's operator.
    space : Subspace
        On the same n vertices.
    """

    def __init__(self, L, space: Subspace):
        if space.n != L.shape[0]:
            raise ParameterError(f"the basis has {space.n} rows, the operator {L.shape[0]}")
        self.space = space
        self.G = space.normal_gram(L)

    def solve(self, V: np.ndarray, constrained: np.ndarray, targets: np.ndarray, *,
              weight: float, pseudo_edges=None, pseudo_offsets=None,
              pseudo_weight: float = 0.1, return_solver: bool = False):
        """Coefficients ``Y`` (m,) of the depth change: ``z' = V[:, 2] + Phi Y``.

        Parameters
        ----------
        V : (n, 3) float array
            The scene (its differential coordinates are kept).
        constrained : (c,) int array
        targets : (c,) float array
            Target depths.
        weight : float
            ``w`` of the weighted rows.
        pseudo_edges : (p, 2) int array, optional
        pseudo_offsets : (p,) float array
            Depth offsets to keep along them.
        return_solver : bool
            Also return the function ``r -> A^-1 r`` of this system's m x m
            matrix (the coarse correction of the session's refinement).
        """
        sp_ = self.space
        Pc = sp_.rows(constrained)
        w2 = float(weight) ** 2
        A = self.G + w2 * (Pc.T @ Pc)
        rhs = w2 * (Pc.T @ (targets - V[constrained, 2]))
        if pseudo_edges is not None and len(pseudo_edges):
            E = np.asarray(pseudo_edges)
            Pb = sp_.rows(E[:, 0]) - sp_.rows(E[:, 1])
            o2 = float(pseudo_weight) ** 2
            A = A + o2 * (Pb.T @ Pb)
            rhs = rhs + o2 * (Pb.T @ (pseudo_offsets - (V[E[:, 0], 2] - V[E[:, 1], 2])))
        import scipy.linalg

        try:
            cf = scipy.linalg.cho_factor(A, check_finite=False)

            def coarse(r):
                return scipy.linalg.cho_solve(cf, r, check_finite=False)
        except np.linalg.LinAlgError:
            # Singular in the subspace (a part with no constraint the basis
            # can tell apart): the least-norm solution.
            pinv = np.linalg.pinv(A)

            def coarse(r):
                return pinv @ r
        Y = coarse(rhs)
        if not np.all(np.isfinite(Y)):
            raise SolverError("the reduced relief solve is not finite")
        return (Y, coarse) if return_solver else Y


# Fields a session can change without starting over.
_SESSION_FIELDS = frozenset({"k", "beta", "depth", "spectral_compression", "plane_offset", "weight",
                             "seed", "width", "base", "solid_resolution", "detail_scale",
                             "connect", "pseudo_weight", "basis_size", "constraints", "backend",
                             "reseat", "refine", "refine_patch"})
_EXACT_MAX_N = 60_000
_PATCH_MAX = 4000  # vertices per refinement patch, at most


class ReliefSession:
    """A mesh prepared for many reduced relief solves.

    Parameters
    ----------
    V : (n, 3) float array
    F : (f, 3) int array
    params : ReliefParams, optional
        The starting parameters (``solver`` is taken as ``"reduced"``).
    progress : callable, optional
        Called with the name of each stage as it starts.
    cache :
        Passed to :func:`spectral.compute_basis` for an exact basis (None,
        True or a folder).
    space : Subspace, optional
        A basis on ``(V, F)`` to use instead of computing one.
    Notes
    -----
    Caches: the scene (frame, perspective, visibility, parts), the basis
    restricted to the kept vertices and rotated M-orthonormal (:func:`ritz`
    with the cotangent operator, so its frequencies are geometric), the
    Galerkin matrix ``G`` of the relief operator, the lumped mass, the
    differential coordinates, the k-means labels per ``(k, seed)``, the
    pseudo-edge pairs, the refinement's patch factors per constraint set, and
    the edges and input normals of the metrics.
    :meth:`solve` with new values of the fields in ``_SESSION_FIELDS`` (k,
    beta, depth, spectral_compression, plane_offset, weight, width, ...)
    costs a new k-means for a new ``k``, an m x m solve, a few products with
    ``Phi`` and the clip and metrics; other fields (view, perspective,
    laplacian, basis, proxy) need a new session.  ``basis_size`` may only
    shrink.

    Examples
    --------
    >>> s = ReliefSession(V, F, params=ReliefParams(solver="reduced"))   # doctest: +SKIP
    >>> for k in (16, 32, 64):
    ...     print(s.solve(k=k).metrics["output_depth_range"])
    """

    def __init__(self, V, F, *, params=None, progress: Callable[[str], None] | None = None,
                 cache=None, space: Subspace | None = None):
        from . import relief as rl
        from .laplacian import cotangent_laplacian, mass_matrix

        p = replace(params or rl.ReliefParams(), solver="reduced").validate()
        self.params = p
        self._say = progress or (lambda stage: None)
        clock = time.perf_counter
        self.scene = rl.prepare_scene(V, F, p, self._say)
        sc = self.scene
        self.timings = dict(sc.timings)
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)

        t0 = clock()
        self._say("basis")
        # The operators depend on the scene's geometry but not on the plane
        # offset (a translation): build them once on the deformed scene.
        Vs0 = sc.deformed
        self.L = rl.relief_laplacian(Vs0, sc.faces, p.laplacian)
        n_used = sc.sub.size
        kind = p.basis
        if kind == "auto":
            kind = "exact" if n_used <= _EXACT_MAX_N else "proxy"
        m = int(p.basis_size)
        if space is not None:
            if space.n != sc.n:
                raise ParameterError(f"the basis has {space.n} rows, the mesh {sc.n} vertices")
            space = space.restrict(sc.sub)
        elif kind == "exact":
            from .spectral import compute_basis

            if m > n_used:
                raise ParameterError(f"basis_size {m} exceeds the {n_used} vertices")
            # On the input mesh (cacheable by its content), restricted to the kept parts.
            space = Subspace.from_basis(compute_basis(V, F, m, laplacian=p.laplacian,
                                                      cache=cache)).restrict(sc.sub)
        else:
            from .prolongation import lifted_subspace

            space = lifted_subspace(Vs0, sc.faces, m, laplacian=p.laplacian, L=self.L,
                                    proxy_vertices=p.proxy_vertices, method=p.proxy_method)
        self.timings["basis"] = clock() - t0

        t0 = clock()
        self._say("galerkin")
        Lc = self.L if p.laplacian == "cotan" else cotangent_laplacian(Vs0, sc.faces)
        Mm = mass_matrix(Vs0, sc.faces, kind="voronoi")
        self.mass_diag = np.asarray(Mm.diagonal())
        self.space = ritz(space, Lc, Mm)
        self.system = ReducedSystem(self.L, self.space)
        self.timings["galerkin"] = clock() - t0
        self.t_smooth = (p.detail_scale * sc.diag) ** 2
        self._labels: dict = {}
        self._finish_cache: dict = {}
        self._pairs = None
        self._tree = self._L_csc = None  # the refinement's patch search, built on first use
        self._patches: dict = {}  # patch factors per constraint set (the last 4)
        # The session's own k-means, so that its first solve costs no more than the others.
        if p.k <= sc.nvis:
            _, Vs_, _ = rl.place_plane(sc, p.plane_offset)
            from .attenuation import cluster_xy

            t0 = clock()
            self._labels[(p.k, p.seed)] = cluster_xy(Vs_[:, :2], p.k, seed=p.seed)
            self.timings["session_kmeans"] = clock() - t0

    def _refine(self, D, Vs, cons, p, cycles, pairs, offsets, space, coarse) -> np.ndarray:
        """``cycles`` two-level Schwarz cycles on the full soft system for the depth change ``D``.

        The soft system is ``H D = b`` with ``H = L^T L + w^2 S + omega^2 B^T B``
        (S: the constrained rows, B: the pseudo-edges).  The Galerkin solution
        in the basis misses what no low-frequency function holds: the sharp
        part of each constraint's response, which in turn shifts the basis
        coefficients (the constraint rows see it).  A cycle solves ``H``
        exactly on a patch around every constraint (its ``size`` nearest
        vertices, ``size = refine_patch * n / m``, so a patch spans about as
        much surface as the basis' finest function; overlaps are averaged),
        then corrects the basis coefficients with the same m x m matrix.  The
        exact solution is a fixed point: with m = n nothing changes.
        """
        from scipy.spatial import cKDTree

        from .solve import factorize

        L = self.L
        n = D.size
        C = np.asarray(cons.vertices)
        w2 = float(p.weight) ** 2
        sdiag = np.zeros(n)
        np.add.at(sdiag, C, w2)
        b = np.zeros(n)
        np.add.at(b, C, w2 * (cons.depth - Vs[C, 2]))
        Bop = BtB = None
        o2 = float(p.pseudo_weight) ** 2
        if pairs is not None and len(pairs):
            E = np.asarray(pairs)
            k = E.shape[0]
            Bop = sp.csr_matrix((np.tile([1.0, -1.0], k), (np.repeat(np.arange(k), 2), E.reshape(-1))),
                                shape=(k, n))
            b += o2 * (Bop.T @ (offsets - (Vs[E[:, 0], 2] - Vs[E[:, 1], 2])))
            BtB = sp.csr_matrix(Bop.T @ Bop)

        def residual(x):
            r = b - L.T @ (L @ x) - sdiag * x
            if Bop is not None:
                r -= o2 * (Bop.T @ (Bop @ x))
            return r

        if self._tree is None:
            self._tree = cKDTree(self.scene.deformed)
            self._L_csc = L.tocsc()
        # Capped: at 2.2M vertices and m = 300 the first 2-cycle solve, which
        # builds the 64 patch factors, took 18.2 s with 14.8k-vertex patches and
        # 7.1 s with 4000 (1.6 s once cached; measured beside the test suite).
        size = int(min(n, _PATCH_MAX, max(32, round(p.refine_patch * n / max(space.m, 1)))))
        centres = np.unique(C)
        # The patch factors depend on the constrained vertices, the weights and
        # the patch size only: a sweep over beta, depth or compression reuses them.
        key = (hashlib.sha1(np.sort(C).tobytes()).hexdigest(), w2, o2 if Bop is not None else None,
               None if Bop is None else hashlib.sha1(np.asarray(pairs).tobytes()).hexdigest(), size)
        cached = self._patches.get(key)
        if cached is None:
            _, idx = self._tree.query(self.scene.deformed[centres], k=size)
            idx = np.sort(np.asarray(idx, dtype=np.int64).reshape(centres.size, size), axis=1)
            inv_count = 1.0 / np.maximum(np.bincount(idx.reshape(-1), minlength=n), 1.0)
            patches = []
            for rows in idx:
                Lp = self._L_csc[:, rows]
                Kp = sp.csr_matrix(Lp.T @ Lp) + sp.diags(sdiag[rows])
                if BtB is not None:
                    Kp = Kp + o2 * BtB[rows][:, rows]
                # a patch holding a whole unconstrained component is singular
                eps = 1e-12 * float(Kp.diagonal().mean() or 1.0)
                patches.append((rows, factorize(sp.csc_matrix(Kp + eps * sp.identity(size)))))
            if len(self._patches) >= 4:
                self._patches.pop(next(iter(self._patches)))
            cached = self._patches[key] = (patches, inv_count)
        patches, inv_count = cached
        for _ in range(int(cycles)):
            r = residual(D)
            dD = np.zeros(n)
            for rows, fac in patches:
                dD[rows] += fac.solve(r[rows])
            D = D + dD * inv_count
            D = D + space.apply(coarse(space.apply_t(residual(D))))
        return D

    @property
    def m(self) -> int:
        """Basis size held."""
        return self.space.m

    def solve(self, params=None, *, metrics: bool = True, **changes):
        """A relief for new parameters.

        Runs with one BLAS thread per library (OpenMP, which scikit-learn's
        k-means uses, keeps its threads): a re-solve is a chain of small
        dense and sparse steps, and on 2 cores the BLAS pools of numpy and
        scipy kept waking each other (a 300 x 300 Cholesky took 31 ms instead
        of 1 ms; the 20-setting sweep at 556k vertices took 4.9 s instead of
        3.6 s).

        Parameters
        ----------
        params : ReliefParams, optional
            Replaces the session's parameters (only fields in
            ``_SESSION_FIELDS`` may differ from the ones it was built with).
        metrics : bool, default True
            False skips the costly metrics (residuals, normal deviation,
            depth order; reported as None) for interactive tuning.
        **changes
            Field values to change, e.g. ``k=32, depth=0.4``.

        Returns
        -------
        ReliefResult
            ``metrics["reduced"]`` holds the basis size, the solve's own time
            and the basis information.
        """
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):  # OpenMP (k-means) keeps its threads
            return self._solve(params, metrics, changes)

    def _solve(self, params, metrics: bool, changes: dict):
        from . import relief as rl

        p = params if params is not None else self.params
        p = replace(p, solver="reduced", **changes).validate()
        base = self.params
        for f in ("view", "viewpoint", "perspective", "vanishing", "perspective_strength",
                  "visibility_tol", "laplacian", "basis", "proxy_vertices", "proxy_method"):
            if getattr(p, f) != getattr(base, f):
                raise ParameterError(f"{f} differs from the session's; start a new ReliefSession")
        if p.basis_size > base.basis_size:
            raise ParameterError(f"basis_size {p.basis_size} is more than the session's basis "
                                 f"({self.space.m}); start a new ReliefSession")
        sc = self.scene
        if p.k > sc.nvis:
            raise ParameterError(f"k = {p.k} is more than the {sc.nvis} visible vertices; lower k")
        say = self._say
        clock = time.perf_counter
        timings = dict(self.timings)
        t_all = clock()
        shift, Vs, Vin = rl.place_plane(sc, p.plane_offset)

        t0 = clock()
        say("attenuation")
        key = (p.k, p.seed)
        labels = self._labels.get(key)
        cons, labels = rl.attenuation_constraints(Vs, sc, p, labels)
        self._labels[key] = labels
        timings["attenuation"] = clock() - t0

        t0 = clock()
        say("reduced solve")
        m = min(p.basis_size, self.space.m)
        space, system = self.space, self.system
        if m < self.space.m:
            space = Subspace(self.space.W[:, :m], self.space.eigenvalues[:m],
                             prolongation=self.space.P, info=self.space.info)
            system = ReducedSystem.__new__(ReducedSystem)
            system.space, system.G = space, self.system.G[:m, :m]
        pairs = offsets = None
        if p.connect == "nearest" and sc.nparts > 1:
            if self._pairs is None:
                self._pairs = nearest_component_pairs(Vs, sc.part)
            pairs = self._pairs
            zs = Vs[:, 2]
            ratio = float(np.median(cons.depth / np.maximum(zs[cons.vertices], 1e-12 * sc.diag)))
            offsets = (Vs[pairs[:, 0], 2] - Vs[pairs[:, 1], 2]) * min(max(ratio, 0.0), 1.0)

        t_refine = 0.0
        cycles = p.refine if p.refine is not None else (2 if space.P is None else 0)

        def run(c):
            nonlocal t_refine
            Y, coarse = system.solve(Vs, c.vertices, c.depth, weight=p.weight, pseudo_edges=pairs,
                                     pseudo_offsets=offsets, pseudo_weight=p.pseudo_weight,
                                     return_solver=True)
            X = Vs.copy()
            D = space.apply(Y)
            if cycles:
                t = clock()
                D = self._refine(D, Vs, c, p, cycles, pairs, offsets, space, coarse)
                t_refine += clock() - t
            X[:, 2] += D
            return X

        X = run(cons)
        anchored = 0
        more = rl.anchor_lost_parts(X, Vs, sc, cons, labels, p)
        if more is not None:
            anchored = int(more.vertices.size - cons.vertices.size)
            cons = more
            X = run(cons)
        t_solve = clock() - t0
        timings["reconstruction"] = t_solve

        strength = float(p.spectral_compression)

        def compressor(Xin, Fs, depth):
            if depth is None and strength == 0.0:
                return Xin, {"applied": False, "base_scale": 1.0, "detail_scale_factor": 1.0,
                             "spectral_compression": 0.0}
            b, d = spectral_depth_split(Xin[:, 2], space, self.mass_diag, self.t_smooth)
            z, info = _compress(Xin[:, 2], b, d, strength, depth)
            out = Xin.copy()
            out[:, 2] = z
            return out, info

        delta = None if not metrics else self.L @ Vs
        info = {"backend": "dense", "parts_anchored": anchored,
                "pseudo_edges": 0 if pairs is None else int(pairs.shape[0]),
                "reduced": {"basis_size": m, "basis": self.space.info.get("kind"),
                            "solve_seconds": t_solve, "refine": int(cycles),
                            "refine_seconds": t_refine,
                            "basis_info": {k: v for k, v in self.space.info.items()
                                           if isinstance(v, (int, float, str))}}}
        res = rl.finish_relief(X, scene=sc, p=p, shift=shift, Vin=Vin, L=self.L, delta=delta,
                               cons=cons, solve_info=info, timings=timings,
                               compressor=compressor, cache=self._finish_cache, say=say,
                               light=not metrics)
        res.metrics["reduced"]["resolve_seconds"] = clock() - t_all
        return res
