"""Decimation: pymeshlab's quadric edge collapse (quality) or vertex clustering (speed).

:func:`cluster_vertices` is numpy on a uniform grid, O(n), for very large
meshes (DESIGN.md 11).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..errors import MeshError, ParameterError
from ..mesh import Mesh
from ..meshio import meshlab as _meshlab
from .normals import face_areas
from .topology import drop_unreferenced, sorted_triples

__all__ = ["decimate", "cluster_vertices"]


def cluster_vertices(V: np.ndarray, F: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Cluster vertices on a uniform grid (Rossignac and Borrel 1993).

    Every vertex moves to the mean of the (face-referenced) vertices in its
    grid cell; a face survives when its three vertices fall in three
    different cells, once (faces on the same three cells are duplicates,
    whatever their orientation: the first is kept), and has an area; cells
    no surviving face uses are dropped.  O(n) apart from two sorts.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    cell : float
        Edge length of the grid cells (model units), > 0.

    Returns
    -------
    Vc : (q, 3) float array
    Fc : (p, 3) int array

    Raises
    ------
    ParameterError
        When ``cell`` is not positive and finite, or too small for the extent.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not (np.isfinite(cell) and cell > 0):
        raise ParameterError(f"cell size must be positive and finite, got {cell}")
    V, F, _ = drop_unreferenced(V, F)  # they would shift their cells' means
    lo = V.min(axis=0)
    cells_per_axis = np.floor((V.max(axis=0) - lo) / cell) + 1.0
    if not np.all(np.isfinite(cells_per_axis)) or float(np.sum(np.log2(cells_per_axis))) > 62:
        raise ParameterError(
            f"cell size {cell:g} is too small for this mesh's extent; use a larger one")
    ijk = np.floor((V - lo) / cell).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    cells, label = np.unique(key, return_inverse=True)
    q = cells.size
    Fc = label[F]
    Fc = Fc[(Fc[:, 0] != Fc[:, 1]) & (Fc[:, 1] != Fc[:, 2]) & (Fc[:, 0] != Fc[:, 2])]
    srt = sorted_triples(Fc)
    order = np.lexsort((srt[:, 2], srt[:, 1], srt[:, 0]))
    new_row = np.ones(order.size, dtype=bool)
    new_row[1:] = np.any(srt[order[1:]] != srt[order[:-1]], axis=1)
    # the first face of each group of equal rows, in the input order
    first = np.minimum.reduceat(order, np.flatnonzero(new_row)) if order.size else order
    Fc = Fc[np.sort(first)]
    count = np.bincount(label, minlength=q).astype(np.float64)
    Vc: np.ndarray = np.stack(
        [np.bincount(label, weights=V[:, d], minlength=q) for d in range(3)], axis=1)
    Vc /= count[:, None]
    Fc = Fc[face_areas(Vc, Fc) > 0]  # three cells in a row: no area
    Vc, Fc, _ = drop_unreferenced(Vc, Fc)
    return Vc, Fc



def decimate(
    mesh: Mesh,
    *,
    target_faces: int | None = None,
    ratio: float | None = None,
    method: str = "quadric",
    preserve_boundary: bool = True,
    preserve_topology: bool = True,
    cell_size: float | None = None,
) -> Mesh:
    """Reduce the number of faces.

    Parameters
    ----------
    mesh : Mesh
    target_faces : int, optional
        Faces to keep (quadric method).  Exactly one of ``target_faces`` and
        ``ratio`` is given for the quadric method.
    ratio : float, optional
        Fraction of faces to keep, in (0, 1].
    method : {"quadric", "clustering"}
        ``"quadric"``: quadric edge collapse (best quality, O(n log n)).
        ``"clustering"``: vertex clustering on a grid (fast, O(n), lower
        quality; :func:`cluster_vertices`); the cell size is ``cell_size``
        (model units) or is chosen from the target count.
    preserve_boundary, preserve_topology : bool, default True
        Options of the quadric edge collapse.
    cell_size : float, optional
        Cell size for the clustering method.

    Returns
    -------
    Mesh
        The decimated mesh, cleaned of zero-area faces and unreferenced vertices.

    Raises
    ------
    ParameterError
        For missing, conflicting or out-of-range targets.
    """
    if method not in ("quadric", "clustering"):
        raise ParameterError(f"method must be 'quadric' or 'clustering', got {method!r}")
    if target_faces is not None and ratio is not None:
        raise ParameterError("give either target_faces or ratio, not both")
    if ratio is not None:
        if not (0.0 < ratio <= 1.0):
            raise ParameterError(f"ratio must be in (0, 1], got {ratio}")
        target_faces = max(1, int(round(ratio * mesh.n_faces)))
    if target_faces is None and not (method == "clustering" and cell_size):
        raise ParameterError("give target_faces or ratio (or cell_size for clustering)")
    if target_faces is not None and target_faces < 1:
        raise ParameterError(f"target_faces must be >= 1, got {target_faces}")
    if target_faces is not None and target_faces >= mesh.n_faces:
        return mesh
    if method == "clustering":
        if cell_size is None:
            # Faces scale with the square of the cells per unit length; the
            # area over the target face count sets a cell edge.
            area = float(face_areas(mesh.vertices, mesh.faces).sum())
            cell_size = float(np.sqrt(2.0 * area / max(cast(int, target_faces), 1)))
        # Our own clustering, not pymeshlab's: at 2.2M vertices its filter took
        # 7.8 s plus 3.1 s to copy the mesh in; this takes 0.46 s.
        V, F = cluster_vertices(mesh.vertices, mesh.faces, cell_size)
        if F.shape[0] == 0:
            raise MeshError(f"{mesh.name or 'mesh'}: decimation left no faces; ask for more faces")
        return Mesh(V, F, name=mesh.name)
    ms = _meshlab.meshset_from_arrays(mesh.vertices, mesh.faces)
    _meshlab.apply_filter(
        ms, "quadric_decimation", targetfacenum=int(cast(int, target_faces)),
        preserveboundary=preserve_boundary, preservetopology=preserve_topology,
        preservenormal=True, optimalplacement=True, planarquadric=True, autoclean=True)
    _meshlab.apply_filter(ms, "remove_null_faces")
    _meshlab.apply_filter(ms, "remove_unreferenced_vertices")
    V, F = _meshlab.arrays_from_meshset(ms)
    if F.shape[0] == 0:
        raise MeshError(f"{mesh.name or 'mesh'}: decimation left no faces; ask for more faces")
    return Mesh(V, F, name=mesh.name)
