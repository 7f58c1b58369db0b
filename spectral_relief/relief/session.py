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
from typing import TYPE_CHECKING, Any, Callable, cast

import numpy as np

from ..errors import ParameterError
from . import metrics as _m
from .constraints import nearest_pseudo_edges, no_constraints, order_pseudo_edges, overlap_pairs
from .exact_solver import ExactSolver
from .finish import PLANE_SNAP, HiddenSurface, ReliefResult, cut_and_close, physical_scale
from .params import SESSION_FIELDS, ReliefParams
from .scene import denoise_depth, place_plane, prepare_scene, relief_laplacian
from .seed import Reconstruction, seed_reconstruction
from .solver_choice import relief_solver_for
from .solvers import DirectSolver, ReliefSolver

if TYPE_CHECKING:
    from .envelope import EnvelopeScene

__all__ = ["ReliefSession", "high_relief", "relief_laplacian"]

_FIXED = tuple(f for f in ReliefParams.field_names() if f not in SESSION_FIELDS)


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
        :class:`~spectral_relief.relief.exact_solver.ExactSolver`), and the exact
        solver's Green's functions between solves (new values on the same
        constrained vertices solve no column again); :func:`high_relief` turns
        it off.

    Attributes
    ----------
    scene : Scene
    solver : ReliefSolver or None
        Exact, direct or spectral; None for the envelope method.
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
        # The envelope's hidden rebuild uses the uniform Laplacian; the seed's
        # reconstruction the operator of ``laplacian``.
        kind = p.laplacian if p.method == "seed" else "uniform"
        self.L = relief_laplacian(sc.deformed, sc.faces, kind, edges=sc.edges)
        self.timings["operator"] = clock() - t0
        self.solver: ReliefSolver | None = None
        self.solver_choice = "envelope"
        self._envelope: EnvelopeScene | None = None
        if p.method == "seed":
            self._setup_seed_solver(V, F, p, cache, space, resolve)
        self._labels: dict = {}
        self._denoised: dict = {}
        self._Lu: Any = None
        self._nearest: np.ndarray | None = None
        self._overlap: np.ndarray | None = None
        self._metric_cache: dict = {}

    def _setup_seed_solver(self, V, F, p: ReliefParams, cache, space, resolve: bool) -> None:
        sc = self.scene
        name, why = relief_solver_for(sc.sub.size, p)
        self.solver_choice = f"auto: {name} ({why})" if why else name
        t0 = time.perf_counter()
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
        self.timings["solver_setup"] = time.perf_counter() - t0

    # -- cached pieces -------------------------------------------------------
    def _deformed(self, length: float) -> np.ndarray:
        """Return the deformed scene with its depth denoised over ``length`` edges (cached)."""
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
        """Return the scene's graph Laplacian.

        The operator itself when it is the uniform one, else built once
        (denoising and the hidden-surface spread use it).
        """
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
        """Return the vertex pairs of different parts that overlap in the view.

        Found once: they do not depend on the plane or the depth.
        """
        if self._overlap is None:
            sc = self.scene
            self._overlap = np.zeros((0, 2), np.int64) if sc.nparts <= 1 else overlap_pairs(
                sc.deformed, sc.faces, sc.vis, sc.part, sc.viewpoint, diag=sc.diag)
        return self._overlap

    # -- solve ---------------------------------------------------------------
    def solve(self, params: ReliefParams | None = None, *, metrics: bool = True, **changes
              ) -> ReliefResult:
        """Make a relief for new parameters.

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

        Raises
        ------
        ParameterError
            ``params`` is not a ReliefParams, a change names no field, or a
            field outside ``SESSION_FIELDS`` differs from the session's; and
            the solve's own parameter errors (see :func:`high_relief`).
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
        if self.solver is None:  # the envelope method
            return self._solve(p, metrics)
        with self.solver.solve_context():  # the spectral solver's one BLAS thread
            return self._solve(p, metrics)

    def _solve(self, p: ReliefParams, metrics: bool) -> ReliefResult:
        sc = self.scene
        say = self._say
        clock = time.perf_counter
        timings = dict(self.timings)
        t_all = clock()
        if p.method == "seed":
            # the seed method always has a solver
            st = seed_reconstruction(
                sc, cast(ReliefSolver, self.solver), p, timings, say=say,
                deformed=self._deformed(p.denoise), labels=self._labels,
                pseudo_edges=self._pseudo, overlap=lambda: self.overlap,
                release=not self._resolve)
        else:
            st = self._envelope_stage(p, timings)
        hidden = None
        if p.keep_hidden:
            hidden = HiddenSurface(eye=st.eye, clearance=p.clearance, z_ref=st.Vs[:, 2],
                                   L_uniform=self._uniform_laplacian())
        cut = cut_and_close(
            st.X, sc.faces, scale=st.scale, depth=p.depth, detail_scale=p.detail_scale,
            detail=p.detail if p.method == "seed" else 1.0, base=p.base, solid=p.solid,
            solid_resolution=p.solid_resolution, split=st.split, s_max=st.s_max,
            couple=st.couple, timings=timings, say=say, visible=st.visible, hidden=hidden)
        if self.solver is not None:  # the seed method
            cut.budget.update(self.solver.budget_extras(p))

        t0 = clock()
        from .report import relief_metrics

        met = relief_metrics(sc, p, st, cut, L=self.L, solver_choice=self.solver_choice,
                             light=not metrics, cache=self._metric_cache)
        met["method"] = p.method
        if st.envelope is not None:
            met["envelope"] = st.envelope
        timings["metrics"] = clock() - t0
        met["timings"] = timings
        met["total_time"] = float(sum(timings.values()))
        met["resolve_seconds"] = clock() - t_all
        met["peak_memory_mib"] = _m.PeakMemory.read()
        sub = sc.sub
        vertex_map = np.full(sc.n, -1, np.int64)
        vertex_map[sub] = cut.clip.vertex_map
        att_in = replace(st.cons.attenuation, vertices=sub[st.cons.attenuation.vertices])
        return ReliefResult(
            surface=cut.surface, solid=cut.solid, rotation=sc.rotation,
            translation=sc.rotation.T @ st.shift, scale=st.scale, visible=sc.visible,
            attenuation=att_in, constrained=sub[st.constrained], vertex_map=vertex_map,
            metrics=met, params=p)

    def _envelope_stage(self, p: ReliefParams, timings: dict) -> Reconstruction:
        """Run the envelope method (:func:`~spectral_relief.relief.envelope.envelope_relief`)."""
        from .envelope import EnvelopeScene, envelope_relief

        sc = self.scene
        clock = time.perf_counter
        shift, Vs, Vin = place_plane(sc, 0.0)
        t0 = clock()
        self._say("envelope")
        if self._envelope is None:
            self._envelope = EnvelopeScene(Vs, sc.faces, self.L, vis_tol=p.visibility_tol,
                                           backend=p.backend)
        env = self._envelope
        # The plane as place_plane puts it, but over what this method sees
        # (from +z, orthographically): seen vertices behind it would be cut,
        # and their cut edges would widen the outline past the width.
        zv = Vs[env.visible, 2]
        dz = float(zv.min() + p.plane_offset * (zv.max() - zv.min()))
        shift = shift + [0.0, 0.0, dz]
        Vs = Vs - [0.0, 0.0, dz]
        Vin = Vin - [0.0, 0.0, dz]
        # The size rule is the seed's (physical_scale: the outline of what is in
        # front of the plane), and what is in front depends on the solve.  The
        # method is linear in the depth it is given while the budget binds, and
        # a z scale keeps the set in front: so one solve at the input's outline,
        # then a scale of z to the relief's own outline.
        scale0 = physical_scale(Vs, p.width)
        X, vis, info = envelope_relief(
            Vs, sc.faces, depth=None if p.depth is None else p.depth / scale0, alpha=p.alpha,
            silhouette=p.silhouette, gap=p.gap, resolution=p.envelope_resolution, scene=env)
        scale = _clipped_scale(X, sc.edges, vis, p.width, PLANE_SNAP * float(X[vis, 2].max()))
        if p.depth is not None and info["ratio"] < 1.0 and scale != scale0:
            X[:, 2] *= scale0 / scale
        timings["envelope"] = clock() - t0
        # The method sees the scene along -z (orthographically): the occlusion
        # stage casts from far along +z (100 diagonals, as proto24 measured; the
        # caster's float32 rays lose precision farther out), so its moves of
        # hidden vertices change their x and y by at most 1 % of the move.
        eye = np.array([0.0, 0.0, float(Vs[:, 2].max()) + 100.0 * sc.diag])
        return Reconstruction(X=X, Vs=Vs, Vin=Vin, shift=shift, scale=scale, visible=vis,
                              eye=eye, cons=no_constraints(), constrained=env.fixed,
                              info={"solver": "envelope", "backend": p.backend},
                              envelope=info)


def _clipped_scale(X: np.ndarray, E: np.ndarray, vis: np.ndarray, width: float | None,
                   snap: float) -> float:
    """Return the :func:`physical_scale` of the surface that the clip will leave.

    That surface is the vertices in front of the plane (hidden ones less than ``snap`` behind it go
    onto it, :func:`~spectral_relief.relief.finish.snap_to_plane`) and the points
    where edges cross the plane.  Every one of these is invariant under a scale
    of z, so the outline is known before the finishing stages.
    """
    if width is None:
        return 1.0
    z = np.where(~vis & (X[:, 2] < 0) & (X[:, 2] > -snap), 0.0, X[:, 2])
    za, zb = z[E[:, 0]], z[E[:, 1]]
    cross = (za >= 0) != (zb >= 0)
    a, b = E[cross, 0], E[cross, 1]
    t = (za[cross] / (za[cross] - zb[cross]))[:, None]
    P = np.vstack([X[z >= 0, :2], X[a, :2] + t * (X[b, :2] - X[a, :2])])
    return physical_scale(np.c_[P, np.zeros(len(P))], width)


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
