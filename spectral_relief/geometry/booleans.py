"""Exact 2D and 3D Booleans: the project's one adapter for manifold3d.

manifold3d (the Manifold library, with Clipper2 for polygons) guarantees an
oriented 2-manifold result for every Boolean of manifold inputs, which is
what a printable solid needs.  Every call of the package into it goes through
this module; manifold3d is imported lazily, and its failures are re-raised as
:class:`~spectral_relief.errors.MeshError`.

- :func:`fill_positive`: the region a set of closed 2D paths winds around
  (positive winding), as non-overlapping polygons.
- :func:`triangulate`: a manifold triangulation of 2D polygons.
- :func:`to_solid` / :func:`solid_arrays`: between ``(V, F)`` and a Manifold.
- :func:`prism`, :func:`box`, :func:`union`, :func:`intersection`.
"""

from __future__ import annotations

import numpy as np

from ..errors import DependencyError, MeshError

__all__ = ["manifold_module", "fill_positive", "triangulate", "to_solid", "solid_arrays",
           "prism", "box", "union", "intersection"]


def manifold_module():
    """Import manifold3d on first use.

    Returns
    -------
    module
        The ``manifold3d`` module.

    Raises
    ------
    DependencyError
        When it is not installed.
    """
    try:
        import manifold3d
    except ImportError as exc:  # pragma: no cover - manifold3d is a dependency
        raise DependencyError("printable solids need manifold3d (pip install manifold3d)") from exc
    return manifold3d


def _native(what: str, call, *args):
    m3 = manifold_module()
    try:
        return call(*args)
    except m3.ManifoldError as exc:
        raise MeshError(f"manifold3d could not {what} ({exc})") from exc


def fill_positive(paths) -> list[np.ndarray]:
    """Fill the region that closed 2D paths wind around, by the positive winding rule.

    Parameters
    ----------
    paths : sequence of (k, 2) float arrays
        Closed paths (the last point joins the first); they may cross
        themselves and each other.

    Returns
    -------
    list of (k, 2) float64 arrays
        Non-overlapping contours: outer ones counter-clockwise, holes clockwise.
    """
    m3 = manifold_module()
    paths = [np.ascontiguousarray(p, dtype=np.float64) for p in paths if len(p) >= 3]
    if not paths:
        return []
    # The constructor unites the paths with Clipper2's positive fill rule.
    cs = _native("fill the outline paths", m3.CrossSection, paths)
    return [np.asarray(p, dtype=np.float64) for p in cs.to_polygons()]


def triangulate(polygons) -> np.ndarray:
    """Triangles over 2D polygons (outer counter-clockwise, holes clockwise).

    Parameters
    ----------
    polygons : sequence of (k, 2) float arrays

    Returns
    -------
    (t, 3) int64 array
        Indices into the polygons' points taken in order; the triangles keep
        the direction of every polygon edge, and form a manifold patch even
        when the polygons overlap.
    """
    m3 = manifold_module()
    polys = [np.ascontiguousarray(p, dtype=np.float64) for p in polygons]
    if not polys:
        return np.zeros((0, 3), np.int64)
    return np.asarray(_native("triangulate the polygons", m3.triangulate, polys), dtype=np.int64)


def to_solid(V, F):
    """Make a Manifold from a closed, oriented, edge-manifold triangle mesh.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    manifold3d.Manifold

    Raises
    ------
    MeshError
        When the mesh is not an oriented 2-manifold.
    """
    m3 = manifold_module()
    mesh = m3.Mesh64(np.ascontiguousarray(V, dtype=np.float64),
                     np.ascontiguousarray(F, dtype=np.uint64))
    solid = _native("read the mesh as a solid", m3.Manifold, mesh)
    if solid.status() != m3.Error.NoError:
        raise MeshError(f"the mesh is not a closed oriented manifold ({solid.status().name})")
    return solid


def solid_arrays(solid) -> tuple[np.ndarray, np.ndarray]:
    """Return the arrays ``(V, F)`` of a Manifold.

    Parameters
    ----------
    solid : manifold3d.Manifold

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
        Copies (manifold3d's own arrays are read-only views).

    Raises
    ------
    MeshError
        When manifold3d could not build the solid.
    """
    m3 = manifold_module()
    if solid.status() != m3.Error.NoError:
        raise MeshError(f"manifold3d could not build the solid ({solid.status().name})")
    mesh = _native("evaluate the solid", solid.to_mesh64)
    # Copies: manifold3d's arrays are read-only views of its own buffers.
    V = np.array(np.asarray(mesh.vert_properties)[:, :3], dtype=np.float64, order="C")
    F = np.array(mesh.tri_verts, dtype=np.int64)
    return V, F


def prism(polygons, z0: float, z1: float):
    """Extrude polygons from ``z0`` to ``z1``.

    Parameters
    ----------
    polygons : sequence of (k, 2) float arrays
        Non-overlapping, as :func:`fill_positive` gives them.
    z0, z1 : float
        Bottom and top of the prism, ``z0 < z1``.

    Returns
    -------
    manifold3d.Manifold
    """
    m3 = manifold_module()
    cs = m3.CrossSection([np.ascontiguousarray(p, dtype=np.float64) for p in polygons])
    solid = _native("extrude the outline", m3.Manifold.extrude, cs, float(z1 - z0))
    return solid.translate((0.0, 0.0, float(z0)))


def box(lo, hi):
    """Make the axis-aligned box from ``lo`` to ``hi``.

    Parameters
    ----------
    lo, hi : (3,) float arrays
        Opposite corners, ``lo < hi``.

    Returns
    -------
    manifold3d.Manifold
    """
    m3 = manifold_module()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return _native("make a box", m3.Manifold.cube, tuple(hi - lo)).translate(tuple(lo))


def union(solids):
    """Unite Manifolds.

    Parameters
    ----------
    solids : iterable of manifold3d.Manifold

    Returns
    -------
    manifold3d.Manifold
    """
    m3 = manifold_module()
    return _native("unite the solids", m3.Manifold.batch_boolean, list(solids), m3.OpType.Add)


def intersection(a, b):
    """Intersect two Manifolds.

    Parameters
    ----------
    a, b : manifold3d.Manifold

    Returns
    -------
    manifold3d.Manifold
    """
    return _native("intersect the solids", lambda x, y: x ^ y, a, b)
