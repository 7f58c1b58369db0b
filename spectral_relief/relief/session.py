"""The one driver of the high relief: a prepared scene and a solver, solved many times.

:func:`high_relief` is a :class:`ReliefSession` solved once.  A session keeps
what depends on the mesh and the view (frame, perspective, visibility, parts,
operator, the solver's factorisation or basis, k-means labels per k, the
pseudo-edge pairs, denoised depths); a solve with new values of
:data:`~spectral_relief.relief.params.SESSION_FIELDS` reuses them.
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial
from typing import Callable

import numpy as np

from . import metrics as _m
from ..errors import ParameterError
from .constraints import (_depth_ratio, anchor_lost_parts, attenuation_constraints,
                          nearest_pseudo_edges, order_pseudo_edges, overlap_pairs,
                          push_parts_forward)
from .finish import ReliefResult, cut_and_close, physical_scale, reseat
from .params import SESSION_FIELDS, ReliefParams
from .scene import denoise_depth, place_plane, prepare_scene
from .solvers import DirectSolver, ExactSolver, relief_solver_for

__all__ = ["ReliefSession", "high_relief", "relief_laplacian"]

_FIXED = tuple(f for f in ReliefParams.field_names() if f not in SESSION_FIELDS)


def relief_laplacian(Vs: np.ndarray, Fs: np.ndarray, kind: str, edges=None):
    """The operator of the differential coordinates (``ReliefParams.laplacian``);
    ``edges``: the unique edges of ``Fs``, when known (the uniform one uses them)."""
    from ..operators.laplacian import cotangent_laplacian, uniform_laplacian

    if kind == "uniform":
        return uniform_laplacian(Vs, Fs, edges=edges)
    return cotangent_laplacian(Vs, Fs)


class ReliefSession:
    """A mesh prepared for many relief solves.

    Parameters
    ----------
    V : (n, 3) float array
    F : (f, 3) int array
        The scene, in any placement; repair it first when it has defects.
    params : ReliefParams, optional
        The starting parameters; the fields outside ``SESSION_FIELDS`` (view,
        perspective, laplacian, solver, basis, ...) are fixed for the session.
    progress : callable, optional
        Called with the name of each stage as it starts.
    cache :
        Spectral solver: passed to :func:`spectral.compute_basis` (None,
        True or a folder).
    space : Subspace, optional
        Spectral solver: a basis on ``(V, F)`` to use instead of computing one.
    resolve : bool, default True
        Keep what makes a re-solve with new constraint values cheap (see
        :class:`~spectral_relief.relief.solvers.ExactSolver`), and the exact
        solver's Green's functions between solves (a new k reuses the
        vertices it shares with the old one); :func:`high_relief` turns it off.

    Attributes
    ----------
    scene : Scene
    solver : ExactSolver, DirectSolver or SpectralSolver
    solver_choice : str
        Which solver runs, and why (``auto``'s choice).

    Examples
    --------
    >>> s = ReliefSession(V, F, params=ReliefParams(depth=0.5))    # doctest: +SKIP
    >>> for k in (16, 32, 64):
    ...     print(s.solve(k=k).metrics["output_depth_range"])
    """

    def __init__(self, V, F, *, params: ReliefParams | None = None,
                 progress: Callable[[str], None] | None = None, cache=None, space=None,
                 resolve: bool = True):
        p = params if params is not None else ReliefParams()
        if not isinstance(p, ReliefParams):
            raise ParameterError(f"params must be a ReliefParams, got {type(p).__name__}")
        self.params = p
        self._resolve = bool(resolve)
        self._say = progress or (lambda stage: None)
        clock = time.perf_counter
        sc = self.scene = prepare_scene(
            V, F, view=p.view, viewpoint=p.viewpoint, perspective=p.perspective,
            vanishing=p.vanishing, perspective_strength=p.perspective_strength,
            visibility_tol=p.visibility_tol, say=self._say)
        self.timings = dict(sc.timings)
        t0 = clock()
        self._say("operator")
        self.L = relief_laplacian(sc.deformed, sc.faces, p.laplacian, edges=sc.edges)
        self.timings["operator"] = clock() - t0

        name, why = relief_solver_for(sc.sub.size, p)
        self.solver_choice = f"auto: {name} ({why})" if why else name
        t0 = clock()
        self._say(f"{name} solver")
        if name == "exact":
            self.solver = ExactSolver(self.L, backend=p.backend, resolve=resolve)
        elif name == "direct":
            self.solver = DirectSolver(self.L, backend=p.backend)
        else:
            from .spectral_solver import SpectralSolver

            V = np.asarray(V, dtype=np.float64)
            F = np.asarray(F, dtype=np.int64)
            self.solver = SpectralSolver(
                V, F, sc.sub, sc.deformed, sc.faces, self.L, laplacian=p.laplacian,
                basis=p.basis, basis_size=p.basis_size, proxy_vertices=p.proxy_vertices,
                proxy_method=p.proxy_method, cache=cache, space=space, say=self._say)
        self.timings["solver_setup"] = clock() - t0
        self._labels: dict = {}
        self._denoised: dict = {}
        self._Lu = None
        self._nearest = None
        self._overlap = None
        self._metric_cache: dict = {}

    # -- cached pieces -------------------------------------------------------
    def _deformed(self, length: float) -> np.ndarray:
        """The deformed scene with its depth denoised over ``length`` edges (cached)."""
        if length <= 0:
            return self.scene.deformed
        if length not in self._denoised:
            Vd = self.scene.deformed.copy()
            Vd[:, 2] = denoise_depth(Vd[:, 2], self._uniform_laplacian(), length)
            if len(self._denoised) >= 2:
                self._denoised.pop(next(iter(self._denoised)))
            self._denoised[length] = Vd
        return self._denoised[length]

    def _uniform_laplacian(self):
        """The scene's graph Laplacian: the operator itself when it is the uniform one,
        else built once (denoising and the hidden-surface spread use it)."""
        if self.params.laplacian == "uniform":
            return self.L
        if self._Lu is None:
            from ..operators.laplacian import uniform_laplacian

            self._Lu = uniform_laplacian(self.scene.deformed, self.scene.faces,
                                         edges=self.scene.edges)
        return self._Lu

    def _pseudo(self, p: ReliefParams, Vs: np.ndarray, cons):
        sc = self.scene
        if p.connect in ("none", "push") or sc.nparts <= 1:
            return None
        if self._nearest is None:
            from .parts import nearest_component_pairs

            self._nearest = nearest_component_pairs(Vs, sc.part)
        if p.connect == "nearest":
            return nearest_pseudo_edges(Vs, sc.part, cons, diag=sc.diag, weight=p.pseudo_weight,
                                        pairs=self._nearest)
        return order_pseudo_edges(Vs, sc.faces, sc.vis, sc.part, sc.viewpoint, cons,
                                  diag=sc.diag, weight=p.pseudo_weight, clearance=p.clearance,
                                  nearest=self._nearest, overlap=self.overlap)

    @property
    def overlap(self) -> np.ndarray:
        """Vertex pairs of different parts that overlap in the view (found once:
        they do not depend on the plane or the depth)."""
        if self._overlap is None:
            sc = self.scene
            self._overlap = np.zeros((0, 2), np.int64) if sc.nparts <= 1 else overlap_pairs(
                sc.deformed, sc.faces, sc.vis, sc.part, sc.viewpoint, diag=sc.diag)
        return self._overlap

    # -- solve ---------------------------------------------------------------
    def solve(self, params: ReliefParams | None = None, *, metrics: bool = True, **changes
              ) -> ReliefResult:
        """A relief for new parameters.

        Parameters
        ----------
        params : ReliefParams, optional
            Replaces the session's parameters; only fields in ``SESSION_FIELDS``
            may differ from the ones it was built with.
        metrics : bool, default True
            False skips the costly metrics (residuals, normal deviation,
            depth order, visibility, grid figures: reported as None) for
            interactive tuning.
        **changes
            Field values to change, e.g. ``k=32, depth=0.4``.

        Returns
        -------
        ReliefResult
        """
        p = params if params is not None else self.params
        if not isinstance(p, ReliefParams):
            raise ParameterError(f"params must be a ReliefParams, got {type(p).__name__}")
        bad = sorted(set(changes) - set(ReliefParams.field_names()))
        if bad:
            raise ParameterError(f"unknown parameter {bad[0]!r}")
        p = replace(p, **changes)
        for f in _FIXED:
            if getattr(p, f) != getattr(self.params, f):
                raise ParameterError(f"{f} differs from the session's; start a new ReliefSession")
        if self.solver.name == "spectral":
            from threadpoolctl import threadpool_limits

            # A spectral re-solve is a chain of small dense steps: on 2 cores
            # numpy's and scipy's BLAS pools kept waking each other (a 300 x 300
            # Cholesky took 31 ms instead of 1 ms).
            with threadpool_limits(limits=1, user_api="blas"):
                return self._solve(p, metrics)
        return self._solve(p, metrics)

    def _solve(self, p: ReliefParams, metrics: bool) -> ReliefResult:
        sc = self.scene
        if p.k > sc.nvis:
            raise ParameterError(f"k = {p.k} is more than the {sc.nvis} visible vertices; lower k")
        say = self._say
        clock = time.perf_counter
        timings = dict(self.timings)
        t_all = clock()
        shift, Vs, Vin = place_plane(sc, p.plane_offset, self._deformed(p.denoise))

        t0 = clock()
        say("attenuation")
        key = (p.k, p.seed)
        cons, labels = attenuation_constraints(Vs, sc.vis, sc.part, sc.nparts, k=p.k, beta=p.beta,
                                               seed=p.seed, labels=self._labels.get(key))
        self._labels[key] = labels
        pseudo = self._pseudo(p, Vs, cons)
        timings["attenuation"] = clock() - t0

        t0 = clock()
        say("reconstruction")
        extra = {}
        if self.solver.name == "spectral":
            extra = {"basis_size": p.basis_size, "refine": p.refine, "refine_patch": p.refine_patch}
        X, info = self.solver.solve(Vs, cons, pseudo, mode=p.constraints, weight=p.weight, **extra)
        anchored = 0
        more = anchor_lost_parts(X, Vs, sc.vis, sc.part, sc.nparts, cons, labels, k=p.k, beta=p.beta)
        if more is not None:
            anchored = int(more.vertices.size - cons.vertices.size)
            cons = more
            X, info = self.solver.solve(Vs, cons, pseudo, mode=p.constraints, weight=p.weight,
                                        **extra)
        if p.connect == "push" and sc.nparts > 1:
            zvis = Vs[sc.vis, 2]
            gap = p.clearance * float(zvis.max() - zvis.min()) * _depth_ratio(Vs, cons, sc.diag)
            X, pushed = push_parts_forward(X, self.overlap, sc.part, sc.nparts, min_gap=gap)
            info = {**info, "parts_pushed": int(np.count_nonzero(pushed > 0)),
                    "push_max": float(pushed.max())}
        timings["reconstruction"] = clock() - t0
        if not self._resolve and isinstance(self.solver, ExactSolver):
            # Not kept for re-solves: free the n x r Green's functions (1.1 GB
            # at 2.2M vertices, 64 columns) before the depth budget and the solid.
            self.solver.release_columns()
        recon_residual = None
        delta = None
        if metrics:
            delta = self.L @ Vs
            recon_residual = _m.differential_residual(self.L, X, delta)

        lift = 0.0
        if p.reseat and p.plane_offset == 0.0:
            X, lift = reseat(X, sc.vis)
        scale = physical_scale(X, p.width)
        split, s_max = None, 1.0
        if self.solver.name == "spectral":
            split = partial(self.solver.depth_split, t=(p.detail_scale * sc.diag) ** 2,
                            basis_size=p.basis_size)
            s_max = 1.0 - float(p.spectral_compression)
        Xc, clip, surface, solid, grid, budget = cut_and_close(
            X, sc.faces, scale=scale, depth=p.depth, detail_scale=p.detail_scale, detail=p.detail,
            base=p.base, solid=p.solid, solid_resolution=p.solid_resolution, split=split, s_max=s_max,
            # With push the parts are already in order with a gap; coupling their bases
            # at the overlap pairs then dents the front part at each pair (the notches
            # along the demo torus's rim), so the budget scales each part's own base.
            couple=None if split is not None or p.connect == "push" else self.overlap,
            timings=timings, say=say,
            visible=sc.vis,
            hidden=(sc.viewpoint - shift, p.clearance, Vs[:, 2], self._uniform_laplacian())
            if p.keep_hidden else None)
        if self.solver.name == "spectral":
            budget["spectral_compression"] = float(p.spectral_compression)

        t0 = clock()
        from .report import relief_metrics

        met = relief_metrics(
            sc, p, Xc=Xc, Vin=Vin, Vs=Vs, shift=shift, scale=scale, clip=clip, surface=surface,
            solid=solid, grid=grid, L=self.L, delta=delta, cons=cons, pseudo=pseudo, budget=budget,
            lift=lift, anchored=anchored, solve_info=info, solver_choice=self.solver_choice,
            recon_residual=recon_residual, light=not metrics, cache=self._metric_cache)
        timings["metrics"] = clock() - t0
        met["timings"] = timings
        met["total_time"] = float(sum(timings.values()))
        met["resolve_seconds"] = clock() - t_all
        met["peak_memory_mib"] = _m.PeakMemory.read()
        sub = sc.sub
        vertex_map = np.full(sc.n, -1, np.int64)
        vertex_map[sub] = clip.vertex_map
        att_in = replace(cons.attenuation, vertices=sub[cons.attenuation.vertices])
        return ReliefResult(
            surface=surface, solid=solid, rotation=sc.rotation,
            translation=sc.rotation.T @ shift, scale=scale, visible=sc.visible,
            attenuation=att_in, constrained=sub[cons.vertices], vertex_map=vertex_map,
            metrics=met, params=p)


def high_relief(V, F, *, params: ReliefParams | None = None,
                progress: Callable[[str], None] | None = None) -> ReliefResult:
    """Turn a 3D scene into a high relief: a :class:`ReliefSession` solved once.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The scene, in any placement (see ``params.view``); repair it first
        (:func:`spectral_relief.meshops.repairing.repair`) when it has defects.
    params : ReliefParams, optional
        Defaults give a relief with 64 attenuation points, soft constraints
        and forced perspective, seen from the side ``auto`` picks.
    progress : callable, optional
        Called with the name of each stage as it starts.

    Returns
    -------
    ReliefResult

    Raises
    ------
    ParameterError
        Bad parameters: k more than the visible vertices, the vanishing point
        at the viewpoint's depth, a viewpoint inside or behind the scene, ...
    MeshError
        A mesh with nothing visible from the viewpoint, or flat seen from it.

    Examples
    --------
    >>> import spectral_relief as sr                                # doctest: +SKIP
    >>> res = high_relief(*sr.load("data/scene.ply"), params=ReliefParams(depth=0.5))
    >>> res.metrics["output_depth_range"] <= 0.5
    True
    """
    return ReliefSession(V, F, params=params, progress=progress, resolve=False).solve()
