"""The printable solid of a relief: a relief surface (in front of ``z = 0``) on a backing plate.

Two kinds, both watertight and manifold (made with manifold3d's exact
Booleans, :mod:`~spectral_relief.geometry.booleans`), both on a plate of the
given thickness under ``z = 0`` that spans the relief's x-y bounding box:

- ``"heightfield"`` (:func:`heightfield_solid`, what ``--base`` makes by
  default): the front envelope seen along -z (what the viewer and a 3-axis
  tool see), undercuts filled.  Its heights are sampled on a grid
  (:func:`~spectral_relief.geometry.solid.front_height_grid`), but its outline
  is the relief surface's own (:func:`~spectral_relief.geometry.outline.outline_polygons`):
  the grid's height field is cut by the outline extruded, so the walls are
  vertical and follow the outline, without stair-steps, at any size.
- ``"undercut"`` (:func:`undercut_solid`): the relief surface itself, with
  its overhangs, closed by walls dropped straight down from its boundary
  into the plate, for 3D printing.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError, ParameterError
from ..mesh import check_mesh_arrays
from ..meshops.normals import face_cross
from . import booleans
from .heightfield import heightfield_mesh
from .outline import contour_edges, edge_loops, outline_polygons
from .solid import front_height_grid

__all__ = ["SOLID_KINDS", "relief_solid", "heightfield_solid", "undercut_solid"]

#: The kinds of solid :func:`relief_solid` makes; the first is the default.
SOLID_KINDS = ("heightfield", "undercut")


def _check(V, F, base):
    V, F = check_mesh_arrays(V, F)
    if F.shape[0] == 0:
        raise MeshError("the relief has no faces: nothing to close into a solid")
    if not (np.isfinite(base) and base > 0):
        raise ParameterError(f"base (plate thickness) must be > 0, got {base}")
    return V, F


def _plate(V, base, below=0.0):
    """Make the plate's box under the relief's x-y bounding box, ``below`` deeper than -base."""
    lo, hi = V.min(axis=0), V.max(axis=0)
    return booleans.box((lo[0], lo[1], -base - below), (hi[0], hi[1], 0.0))


def relief_solid(V, F, *, base: float, kind: str = "heightfield", resolution: int = 512,
                 grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Close a relief (in front of ``z = 0``) into a printable solid on a backing plate.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The relief surface, ``z >= 0`` (clip it first).
    base : float
        Plate thickness (> 0), below ``z = 0``.
    kind : {"heightfield", "undercut"}
        :func:`heightfield_solid` or :func:`undercut_solid`.
    resolution, grid
        The height grid of ``"heightfield"`` (see :func:`heightfield_solid`).

    Returns
    -------
    V, F : arrays
        A watertight, manifold, outward-oriented solid.

    Raises
    ------
    ParameterError
        For an unknown kind or a plate thickness <= 0.
    MeshError
        When the relief cannot be closed (see the two kinds).
    """
    if kind == "heightfield":
        return heightfield_solid(V, F, base=base, resolution=resolution, grid=grid)
    if kind == "undercut":
        return undercut_solid(V, F, base=base)
    raise ParameterError(f"solid must be one of {', '.join(SOLID_KINDS)}, got {kind!r}")


def _outline_heights(V, E, pixel):
    """Points along the outline's edges every half pixel, with the surface's height there."""
    E = np.unique(E, axis=0)
    a, b = V[E[:, 0]], V[E[:, 1]]
    seg = np.maximum(np.ceil(np.linalg.norm(b[:, :2] - a[:, :2], axis=1) / (0.5 * pixel)),
                     1).astype(np.int64)
    owner = np.repeat(np.arange(E.shape[0]), seg)
    start = np.cumsum(seg) - seg
    t = (np.arange(owner.size) - start[owner]) / seg[owner]
    return a[owner] + t[:, None] * (b[owner] - a[owner])


