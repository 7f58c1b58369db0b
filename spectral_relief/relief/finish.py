"""Stages 8-10 of the high relief and its result.

Re-seat, physical size, depth budget, the cut at the plane, the printable solid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, cast

import numpy as np

from ..errors import MeshError
from ..mesh import Mesh
from .attenuation import Attenuation
from .depth_budget import compress_depth
from .occlusion import keep_hidden_behind

if TYPE_CHECKING:
    from ..geometry.solid import ClipResult

__all__ = ["ReliefResult", "reseat", "physical_scale", "cut_and_close", "snap_to_plane",
           "PLANE_SNAP", "HiddenSurface", "CutResult"]


@dataclass(frozen=True)
class ReliefResult:
    """What :func:`~spectral_relief.relief.high_relief` and a session's solve return.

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
        DESIGN.md section 9 and the quality figures (docs/quality.md).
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
    params: object


def reseat(X: np.ndarray, vis: np.ndarray) -> tuple[np.ndarray, float]:
    """Move the relief forward so that its deepest visible vertex is on the plane again.

    Only when the reconstruction sank it behind.

    Parameters
    ----------
    X : (s, 3) float array
        The relief, the plane at z = 0.
    vis : (s,) bool array
        The visible vertices.

    Returns
    -------
    X : (s, 3) float array
        ``X`` itself when nothing moved, else a moved copy.
    lift : float
        How far it moved (>= 0).
    """
    zmin = float(X[vis, 2].min()) if vis.any() else 0.0
    if zmin >= 0:
        return X, 0.0
    X = X.copy()
    X[:, 2] -= zmin
    return X, -zmin


def physical_scale(X: np.ndarray, width: float | None) -> float:
    """Return the scale from model to output units.

    The longer side of the outline in front of the plane, as the viewer sees
    it (x-y extent), becomes ``width``.

    Parameters
    ----------
    X : (s, 3) float array
        The relief, the plane at z = 0.
    width : float or None
        The wanted size; None keeps model units.

    Returns
    -------
    float
        1.0 when ``width`` is None.

    Raises
    ------
    MeshError
        When the relief has no extent in x and y.
    """
    if width is None:
        return 1.0
    front = X[:, 2] >= 0
    P = X[front, :2] if front.any() else X[:, :2]
    ext = float((P.max(0) - P.min(0)).max())
    if ext <= 0:
        raise MeshError("the relief has no width to scale")
    return float(width) / ext


#: Hidden vertices less than this share of the depth behind the plane are put on it
#: (:func:`snap_to_plane`).  The demo's ground rests on the plane, and its hidden
#: part under the torus dips 1 % of the depth behind it: cut, it left a hole that
#: shows past the torus's outline.
PLANE_SNAP = 0.02


def snap_to_plane(X: np.ndarray, movable: np.ndarray, tol: float) -> np.ndarray:
    """Put the ``movable`` vertices less than ``tol`` behind the plane ``z = 0`` on it.

    A surface nearly tangent to the plane (a ground sheet, the flat bottom of
    a hollow) dips a little behind it where it is hidden, and the cut at the
    plane then opens holes in it.  Steep surfaces that cross the plane move by
    at most ``tol`` in a band ``tol / slope`` wide along the cut.

    Parameters
    ----------
    X : (n, 3) float array
    movable : (n,) bool array
        The vertices that may move (the hidden ones: their image does not matter).
    tol : float
        Depth behind the plane within which they snap (>= 0).

    Returns
    -------
    (n, 3) float array
        ``X`` itself when nothing snaps, else a corrected copy.
    """
    z = X[:, 2]
    snap = movable & (z < 0) & (z > -tol)
    if not snap.any():
        return X
    out = X.copy()
    out[snap, 2] = 0.0
    return out


@dataclass(frozen=True, eq=False)
class HiddenSurface:
    """What the occlusion stage needs to keep the hidden surface behind the visible one.

    See :func:`~spectral_relief.relief.occlusion.keep_hidden_behind`.

    Attributes
    ----------
    eye : (3,) float array
        Where the stage casts from, in the frame of the relief.
    clearance : float
        The distance kept behind the visible surface, as a share of the
        visible depth range (at least 1e-3 of it).
    z_ref : (s,) float array
        The depth of each vertex in the input (the deformed scene).
    L_uniform : (s, s) sparse matrix
        The scene's graph Laplacian, which spreads the moves.
    """

    eye: np.ndarray
    clearance: float
    z_ref: np.ndarray
    L_uniform: Any


