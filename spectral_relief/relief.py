"""The high-relief pipeline (DESIGN.md section 4).

:func:`high_relief` runs all stages on a mesh and returns a
:class:`ReliefResult`:

1. place the scene in the relief frame (plane ``z = 0``, viewer on +z),
2. one-point forced perspective toward a vanishing point,
3. visibility of every vertex from the viewpoint (open3d ray casting),
4. attenuation points by k-means on x, y and visibility,
5. their migration toward the plane (log-regularised),
6. reconstruction of the whole scene from its differential coordinates with
   the attenuation points as hard (default) or soft constraints,
7. scenes of several parts: every part constrained, optional pseudo-edges,
   parts hidden from the viewer dropped and counted,
8. what lies behind the plane removed, crossing triangles cut at the plane,
9. the depth budget met by a detail-keeping range compression,
10. physical size and an optional printable solid with a backing plate;
    metrics of section 9 with every result.

The stages are public functions (:func:`prepare_scene`, :func:`place_plane`,
:func:`attenuation_constraints`, :func:`finish_relief`, ...) so that
:class:`spectral_relief.reduced.ReliefSession` can keep the costly ones and
re-run the cheap ones; ``ReliefParams(solver="reduced")`` solves stage 6 in a
truncated spectral basis (DESIGN.md section 5) through such a session.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from . import metrics as _m
from ._validate import check_mesh_arrays
from .attenuation import Attenuation, cluster_xy, migrate, visible_vertices
from .errors import MeshError, ParameterError
from .mesh import Mesh
from .depth_budget import compress_depth
from .parts import nearest_component_pairs
from .perspective import _point, forced_perspective, vanishing_point_for_strength

__all__ = ["ReliefParams", "ReliefResult", "high_relief", "relief_frame", "Scene", "Constraints",
           "prepare_scene", "place_plane", "attenuation_constraints", "pseudo_edges",
           "anchor_lost_parts", "relief_laplacian", "finish_relief"]


@dataclass(frozen=True)
class ReliefParams:
    """Parameters of the high-relief pipeline.  The CLI options map one to one.

    Attributes
    ----------
    k : int, default 64
        Number of k-means clusters, hence of attenuation points (>= 1, at
        most the number of visible vertices).  More points pull more of the
        scene toward the plane: the relief gets flatter as k grows.
    beta : float or sequence of k floats, default 0.1
        Depth scale of the attenuation points (> 0), per cluster when a
        sequence (seed: ``s_i = [1, 1, beta_i]``).
    view : str or (3,) floats, default "front"
        Direction the viewer looks along, in the input's coordinates: a
        named axis (``front`` looks along -z, ``back``, ``left``, ``right``,
        ``top``, ``bottom``), ``"x,y,z"`` or a vector.
    viewpoint : (3,) floats, optional
        The viewer's position, in the input's coordinates.  Default: on the
        view axis through the scene's centre, 2.5 bounding-box diagonals in
        front of the scene.  It must be in front of every vertex.
    perspective : bool, default True
        Apply the forced perspective.
    vanishing : (3,) floats, optional
        The vanishing point, in the input's coordinates.  Default: on the
        view axis, placed so that the back of the scene's bounding box
        shrinks by ``perspective_strength`` toward it.
    perspective_strength : float, default 0.2
        In (0, 1); used when ``vanishing`` is not given.
    plane_offset : float, default 0.0
        Where the relief plane cuts the scene, as a fraction of the visible
        depth range: 0 puts it behind the deepest visible point, 0.5 halfway
        into the scene (what lies behind it is removed).  In [0, 1).
    depth : float, optional
        Depth budget (> 0): the relief's maximum depth, in model units, or in
        millimetres when ``width`` is given.  Deeper results are compressed
        by a detail-keeping range compression.  None: no budget.
    width : float, optional
        Physical width of the result in mm (> 0): the result is scaled so its
        extent along the frame's x axis is ``width``.
    base : float, optional
        Thickness of the backing plate of the printable solid (> 0), in the
        output's units.  None: no solid.
    laplacian : {"uniform", "cotan"}, default "uniform"
        Operator of the differential coordinates (the seed uses uniform).
    constraints : {"hard", "soft"}, default "hard"
    weight : float, default 10.0
        Weight ``w`` of soft constraints (> 0).
    connect : {"none", "nearest"}, default "none"
        ``"nearest"`` ties each part of the scene to its nearest parts with
        weak pseudo-edges, so their relative placement is kept.
    pseudo_weight : float, default 0.1
        Weight of the pseudo-edges (> 0).
    seed : int, default 0
        Seed of k-means.
    visibility_tol : float, default 1e-4
        Visibility tolerance, a fraction of the bounding-box diagonal.
    detail_scale : float, default 0.02
        Depth compression: features smaller than this fraction of the
        bounding-box diagonal count as detail and keep their depth.
    solid_resolution : int, default 512
        Grid points on the long side of the solid's relief surface.
    reseat : bool, default True
        With ``plane_offset`` 0 (the plane behind the deepest visible point),
        translate the reconstructed relief along z so that its deepest
        visible vertex lies on the plane again: between the attenuation
        points the reconstruction can sink parts of the visible surface
        behind the plane (hollows in a ground, say), which the clip would cut
        out as holes.  False: clip as reconstructed (the seed's reading).
    backend : {"auto", "cholmod", "superlu"}, default "auto"
        Sparse direct solver.
    solver : {"full", "reduced"}, default "full"
        Stage 6 on the full sparse system, or in a truncated spectral basis
        (:mod:`spectral_relief.reduced`: ``V' = V + Phi Y``, an m x m solve
        with the attenuation points as weighted rows, the seed's soft energy
        with weight ``weight``; ``constraints`` is then not used).
    basis_size : int, default 300
        Reduced solver: number of basis vectors ``m`` (>= 1, at most the
        number of vertices).
    spectral_compression : float, default 0.0
        Reduced solver: strength ``s`` in [0, 1] of the spectral
        depth-compression curve ``g(lambda) = 1 - s / (1 + t lambda)``
        (``t = (detail_scale * diagonal)^2``) applied to the depth
        coefficients of the solution: low frequencies are flattened by up to
        ``1 - s``, detail finer than ``detail_scale`` keeps its depth.
        0 disables it.
    basis : {"auto", "exact", "proxy"}, default "auto"
        Reduced solver: the eigenbasis of the mesh itself, or one computed on
        a decimated proxy and lifted to the mesh (:mod:`spectral_relief.prolongation`).
        ``auto`` takes the exact basis up to 60,000 vertices.
    proxy_vertices : int, default 20000
        Reduced solver: target vertex count of the proxy (>= 100).
    proxy_method : {"clustering", "clustering+quadric", "quadric"}, default "clustering"
        Reduced solver: how the proxy is decimated (vertex clustering is O(n);
        quadric edge collapse is better and much slower on large meshes).
    refine : int, optional
        Reduced solver: two-level cycles after the m x m solve, each an exact
        solve of the full soft system on a patch around every attenuation
        point followed by a correction of the basis coefficients
        (:meth:`spectral_relief.reduced.ReliefSession`); they restore the
        sharp part of each point's response that no low-frequency basis
        holds.  0: the plain Galerkin solution.  None (default): 2 with an
        exact basis, 0 with a proxy basis (whose error is the lifted
        functions' kinks everywhere, which the patches do not reach: at 2.2M
        vertices 2 cycles cost 7 s on the first solve, 1.6 s once the patch
        factors are cached, and moved the depth metrics by under 1%).
    refine_patch : float, default 2.0
        Reduced solver: vertices per refinement patch, in multiples of
        n / basis_size (> 0; at most 4000 vertices per patch).
    """

    k: int = 64
    beta: float | Sequence[float] = 0.1
    view: str | Sequence[float] = "front"
    viewpoint: Sequence[float] | None = None
    perspective: bool = True
    vanishing: Sequence[float] | None = None
    perspective_strength: float = 0.2
    plane_offset: float = 0.0
    depth: float | None = None
    width: float | None = None
    base: float | None = None
    laplacian: str = "uniform"
    constraints: str = "hard"
    weight: float = 10.0
    connect: str = "none"
    pseudo_weight: float = 0.1
    seed: int = 0
    visibility_tol: float = 1e-4
    detail_scale: float = 0.02
    reseat: bool = True
    solid_resolution: int = 512
    backend: str = "auto"
    solver: str = "full"
    basis_size: int = 300
    spectral_compression: float = 0.0
    basis: str = "auto"
    proxy_vertices: int = 20000
    proxy_method: str = "clustering"
    refine: int | None = None
    refine_patch: float = 2.0

    def validate(self) -> "ReliefParams":
        """Check every field; raise ParameterError naming the first bad one."""
        def positive(name, v, allow_none=True):
            if v is None and allow_none:
                return
            if not (isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be > 0, got {v!r}")

        if not isinstance(self.k, (int, np.integer)) or self.k < 1:
            raise ParameterError(f"k must be an integer >= 1, got {self.k!r}")
        b = np.asarray(self.beta, dtype=np.float64)
        if b.ndim > 1 or (b.ndim == 1 and b.size != self.k):
            raise ParameterError(f"beta must be one number or k = {self.k} numbers, got {b.size}")
        if not np.all(np.isfinite(b)) or np.any(b <= 0):
            raise ParameterError(f"beta must be > 0, got {self.beta!r}")
        for name in ("depth", "width", "base"):
            positive(name, getattr(self, name))
        positive("weight", self.weight, allow_none=False)
        positive("pseudo_weight", self.pseudo_weight, allow_none=False)
        positive("visibility_tol", self.visibility_tol, allow_none=False)
        positive("detail_scale", self.detail_scale, allow_none=False)
        if not 0.0 < self.perspective_strength < 1.0:
            raise ParameterError(f"perspective_strength must be in (0, 1), got {self.perspective_strength}")
        if not 0.0 <= self.plane_offset < 1.0:
            raise ParameterError(f"plane_offset must be in [0, 1), got {self.plane_offset}")
        for name, allowed in (("laplacian", ("uniform", "cotan")), ("constraints", ("hard", "soft")),
                              ("connect", ("none", "nearest")),
                              ("backend", ("auto", "cholmod", "superlu")),
                              ("solver", ("full", "reduced")),
                              ("basis", ("auto", "exact", "proxy")),
                              ("proxy_method", ("clustering", "clustering+quadric", "quadric"))):
            if getattr(self, name) not in allowed:
                raise ParameterError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not isinstance(self.basis_size, (int, np.integer)) or self.basis_size < 1:
            raise ParameterError(f"basis_size must be an integer >= 1, got {self.basis_size!r}")
        if self.refine is not None and (not isinstance(self.refine, (int, np.integer)) or self.refine < 0):
            raise ParameterError(f"refine must be an integer >= 0, got {self.refine!r}")
        positive("refine_patch", self.refine_patch, allow_none=False)
        if not isinstance(self.proxy_vertices, (int, np.integer)) or self.proxy_vertices < 100:
            raise ParameterError(f"proxy_vertices must be an integer >= 100, got {self.proxy_vertices!r}")
        s = self.spectral_compression
        if not (isinstance(s, (int, float, np.floating, np.integer)) and 0.0 <= s <= 1.0):
            raise ParameterError(f"spectral_compression must be in [0, 1], got {s!r}")
        if self.solver == "full" and s > 0:
            raise ParameterError("spectral_compression needs solver='reduced' (the full solve "
                                 "has no spectral basis)")
        if int(self.solid_resolution) < 8:
            raise ParameterError(f"solid_resolution must be >= 8, got {self.solid_resolution}")
        return self


@dataclass(frozen=True)
class ReliefResult:
    """What :func:`high_relief` returns.

    Attributes
    ----------
    surface : Mesh
        The relief surface, clipped at the plane, within the depth budget, in
        the relief frame and the output's units (mm when ``width`` is given).
    solid : Mesh or None
        The printable solid (when ``base`` is given).
    rotation : (3, 3) float array
    translation : (3,) float array
        The rigid map into the relief frame: ``frame = rotation @ (v - translation)``.
    scale : float
        Model units to output units (1 without ``width``).
    visible : (n,) bool array
        Visibility of each input vertex from the viewpoint.
    attenuation : Attenuation
        The attenuation points (indices into the input's vertices).
    constrained : (c,) int array
        Every constrained vertex (attenuation points plus one per part that
        had none).
    vertex_map : (n,) int array
        Index in ``surface`` of each input vertex, -1 where removed.
    metrics : dict
        DESIGN.md section 9: depth ranges and ratio, visible vertices kept,
        residuals, normal deviation, depth order, counts, timings, peak memory.
    params : ReliefParams
    """

    surface: Mesh
    solid: Mesh | None
    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    visible: np.ndarray
    attenuation: Attenuation
    constrained: np.ndarray
    vertex_map: np.ndarray
    metrics: dict
    params: ReliefParams


def relief_frame(view) -> np.ndarray:
    """Rotation taking input coordinates into the relief frame, where the
    viewer looks along -z; rows are the frame's x, y, z axes."""
    from .raycast import _frame, view_direction

    forward = view_direction(view)
    right, up = _frame(forward, None)
    return np.stack([right, up, -forward])


# -- stages -----------------------------------------------------------------
# high_relief runs these in order; ReliefSession (spectral_relief.reduced)
# keeps the output of the costly ones and re-runs only the cheap ones.


@dataclass(frozen=True, eq=False)
class Scene:
    """Stages 1-3 and the parts: what depends only on the mesh and the view.

    Attributes
    ----------
    n, n_faces : int
        Sizes of the input.
    rotation : (3, 3) float array
        Input to relief frame (before the plane shift).
    viewpoint, vanishing : (3,) float arrays (vanishing None without perspective)
        In the rotated frame, before the plane shift.
    center : (3,) float array
        Bounding-box centre of the referenced vertices, rotated.
    diag : float
        Bounding-box diagonal.
    visible : (n,) bool array
        Visibility of each input vertex.
    sub : (s,) int array
        Input vertices kept (those of parts with a visible vertex).
    faces : (fs, 3) int array
        Faces of the kept parts, indexing ``sub``.
    deformed : (s, 3) float array
        The kept vertices after the forced perspective (rotated frame).
    rotated : (s, 3) float array
        The kept vertices before the perspective (for the metrics).
    vis, part : (s,) arrays
        Visibility and part label of each kept vertex.
    nparts, nparts_all, dropped_parts : int
    keep_v : (n,) bool array
    timings : dict
    """

    n: int
    n_faces: int
    rotation: np.ndarray
    viewpoint: np.ndarray
    vanishing: np.ndarray | None
    center: np.ndarray
    diag: float
    visible: np.ndarray
    sub: np.ndarray
    faces: np.ndarray
    deformed: np.ndarray
    rotated: np.ndarray
    vis: np.ndarray
    part: np.ndarray
    nparts: int
    nparts_all: int
    dropped_parts: int
    keep_v: np.ndarray
    timings: dict

    @property
    def nvis(self) -> int:
        return int(self.visible.sum())


def prepare_scene(V, F, p: ReliefParams, say=None) -> Scene:
    """Stages 1-3: relief frame, forced perspective, visibility, parts.

    Depends on ``view``, ``viewpoint``, ``perspective``, ``vanishing``,
    ``perspective_strength`` and ``visibility_tol`` only.
    """
    V, F = check_mesh_arrays(V, F)
    if F.shape[0] == 0:
        raise MeshError("the scene has no faces")
    n = V.shape[0]
    timings: dict[str, float] = {}
    say = say or (lambda stage: None)
    clock = time.perf_counter

    # 1. Relief frame: rotate so the viewer looks along -z.
    t0 = clock()
    say("frame")
    R = relief_frame(p.view)
    Vr = V @ R.T
    referenced = np.zeros(n, bool)
    referenced[F.reshape(-1)] = True
    lo, hi = Vr[referenced].min(0), Vr[referenced].max(0)
    diag = float(np.linalg.norm(hi - lo))
    if diag == 0:
        raise MeshError("the scene has no extent (all vertices coincide)")
    center = 0.5 * (lo + hi)
    if p.viewpoint is not None:
        u = R @ _point(p.viewpoint, "viewpoint")
    else:
        u = np.array([center[0], center[1], hi[2] + 2.5 * diag])
    if u[2] <= hi[2] + 1e-9 * diag:
        raise ParameterError(
            "the viewpoint is inside or behind the scene: it must be in front of every vertex "
            f"along the view direction (its depth {u[2]:.6g} <= the scene's front {hi[2]:.6g})")

    # 2. Forced perspective.
    if p.perspective:
        if p.vanishing is not None:
            a = R @ _point(p.vanishing, "vanishing point")
        else:
            a = vanishing_point_for_strength(center[:2], u[2] - lo[2], p.perspective_strength)
            a[2] += lo[2]
        if abs(a[2] - u[2]) <= 1e-12 * diag:
            raise ParameterError("the vanishing point is at the viewpoint's depth (a_z == u_z); "
                                 "put it behind the relief plane")
        if a[2] > u[2]:
            raise ParameterError("the vanishing point is in front of the viewpoint; put it "
                                 "behind the relief plane, on the far side of the scene")
        Vp = forced_perspective(Vr, viewpoint=u, vanishing=a)
    else:
        a = None
        Vp = Vr.copy()
    timings["frame_perspective"] = clock() - t0

    # 3. Visibility.
    t0 = clock()
    say("visibility")
    visible = visible_vertices(Vp, F, u, tol=p.visibility_tol)
    nvis = int(visible.sum())
    if nvis == 0:
        raise MeshError("no vertex is visible from the viewpoint; check the view direction")
    timings["visibility"] = clock() - t0

    # Parts: edge-connected components of the faces (as MeshLab counts them);
    # parts with no visible vertex are dropped.
    from .topology import face_components

    nparts_all, face_part = face_components(n, F)
    part_visible = np.zeros(nparts_all, bool)
    part_visible[face_part[visible[F].any(axis=1)]] = True
    dropped_parts = int(np.count_nonzero(~part_visible))
    keep_f = part_visible[face_part]
    keep_v = np.zeros(n, bool)
    keep_v[F[keep_f].reshape(-1)] = True
    sub = np.flatnonzero(keep_v)
    old2new = np.full(n, -1, np.int64)
    old2new[sub] = np.arange(sub.size)
    Fs = old2new[F[keep_f]]
    # A part label per vertex (a vertex shared by two parts takes one of them).
    face_part_s = np.unique(face_part[keep_f], return_inverse=True)[1].reshape(-1)
    nparts = int(face_part_s.max()) + 1
    comp_s = np.empty(sub.size, np.int64)
    comp_s[Fs.reshape(-1)] = np.repeat(face_part_s, 3)
    return Scene(n=n, n_faces=int(F.shape[0]), rotation=R, viewpoint=u, vanishing=a,
                 center=center, diag=diag, visible=visible, sub=sub, faces=Fs,
                 deformed=Vp[sub], rotated=Vr[sub], vis=visible[sub], part=comp_s,
                 nparts=nparts, nparts_all=int(nparts_all), dropped_parts=dropped_parts,
                 keep_v=keep_v, timings=timings)


def place_plane(scene: Scene, plane_offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The relief plane: behind the deepest visible point, moved by the offset.

    Returns
    -------
    shift : (3,) float array
        Subtracted from the rotated coordinates to put the plane at ``z = 0``.
    Vs : (s, 3) float array
        The deformed scene in the relief frame.
    Vin : (s, 3) float array
        The undeformed scene in the relief frame (for the metrics).
    """
    zvis = scene.deformed[scene.vis, 2]
    z_plane = float(zvis.min() + plane_offset * (zvis.max() - zvis.min()))
    shift = np.array([scene.center[0], scene.center[1], z_plane])
    return shift, scene.deformed - shift, scene.rotated - shift


@dataclass(frozen=True, eq=False)
class Constraints:
    """Stages 4-5 and the part rule of 7: constrained vertices and their targets.

    Attributes
    ----------
    attenuation : Attenuation
        Indices into the kept vertices.
    vertices : (c,) int array
        Attenuation points plus one vertex per part that had none.
    depth : (c,) float array
        Their target depths.
    extra : (e,) int array
        The per-part extra vertices.
    """

    attenuation: Attenuation
    vertices: np.ndarray
    depth: np.ndarray
    extra: np.ndarray

    def targets(self, Vs: np.ndarray) -> np.ndarray:
        """(c, 3) target positions: x and y stay, depth migrated."""
        return np.column_stack([Vs[self.vertices, 0], Vs[self.vertices, 1], self.depth])


def attenuation_constraints(Vs: np.ndarray, scene: Scene, p: ReliefParams,
                            labels: np.ndarray | None = None) -> tuple[Constraints, np.ndarray]:
    """Stages 4-5: k-means clusters (unless ``labels`` is given), attenuation
    points, migration, and a constraint for every part that got none.

    Returns the constraints and the cluster labels (reusable for the same
    ``k`` and ``seed``)."""
    zs = Vs[:, 2]
    vis_s, comp_s = scene.vis, scene.part
    if labels is None:
        labels = cluster_xy(Vs[:, :2], p.k, seed=p.seed)
    att = migrate(np.maximum(zs, 0.0), labels, vis_s, p.k, beta=p.beta)
    C = att.vertices
    C_depth = att.new_depth
    # 7. Every part gets at least one constraint: its visible vertex closest
    # to the plane, migrated with its cluster's factor.
    has = np.zeros(scene.nparts, bool)
    has[comp_s[C]] = True
    extra_v = np.zeros(0, np.int64)
    if not has.all():
        vi = np.flatnonzero(vis_s & ~has[comp_s])
        o = np.lexsort((vi, zs[vi], comp_s[vi]))
        cs = comp_s[vi][o]
        extra_v = vi[o][np.r_[True, cs[1:] != cs[:-1]]]
        cl_f = np.zeros(p.k)
        cl_f[att.clusters] = att.f
        beta_k = np.broadcast_to(np.asarray(p.beta, float), (p.k,))
        lab = labels[extra_v]
        extra_depth = (1.0 - cl_f[lab]) * beta_k[lab] * np.maximum(zs[extra_v], 0.0)
        C = np.concatenate([C, extra_v])
        C_depth = np.concatenate([C_depth, extra_depth])
    return Constraints(attenuation=att, vertices=C, depth=C_depth, extra=extra_v), labels


def pseudo_edges(Vs: np.ndarray, scene: Scene, cons: Constraints, p: ReliefParams):
    """Pseudo-edge pairs and the offsets to keep along them (None without ``connect``)."""
    if p.connect != "nearest" or scene.nparts <= 1:
        return None, None
    pairs = nearest_component_pairs(Vs, scene.part)
    # Keep the parts' relative placement as the migration would scale it.
    zs = Vs[:, 2]
    ratio = float(np.median(cons.depth / np.maximum(zs[cons.vertices], 1e-12 * scene.diag)))
    offsets = Vs[pairs[:, 0]] - Vs[pairs[:, 1]]
    offsets[:, 2] *= min(max(ratio, 0.0), 1.0)
    return pairs, offsets


def anchor_lost_parts(X: np.ndarray, Vs: np.ndarray, scene: Scene, cons: Constraints,
                      labels: np.ndarray, p: ReliefParams) -> Constraints | None:
    """A visible part that the solve left wholly behind the plane would vanish:
    the constraints with it anchored by its visible vertex nearest the viewer
    at beta times its depth, or None when no part is lost."""
    comp_s, vis_s, C = scene.part, scene.vis, cons.vertices
    zs = Vs[:, 2]
    part_front = np.full(scene.nparts, -np.inf)
    np.maximum.at(part_front, comp_s, X[:, 2])
    lost = np.flatnonzero(part_front <= 0)
    if not lost.size:
        return None
    vi = np.flatnonzero(vis_s & np.isin(comp_s, lost) & ~np.isin(np.arange(Vs.shape[0]), C))
    o = np.lexsort((vi, -zs[vi], comp_s[vi]))
    cs = comp_s[vi][o]
    anchors = vi[o][np.r_[True, cs[1:] != cs[:-1]]] if vi.size else vi
    if not anchors.size:
        return None
    beta_k = np.broadcast_to(np.asarray(p.beta, float), (p.k,))
    return replace(cons, vertices=np.concatenate([C, anchors]),
                   depth=np.concatenate([cons.depth, beta_k[labels[anchors]] * np.maximum(zs[anchors], 0)]))


def relief_laplacian(Vs: np.ndarray, Fs: np.ndarray, kind: str) -> sp.csr_matrix:
    """The operator of the differential coordinates (``ReliefParams.laplacian``)."""
    from .laplacian import cotangent_laplacian, uniform_laplacian

    return (uniform_laplacian if kind == "uniform" else cotangent_laplacian)(Vs, Fs)


def _solve_full(L, delta, Vs, scene, cons, labels, p):
    """Stage 6 with the full sparse system (:class:`ConstrainedSolver`)."""
    from .solve import ConstrainedSolver

    pseudo, offsets = pseudo_edges(Vs, scene, cons, p)

    def run(c):
        solver = ConstrainedSolver(L, c.vertices, mode=p.constraints, weight=p.weight,
                                   backend=p.backend, pseudo_edges=pseudo,
                                   pseudo_weight=p.pseudo_weight)
        return solver, solver.solve(delta, c.targets(Vs), pseudo_offsets=offsets)

    solver, X = run(cons)
    anchored = 0
    more = anchor_lost_parts(X, Vs, scene, cons, labels, p)
    if more is not None:
        anchored = int(more.vertices.size - cons.vertices.size)
        cons = more
        solver, X = run(cons)
    info = {"backend": solver.backend, "pseudo_edges": 0 if pseudo is None else int(pseudo.shape[0]),
            "parts_anchored": anchored}
    return X, cons, info


def finish_relief(X: np.ndarray, *, scene: Scene, p: ReliefParams, shift: np.ndarray,
                  Vin: np.ndarray, L, delta: np.ndarray, cons: Constraints, solve_info: dict,
                  timings: dict, compressor=None, cache: dict | None = None,
                  say=None, light: bool = False) -> ReliefResult:
    """Stages 8-10 and the metrics: scale, depth budget, clip, solid.

    ``compressor(X, Fs, depth)`` (``depth`` None without a budget) replaces
    :func:`compress_depth` (the reduced solver compresses in its basis, with
    its spectral compression strength).  ``cache`` keeps
    what depends on the geometry only (edges, input normals) across calls.
    ``light`` skips the costly metrics (residuals, normal deviation, depth
    order: reported as None), for interactive re-solves.
    """
    say = say or (lambda stage: None)
    clock = time.perf_counter
    cache = {} if cache is None else cache
    Fs = scene.faces
    n = scene.n
    recon_residual = None if light else _m.differential_residual(L, X, delta)

    # Re-seat the result on the plane (see ReliefParams.reseat).
    lift = 0.0
    if p.reseat and p.plane_offset == 0.0 and scene.vis.any():
        zmin_vis = float(X[scene.vis, 2].min())
        if zmin_vis < 0:
            lift = -zmin_vis
            X = X.copy()
            X[:, 2] += lift

    # 10 (scale first, so the budget is in the output's units).
    front = X[:, 2] >= 0
    scale = 1.0
    if p.width is not None:
        xs = X[front, 0] if front.any() else X[:, 0]
        ext = float(xs.max() - xs.min())
        if ext <= 0:
            raise MeshError("the relief has no width to scale")
        scale = p.width / ext

    # 9. Depth budget.
    t0 = clock()
    say("depth budget")
    comp_info = {"applied": False, "base_scale": 1.0, "detail_scale_factor": 1.0}
    Xc = X
    if compressor is not None:
        Xc, comp_info = compressor(X, Fs, None if p.depth is None else p.depth / scale)
    elif p.depth is not None:
        Xc, comp_info = compress_depth(X, Fs, p.depth / scale, detail_scale=p.detail_scale,
                                       backend=p.backend)
    timings["depth_budget"] = clock() - t0

    # 8. Behind the plane: remove, cut at the plane.
    t0 = clock()
    say("clip")
    from .solid import clip_at_plane

    # The scene's faces were validated once; the coordinates come from the
    # solver, and the Mesh made from the result below checks them.
    clip = clip_at_plane(Xc, Fs, check=False)
    if clip.faces.shape[0] == 0:
        raise MeshError("nothing of the relief is left in front of the plane")
    surface = Mesh(clip.vertices * scale, clip.faces)
    timings["clip"] = clock() - t0

    solid = None
    if p.base is not None:
        t0 = clock()
        say("solid")
        from .solid import relief_solid

        Vsol, Fsol = relief_solid(surface.vertices, surface.faces, base=p.base,
                                  resolution=p.solid_resolution)
        solid = Mesh(Vsol, Fsol)
        timings["solid"] = clock() - t0

    # Metrics (DESIGN.md 9), on the input's kept vertices.
    t0 = clock()
    kept = clip.kept
    from .topology import unique_edges

    if "edges" not in cache and not light:
        cache["edges"] = unique_edges(Fs)
        cache["normals_in"] = _m.vertex_normals(Vin, Fs)  # translation-invariant
    vis_s = scene.vis
    nvis = scene.nvis
    z_in = Vin[:, 2]
    in_front = z_in >= 0
    if light:
        diff_res = normal_dev = order = None
    else:
        E, N_in = cache["edges"], cache["normals_in"]
        N_out = _m.vertex_normals(Xc, Fs)
        diff_res = _m.differential_residual(L, Xc, delta, kept)
        normal_dev = _m.normal_deviation(N_in, N_out, kept & vis_s)
        order = _m.depth_order_preserved(E, z_in, Xc[:, 2], kept)
    vis_kept = int(np.count_nonzero(vis_s & kept))
    in_range = _m.depth_range(np.maximum(z_in, 0.0), in_front)
    out_range = float(surface.vertices[:, 2].max() - surface.vertices[:, 2].min())
    vertex_map = np.full(n, -1, np.int64)
    vertex_map[scene.sub] = clip.vertex_map
    a = scene.vanishing
    metrics = {
        "vertices_in": n, "faces_in": scene.n_faces,
        "vertices_out": surface.n_vertices, "faces_out": surface.n_faces,
        "input_depth_range": in_range * scale,
        "output_depth_range": out_range,
        "depth_ratio": out_range / (in_range * scale) if in_range > 0 else float("nan"),
        "visible_vertices": nvis,
        "visible_kept": vis_kept,
        "visible_clipped": nvis - vis_kept - int(np.count_nonzero(scene.visible & ~scene.keep_v)),
        "visible_kept_fraction": vis_kept / nvis,
        "reconstruction_residual": recon_residual,
        "differential_residual": diff_res,
        "normal_deviation": normal_dev,
        "depth_order_preserved": order,
        "attenuation_points": int(cons.attenuation.vertices.size),
        "extra_part_constraints": int(cons.extra.size),
        "parts": scene.nparts_all,
        "parts_anchored": int(solve_info.get("parts_anchored", 0)),
        "parts_dropped_hidden": scene.dropped_parts,
        "pseudo_edges": int(solve_info.get("pseudo_edges", 0)),
        "cut_vertices": clip.cut_vertices,
        "reseat_lift": lift * scale,
        "depth_budget": p.depth,
        "depth_compression": comp_info,
        "scale": scale,
        "units": "mm" if p.width is not None else "model",
        "backend": solve_info.get("backend"),
        "solver": p.solver,
        "vanishing_point_frame": None if a is None else (a - shift).tolist(),
        "viewpoint_frame": (scene.viewpoint - shift).tolist(),
    }
    if "reduced" in solve_info:
        metrics["reduced"] = solve_info["reduced"]
    if solid is not None:
        metrics["solid_vertices"] = solid.n_vertices
        metrics["solid_faces"] = solid.n_faces
    timings["metrics"] = clock() - t0
    metrics["timings"] = timings
    metrics["total_time"] = float(sum(timings.values()))
    metrics["peak_memory_mib"] = _m.PeakMemory.read()

    # Attenuation and constraints as indices into the input's vertices.
    sub = scene.sub
    att_in = replace(cons.attenuation, vertices=sub[cons.attenuation.vertices])
    return ReliefResult(
        surface=surface, solid=solid, rotation=scene.rotation,
        translation=scene.rotation.T @ shift, scale=scale, visible=scene.visible,
        attenuation=att_in, constrained=sub[cons.vertices], vertex_map=vertex_map,
        metrics=metrics, params=p)


def high_relief(V, F, *, params: ReliefParams | None = None,
                progress: Callable[[str], None] | None = None) -> ReliefResult:
    """Turn a 3D scene into a high relief.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The scene, in any placement (see ``params.view``); repair it first
        (:func:`spectral_relief.cleanup.repair`) when it has defects.
    params : ReliefParams, optional
        Defaults give a relief with 64 attenuation points and forced perspective.
        ``solver="reduced"`` solves stage 6 in a truncated spectral basis
        (:mod:`spectral_relief.reduced`); for several solves on one mesh use
        :class:`spectral_relief.reduced.ReliefSession`.
    progress : callable, optional
        Called with the name of each stage as it starts.

    Returns
    -------
    ReliefResult

    Raises
    ------
    ParameterError
        Bad parameters: k < 1 or more than the visible vertices, beta <= 0,
        depth <= 0, the vanishing point at the viewpoint's depth, a viewpoint
        inside or behind the scene, ...
    MeshError
        A mesh with nothing visible from the viewpoint.

    Examples
    --------
    >>> import spectral_relief as sr                                # doctest: +SKIP
    >>> res = high_relief(*sr.load("data/scene.ply"), params=ReliefParams(depth=0.5))
    >>> res.metrics["output_depth_range"] <= 0.5
    True
    """
    p = (params or ReliefParams()).validate()
    if p.solver == "reduced":
        from .reduced import ReliefSession

        return ReliefSession(V, F, params=p, progress=progress).solve()
    say = progress or (lambda stage: None)
    clock = time.perf_counter
    scene = prepare_scene(V, F, p, say)
    if p.k > scene.nvis:
        raise ParameterError(f"k = {p.k} is more than the {scene.nvis} visible vertices; lower k")
    timings = dict(scene.timings)
    shift, Vs, Vin = place_plane(scene, p.plane_offset)

    # 4-5. Attenuation points and migration.
    t0 = clock()
    say("attenuation")
    cons, labels = attenuation_constraints(Vs, scene, p)
    timings["attenuation"] = clock() - t0

    # 6. Reconstruction from differential coordinates.
    t0 = clock()
    say("reconstruction")
    L = relief_laplacian(Vs, scene.faces, p.laplacian)
    delta = L @ Vs
    X, cons, info = _solve_full(L, delta, Vs, scene, cons, labels, p)
    timings["reconstruction"] = clock() - t0
    return finish_relief(X, scene=scene, p=p, shift=shift, Vin=Vin, L=L, delta=delta, cons=cons,
                         solve_info=info, timings=timings, say=say)