def heightfield_solid(V, F, *, base: float, resolution: int = 512,
                      grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Build the relief's front envelope on a plate, with walls on the relief's own outline.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The relief surface, ``z >= 0``.
    base : float
        Plate thickness (> 0), below ``z = 0``.
    resolution : int, default 512
        Height samples on the long side of the x-y bounding box (>= 8).
    grid : tuple, optional
        ``front_height_grid(V, F, resolution)`` when already computed.

    Returns
    -------
    V, F : arrays
        A watertight, manifold, outward-oriented solid: the plate
        (``-base <= z <= 0`` over the relief's x-y bounding box) and on it,
        inside the relief's outline seen from +z, the front envelope
        interpolated between the grid's samples.

    Raises
    ------
    ParameterError
        For ``base <= 0`` or ``resolution < 8``.
    MeshError
        When the relief has no faces or covers no area seen from +z.

    Notes
    -----
    The outline is exact (:func:`~spectral_relief.geometry.outline.outline_polygons`):
    the grid's height field is intersected with the outline extruded
    vertically.  Grid points that no ray hit (outside the outline, or on a
    rim thinner than a cell) take the height of the nearest point of the
    outline's edges, so the walls rise to the surface's height where the
    surface ends, not to a grid neighbour's.

    Each connected part (the :data:`MAX_PARTS` - 1 largest; the rest
    together) is a column of its own, its height field cut by its own
    outline; their union is the front envelope, so the step where one part
    stands in front of another is a vertical wall on the front part's
    outline too.  A step within one part (an ear in front of the head it
    belongs to) is still a slope one cell wide.
    """
    V, F = _check(V, F, base)
    resolution = int(resolution)
    if resolution < 8:
        raise ParameterError(f"resolution must be >= 8, got {resolution}")
    height, mask, pixel, lo = front_height_grid(V, F, resolution) if grid is None else grid
    group = _part_groups(V, F)
    count = int(group.max()) + 1
    pieces = []
    for g in range(count):
        Fg = F if count == 1 else F[group == g]
        E = contour_edges(V, Fg)
        if E.shape[0] == 0:
            continue                     # seen edge-on only: covers no area
        Vt, Ft = _column_grid(V, Fg, E, height, mask, pixel, lo, base, alone=count == 1)
        outline = outline_polygons(V, Fg, edges=E)
        pieces.append(booleans.intersection(
            booleans.to_solid(Vt, Ft),
            booleans.prism(outline, -base, float(Vt[:, 2].max()) + 1.0)))
    if not pieces:
        raise MeshError("the mesh covers no area seen from +z: it has no outline")
    return booleans.solid_arrays(booleans.union(pieces + [_plate(V, base)]))


#: Parts of the relief that :func:`heightfield_solid` cuts on their own outlines;
#: the smaller ones beyond these share one.
MAX_PARTS = 32


def _part_groups(V, F) -> np.ndarray:
    """Group per face: its connected part, the largest MAX_PARTS - 1 on their own."""
    from ..meshops.topology import vertex_components

    count, vlab = vertex_components(V.shape[0], F)
    part = vlab[F[:, 0]]
    if count == 1:
        return np.zeros(F.shape[0], np.int64)
    # Parts by size in faces (unused vertices are parts without faces, last).
    size = np.bincount(part, minlength=count)
    rank = np.empty(count, np.int64)
    rank[np.argsort(-size, kind="stable")] = np.arange(count)
    return np.minimum(rank, MAX_PARTS - 1)[part]


def _column_grid(V, Fg, E, height, mask, pixel, lo, base, *, alone: bool):
    """Build the height field of one part over its bounding box, closed down to -base / 2.

    The box has a cell of margin.

    Where the part is hit, its own front envelope: the grid's 3 x 3 medians
    (``height``, ``mask``) where they are the part's, else a ray cast at the
    part alone (``alone``: the mesh is this part, the medians are its own).
    Elsewhere, the height of the nearest point of its outline's edges, so
    that the cut by its outline leaves a vertical wall.
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    from .raycast import RayCaster

    H, W = height.shape
    used = np.zeros(V.shape[0], bool)
    used[Fg.reshape(-1)] = True         # a mask, not np.unique: 6 s on 9M indices
    plo, phi = V[used].min(axis=0), V[used].max(axis=0)
    # Grid columns j0..j1 and rows i0..i1 (row 0 at the top, y = lo[1] + (H - 1 - i) * pixel)
    # covering the part's box with one cell of margin; they may reach one cell
    # past the grid.
    j0 = int(np.floor((plo[0] - lo[0]) / pixel)) - 1
    j1 = int(np.ceil((phi[0] - lo[0]) / pixel)) + 1
    i0 = H - 1 - (int(np.ceil((phi[1] - lo[1]) / pixel)) + 1)
    i1 = H - 1 - (int(np.floor((plo[1] - lo[1]) / pixel)) - 1)
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    x = lo[0] + pixel * jj
    y = lo[1] + pixel * (H - 1 - ii)
    inside = (ii >= 0) & (ii < H) & (jj >= 0) & (jj < W)
    ic, jc = np.clip(ii, 0, H - 1), np.clip(jj, 0, W - 1)
    med, hit = np.where(inside, height[ic, jc], 0.0), inside & mask[ic, jc]
    if alone:
        h, seen = med, hit
    else:
        top = float(phi[2]) + 1.0
        t, _ = RayCaster(V, Fg).cast(np.stack([x.ravel(), y.ravel(), np.full(x.size, top)], 1),
                                     np.array([0.0, 0.0, -1.0]))
        t = t.reshape(x.shape)
        seen = np.isfinite(t)
        h = np.where(seen, top - np.where(seen, t, 0.0), 0.0)
        # The medians are this part's where every ray of the 3 x 3 pattern
        # could only have hit it: the part is hit at the point and its
        # neighbours, and the envelope is its height there.
        core = ndimage.binary_erosion(seen, np.ones((3, 3), bool), border_value=0)
        same = core & hit & (np.abs(med - h) <= pixel)
        h = np.where(same, med, h)
    P = _outline_heights(V, E, pixel)
    ri, rj = np.nonzero(~seen)
    _, near = cKDTree(P[:, :2]).query(np.stack([x[ri, rj], y[ri, rj]], axis=1))
    h = h.copy()
    h[ri, rj] = P[near, 2]
    h = np.maximum(h, 0.0)
    Vt, Ft = heightfield_mesh(h, pixel_size=pixel, base=float(h.min()) + 0.5 * base)
    Vt[:, 0] += lo[0] + pixel * j0
    Vt[:, 1] += lo[1] + pixel * (H - 1 - i1)
    return Vt, Ft


def undercut_solid(V, F, *, base: float) -> tuple[np.ndarray, np.ndarray]:
    """Close the relief surface itself, undercuts kept, closed and joined to a plate.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        The relief surface, ``z >= 0``, edge-manifold and consistently oriented.
    base : float
        Plate thickness (> 0), below ``z = 0``.

    Returns
    -------
    V, F : arrays
        A watertight, manifold, outward-oriented solid: the plate
        (``-base <= z <= 0`` over the relief's x-y bounding box) and the
        volume the relief surface encloses with it.

    Raises
    ------
    ParameterError
        For ``base <= 0``.
    MeshError
        When the surface has edges with more than two faces, or is not
        consistently oriented.

    Notes
    -----
    Every boundary loop of the surface (the cut at the plane, and free
    boundaries of open scans) is joined by a vertical wall to a copy of it
    half-way into the plate, and that copy is closed by a triangulation
    (manifold3d's, which is manifold even where the projected loops
    overlap).  The closed surface is united with the plate by manifold3d.
    Where the relief's parts pass through each other, the union is still
    manifold; what it keeps between them follows manifold3d's reading of the
    self-intersecting input.
    """
    V, F = _check(V, F, base)
    n = V.shape[0]
    i, j = F.T.reshape(-1), F[:, [1, 2, 0]].T.reshape(-1)
    key = np.minimum(i, j) * np.int64(n) + np.maximum(i, j)
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    per_edge = counts[inv.reshape(-1)]
    if (counts > 2).any():
        raise MeshError(f"the relief surface has {int((counts > 2).sum())} edges with more than "
                        "two faces: the undercut solid needs a manifold surface; "
                        "use --solid heightfield")
    # A front-facing surface has a positive projected area; flip one that faces away.
    if face_cross(V, F)[:, 2].sum() < 0:
        F = F[:, ::-1]
        i, j = j, i
    Eb = np.stack([i[per_edge == 1], j[per_edge == 1]], axis=1)
    Vall, Fall = V, F
    if Eb.shape[0]:
        ring = np.unique(Eb)
        drop = np.full(n, -1, np.int64)
        drop[ring] = n + np.arange(ring.size)
        Vd = V[ring].copy()
        Vd[:, 2] = -0.5 * base
        u, v = Eb[:, 0], Eb[:, 1]
        walls = np.concatenate([np.stack([v, u, drop[u]], 1), np.stack([v, drop[u], drop[v]], 1)])
        # The cap holds each dropped edge reversed (v' -> u'): triangulate the
        # reversed loops, mirrored in y so that they wind counter-clockwise.
        loops = [drop[L[::-1]] for L in edge_loops(Eb)]
        Vall = np.vstack([V, Vd])
        flat = np.concatenate(loops)
        tri = booleans.triangulate([Vall[L, :2] * [1.0, -1.0] for L in loops])
        Fall = np.vstack([F, walls, flat[tri]])
    closed = booleans.to_solid(Vall, Fall)
    return booleans.solid_arrays(booleans.union([closed, _plate(V, base)]))
