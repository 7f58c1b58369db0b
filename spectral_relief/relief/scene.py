"""Stages 1-3 of the high relief: the relief frame, the forced perspective, visibility, parts.

Everything here depends on the mesh and the view only, so a
:class:`~spectral_relief.relief.session.ReliefSession` prepares it once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import MeshError, ParameterError
from ..geometry.autoview import auto_view
from ..geometry.camera import view_basis
from ..mesh import check_mesh_arrays
from .attenuation import visible_vertices
from .perspective import _point, forced_perspective, vanishing_point_for_strength

__all__ = ["Scene", "prepare_scene", "place_plane", "relief_frame", "denoise_depth",
           "relief_laplacian"]

# Below this share of the outline's size the scene has no depth to carve.
FLAT_TOL = 1e-6


def relief_frame(view) -> np.ndarray:
    """Return the rotation into the relief frame.

    Its rows are the frame's x, y, z axes in the input's coordinates; z
    points from the object toward the eye.

    Parameters
    ----------
    view : str or (3,) float array
        A named view (``"front"``, ``"top"``, ...) or the direction from the
        object toward the eye (:func:`spectral_relief.geometry.camera.view_basis`).

    Returns
    -------
    (3, 3) float array
        Orthonormal; ``R @ v`` takes a point into the relief frame.
    """
    forward, right, up = view_basis(view)
    return np.stack([right, up, -forward])


@dataclass(frozen=True, eq=False)
class Scene:
    """Stages 1-3 and the parts.

    Attributes
    ----------
    n, n_faces : int
        Sizes of the input.
    view : str or tuple
        The view used (``auto`` resolved).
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
    edges : (e, 2) int array
        The undirected edges of ``faces`` (:func:`~spectral_relief.meshops.topology.unique_edges`).
    edge_length : float
        Median edge length of the kept faces.
    timings : dict
    view_info : dict
    """

    n: int
    n_faces: int
    view: object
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
    edges: np.ndarray
    edge_length: float
    timings: dict
    view_info: dict

    @property
    def nvis(self) -> int:
        """Number of visible vertices."""
        return int(self.visible.sum())


def prepare_scene(V, F, *, view="auto", viewpoint=None, perspective: bool = True, vanishing=None,
                  perspective_strength: float = 0.05, visibility_tol: float = 1e-4,
                  say=None) -> Scene:
    """Run stages 1-3: relief frame, forced perspective, visibility, parts.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The input mesh.
    view : str or (3,) float array
        The side the viewer stands on; ``"auto"`` picks it
        (:func:`~spectral_relief.geometry.autoview.auto_view`).
    viewpoint : (3,) float array, optional
        The eye, in the input's coordinates (default: on the view axis through
        the centre, 2.5 diagonals in front of the scene).
    perspective : bool
        Apply the forced perspective.
    vanishing : (3,) float array, optional
        The vanishing point (default: from ``perspective_strength``).
    perspective_strength : float
        In (0, 1): how far points on the plane move toward the vanishing point.
    visibility_tol : float
        Tolerance of the visibility test, as a share of the diagonal
        (:func:`~spectral_relief.relief.attenuation.visible_vertices`).
    say : callable, optional
        Progress messages.

    Returns
    -------
    Scene

    Raises
    ------
    MeshError
        No faces, no extent, nothing visible, no depth seen from the view
        (a flat scene seen face on), or no width (a flat scene seen edge-on).
    ParameterError
        A viewpoint inside the scene, a vanishing point at or in front of it.
    """
    V, F = check_mesh_arrays(V, F)
    if F.shape[0] == 0:
        raise MeshError("the scene has no faces")
    n = V.shape[0]
    timings: dict[str, float] = {}
    say = say or (lambda stage: None)
    clock = time.perf_counter

    t0 = clock()
    say("frame")
    view_info: dict = {}
    if isinstance(view, str) and view.strip().lower() == "auto":
        view, view_info = auto_view(V, F)
        view_info["chosen"] = view
    R = relief_frame(view)
    Vr = V @ R.T
    referenced = np.zeros(n, bool)
    referenced[F.reshape(-1)] = True
    lo, hi = Vr[referenced].min(0), Vr[referenced].max(0)
    diag = float(np.linalg.norm(hi - lo))
    if diag == 0:
        raise MeshError("the scene has no extent (all vertices coincide)")
    center = 0.5 * (lo + hi)
    if viewpoint is not None:
        u = R @ _point(viewpoint, "viewpoint")
    else:
        u = np.array([center[0], center[1], hi[2] + 2.5 * diag])
    if u[2] <= hi[2] + 1e-9 * diag:
        raise ParameterError(
            "the viewpoint is inside or behind the scene: it must be in front of every vertex "
            f"along the view direction (its depth {u[2]:.6g} <= the scene's front {hi[2]:.6g})")
    if perspective:
        if vanishing is not None:
            a = R @ _point(vanishing, "vanishing point")
        else:
            a = vanishing_point_for_strength(center[:2], u[2] - lo[2], perspective_strength)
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

    t0 = clock()
    say("visibility")
    visible = visible_vertices(Vp, F, u, tol=visibility_tol)
    nvis = int(visible.sum())
    if nvis == 0:
        raise MeshError("no vertex is visible from the viewpoint; check the view direction")
    zvis = Vr[visible, 2]
    size = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    if float(zvis.max() - zvis.min()) <= FLAT_TOL * size:
        raise MeshError(
            f"the scene is flat seen from the view {_view_name(view)}: its visible depth range "
            f"is {float(zvis.max() - zvis.min()):.3g}, below {FLAT_TOL:g} of its size "
            f"({size:.6g}); nothing to carve: choose a view from the side (--view)")
    # A flat figure seen edge-on has depth but no image: its outline is a line.
    xy = Vp[visible, :2]
    thin = float((xy.max(0) - xy.min(0)).min())
    if thin <= FLAT_TOL * size:
        raise MeshError(
            f"the scene is flat seen edge-on from the view {_view_name(view)}: its outline is "
            f"{thin:.3g} wide, below {FLAT_TOL:g} of its size ({size:.6g}); nothing to see: "
            "choose a view facing it (--view)")
    timings["visibility"] = clock() - t0

    # Parts: edge-connected components of the faces (as MeshLab counts them);
    # parts with no visible vertex are dropped.
    from ..meshops.topology import edges_and_face_components, unique_edges

    t0 = clock()
    say("parts")
    E_all, nparts_all, face_part = edges_and_face_components(n, F)
    part_visible = np.zeros(nparts_all, bool)
    part_visible[face_part[visible[F].any(axis=1)]] = True
    dropped_parts = int(np.count_nonzero(~part_visible))
    keep_f = part_visible[face_part]
    keep_v = np.zeros(n, bool)
    keep_v[F[keep_f].reshape(-1)] = True
    sub = np.flatnonzero(keep_v)
    if sub.size == n and keep_f.all():  # nothing dropped: the scene's faces are F
        Fs, E = F.copy(), E_all
    else:
        old2new = np.full(n, -1, np.int64)
        old2new[sub] = np.arange(sub.size)
        Fs = old2new[F[keep_f]]
        E = unique_edges(Fs)
    face_part_s = np.unique(face_part[keep_f], return_inverse=True)[1].reshape(-1)
    nparts = int(face_part_s.max()) + 1
    comp_s = np.empty(sub.size, np.int64)
    comp_s[Fs.reshape(-1)] = np.repeat(face_part_s, 3)
    Vsub = Vp[sub]
    h = float(np.median(np.linalg.norm(Vsub[E[:, 0]] - Vsub[E[:, 1]], axis=1)))
    timings["parts"] = clock() - t0
    return Scene(n=n, n_faces=int(F.shape[0]), view=view, rotation=R, viewpoint=u, vanishing=a,
                 center=center, diag=diag, visible=visible, sub=sub, faces=Fs,
                 deformed=Vsub, rotated=Vr[sub], vis=visible[sub], part=comp_s,
                 nparts=nparts, nparts_all=int(nparts_all), dropped_parts=dropped_parts,
                 keep_v=keep_v, edges=E, edge_length=h, timings=timings, view_info=view_info)


def _view_name(view) -> str:
    if isinstance(view, str):
        return repr(view)
    return ",".join(f"{float(x):g}" for x in np.asarray(view).reshape(-1))


def denoise_depth(z: np.ndarray, L_uniform, length: float) -> np.ndarray:
    """Smooth a depth field over ``length`` edges by implicit heat diffusion.

    Solves ``(I + length^2 L) z' = z`` with the uniform Laplacian by
    Jacobi-preconditioned conjugate gradients: the system's condition number
    is at most ``1 + 2 length^2 max_degree``, so a few dozen products suffice
    and no factorisation is needed.  The filter ``1 / (1 + t lambda)`` passes
    the low frequencies (the shape) and damps the vertex-scale ones (scan
    noise); constants pass unchanged.

    Parameters
    ----------
    z : (s,) float array
        The depths.
    L_uniform : (s, s) sparse matrix
        The uniform (graph) Laplacian of the scene.
    length : float
        Smoothing length in edges; 0 or less returns ``z`` itself.

    Returns
    -------
    (s,) float array
    """
    if length <= 0:
        return z
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, cg
    from threadpoolctl import threadpool_limits

    t = float(length) ** 2
    A = sp.identity(L_uniform.shape[0], format="csr") + t * L_uniform
    dinv = 1.0 / A.diagonal()
    pre = LinearOperator(A.shape, matvec=lambda x: dinv * x, dtype=np.float64)
    with threadpool_limits(limits=1, user_api="blas"):  # see depth_budget.heat_base
        out, _ = cg(A, z, x0=z.copy(), rtol=1e-8, atol=0.0, M=pre, maxiter=500)
    return out


def place_plane(scene: Scene, plane_offset: float, deformed: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Place the relief plane behind the deepest visible point, moved by the offset.

    Parameters
    ----------
    scene : Scene
    plane_offset : float
        In [0, 1): share of the visible depth range the plane moves into the scene.
    deformed : (s, 3) float array, optional
        The deformed scene to place (default ``scene.deformed``; a denoised copy).

    Returns
    -------
    shift : (3,) float array
        Subtracted from the rotated coordinates to put the plane at ``z = 0``.
    Vs : (s, 3) float array
        The deformed scene in the relief frame.
    Vin : (s, 3) float array
        The undeformed scene in the relief frame (for the metrics).
    """
    Vd = scene.deformed if deformed is None else deformed
    zvis = Vd[scene.vis, 2]
    z_plane = float(zvis.min() + plane_offset * (zvis.max() - zvis.min()))
    shift = np.array([scene.center[0], scene.center[1], z_plane])
    return shift, Vd - shift, scene.rotated - shift


def relief_laplacian(Vs: np.ndarray, Fs: np.ndarray, kind: str, edges=None):
    """Build the operator of the differential coordinates (``ReliefParams.laplacian``).

    Parameters
    ----------
    Vs : (s, 3) float array
        The deformed scene.
    Fs : (f, 3) int array
    kind : {"uniform", "cotan"}
        The graph Laplacian, or the cotangent Laplacian of ``Vs``.
    edges : (e, 2) int array, optional
        The unique edges of ``Fs``, when known (the uniform one uses them).

    Returns
    -------
    (s, s) sparse matrix
        Positive semi-definite.
    """
    from ..operators.laplacian import cotangent_laplacian, uniform_laplacian

    if kind == "uniform":
        return uniform_laplacian(Vs, Fs, edges=edges)
    return cotangent_laplacian(Vs, Fs)