@dataclass(frozen=True, eq=False)
class CutResult:
    """What the finishing stages (:func:`cut_and_close`) make of a relief.

    Attributes
    ----------
    X : (s, 3) float array
        The compressed relief on the scene's vertices (model units).
    clip : ClipResult
        The relief cut at the plane.
    surface : Mesh
        The clipped surface in output units.
    solid : Mesh or None
        The printable solid in output units, with ``base``.
    grid : tuple or None
        The solid's height grid
        (:func:`~spectral_relief.geometry.solid.front_height_grid`), None without a solid.
    budget : dict
        What the depth budget (and the occlusion stage) did.
    """

    X: np.ndarray
    clip: ClipResult
    surface: Mesh
    solid: Mesh | None
    grid: tuple | None
    budget: dict


def cut_and_close(X: np.ndarray, Fs: np.ndarray, *, scale: float, depth: float | None,
                  detail_scale: float, detail: float, base: float | None, solid_resolution: int,
                  solid: str = "heightfield", split: Callable | None = None, s_max: float = 1.0,
                  couple: np.ndarray | None = None, timings: dict, say: Callable[[str], None],
                  visible: np.ndarray | None = None,
                  hidden: HiddenSurface | None = None) -> CutResult:
    """Run the finishing stages: depth budget, clip at the plane, optional solid.

    ``visible`` (the input's visibility per vertex) puts the hidden vertices
    that lie less than :data:`PLANE_SNAP` of the depth behind the plane onto
    it, so that the cut does not open a sheet that rests on the plane.

    ``hidden`` (it needs ``visible``) moves the hidden vertices the solve
    brought in front of the visible surface back behind it
    (:func:`~spectral_relief.relief.occlusion.keep_hidden_behind`), by
    ``hidden.clearance`` times the visible depth range (at least 1e-3 of it).

    ``solid`` is the kind of printable solid made when ``base`` is given
    (:func:`~spectral_relief.geometry.printable.relief_solid`).

    Parameters
    ----------
    X : (s, 3) float array
        The relief on the scene's vertices, model units, the plane at z = 0.
    Fs : (f, 3) int array
        The scene's faces.
    scale : float
        Model to output units (:func:`physical_scale`).
    depth : float or None
        The depth budget in output units; None for none.
    detail_scale, detail, s_max, split, couple
        As for :func:`~spectral_relief.relief.depth_budget.compress_depth`.
    base : float or None
        Plate thickness of the solid (output units); None for no solid.
    solid_resolution : int
        Grid points on the long side of the solid's top.
    solid : {"heightfield", "undercut"}
        The kind of solid.
    timings : dict
        Stage times are added here.
    say : callable
        Progress messages.
    visible : (s,) bool array, optional
        The input's visibility per vertex.
    hidden : HiddenSurface, optional
        See above; None leaves the hidden vertices where the budget put them.

    Returns
    -------
    CutResult

    Raises
    ------
    MeshError
        When nothing of the relief is left in front of the plane.
    """
    from ..geometry.printable import relief_solid
    from ..geometry.solid import clip_at_plane, front_height_grid

    clock = time.perf_counter
    t0 = clock()
    say("depth budget")
    Xc, info = compress_depth(X, Fs, None if depth is None else depth / scale,
                              detail_scale=detail_scale, detail=detail, s_max=s_max, split=split,
                              couple=couple)
    timings["depth_budget"] = clock() - t0
    if hidden is not None:
        t0 = clock()
        say("occlusion")
        zvis = Xc[visible, 2]
        gap = max(hidden.clearance, 1e-3) * float(zvis.max() - zvis.min())
        # ``hidden`` comes with ``visible``
        Xc, moved = keep_hidden_behind(Xc, Fs, cast(np.ndarray, visible), hidden.eye, gap=gap,
                                       z_ref=hidden.z_ref, L_uniform=hidden.L_uniform)
        info = {**info, "hidden_moved": moved}
        timings["occlusion"] = clock() - t0
    if visible is not None:
        Xc = snap_to_plane(Xc, ~visible, PLANE_SNAP * (depth / scale if depth is not None
                                                       else float(np.ptp(Xc[visible, 2]))))
    t0 = clock()
    say("clip")
    # The scene's faces were validated once; the coordinates come from the
    # solver, and the Mesh made from the result below checks them.
    clip = clip_at_plane(Xc, Fs, check=False)
    if clip.faces.shape[0] == 0:
        raise MeshError("nothing of the relief is left in front of the plane")
    surface = Mesh(clip.vertices * scale, clip.faces)
    timings["clip"] = clock() - t0
    kind, solid_mesh, grid = solid, None, None
    if base is not None:
        t0 = clock()
        say("solid")
        grid = front_height_grid(surface.vertices, surface.faces, solid_resolution)
        Vsol, Fsol = relief_solid(surface.vertices, surface.faces, base=base, kind=kind,
                                  resolution=solid_resolution, grid=grid)
        solid_mesh = Mesh(Vsol, Fsol)
        timings["solid"] = clock() - t0
    return CutResult(X=Xc, clip=clip, surface=surface, solid=solid_mesh, grid=grid, budget=info)
