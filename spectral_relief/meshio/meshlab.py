"""The one adapter between spectral_relief and pymeshlab.

Every pymeshlab call of the package goes through this module: filter names
have changed between pymeshlab versions, and one place to fix is enough.
pymeshlab is imported lazily, so importing this module is cheap.
"""

from __future__ import annotations

import numpy as np

from ..errors import DependencyError, SpectralReliefError

__all__ = ["pymeshlab", "error_reason", "meshset_from_arrays", "arrays_from_meshset",
           "apply_filter", "topological_measures", "MeshLabError"]


class MeshLabError(SpectralReliefError, RuntimeError):
    """A pymeshlab filter failed; the original exception is attached as ``__cause__``."""


def pymeshlab():
    """Import and return the pymeshlab module.

    Returns
    -------
    module
        ``pymeshlab``.

    Raises
    ------
    DependencyError
        When pymeshlab is not installed.
    """
    try:
        import pymeshlab as _pml
    except ImportError as exc:  # pragma: no cover - pymeshlab is a hard dependency
        raise DependencyError(
            "pymeshlab is not installed; run tools/setup or 'pip install pymeshlab'") from exc
    return _pml


def meshset_from_arrays(V: np.ndarray, F: np.ndarray):
    """Build a pymeshlab MeshSet holding one mesh made of ``V`` and ``F``.

    Parameters
    ----------
    V : (n, 3) float array
        Vertex coordinates (passed as float64).
    F : (m, 3) int array
        Triangles (passed as int32, as pymeshlab wants).

    Returns
    -------
    pymeshlab.MeshSet
        The new MeshSet; its current mesh is ``(V, F)``.
    """
    pml = pymeshlab()
    ms = pml.MeshSet()
    ms.add_mesh(pml.Mesh(vertex_matrix=np.asarray(V, dtype=np.float64),
                         face_matrix=np.asarray(F, dtype=np.int32)))
    return ms


def arrays_from_meshset(ms, *, compact: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Return the current mesh of ``ms`` as ``(V, F)`` arrays.

    Parameters
    ----------
    ms : pymeshlab.MeshSet
        The MeshSet; its current mesh is compacted in place when ``compact``.
    compact : bool
        Drop the elements that filters marked deleted (after filters).  A freshly
        loaded mesh is read without compaction, so that faces with out-of-range
        indices reach validation instead of vanishing.

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
    """
    m = ms.current_mesh()
    if compact:
        m.compact()
    V = np.array(m.vertex_matrix(), dtype=np.float64)
    F = np.array(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    return V, F


# Filter names across pymeshlab versions: new name first, then the older ones.
_FILTER_ALIASES = {
    "remove_duplicate_vertices": ["meshing_remove_duplicate_vertices", "remove_duplicate_vertices"],
    "remove_duplicate_faces": ["meshing_remove_duplicate_faces", "remove_duplicate_faces"],
    "remove_null_faces": ["meshing_remove_null_faces", "remove_zero_area_faces"],
    "remove_unreferenced_vertices": ["meshing_remove_unreferenced_vertices",
                                     "remove_unreferenced_vertices"],
    "repair_non_manifold_edges": ["meshing_repair_non_manifold_edges",
                                  "repair_non_manifold_edges_by_removing_faces"],
    "repair_non_manifold_vertices": ["meshing_repair_non_manifold_vertices",
                                     "repair_non_manifold_vertices_by_splitting"],
    "remove_small_components": ["meshing_remove_connected_component_by_face_number",
                                "remove_isolated_pieces_wrt_face_num"],
    "close_holes": ["meshing_close_holes", "close_holes"],
    "quadric_decimation": ["meshing_decimation_quadric_edge_collapse",
                           "simplification_quadric_edge_collapse_decimation"],
    "clustering_decimation": ["meshing_decimation_clustering",
                              "simplification_clustering_decimation"],
    "subdivide_midpoint": ["meshing_surface_subdivision_midpoint", "subdivision_surfaces_midpoint"],
    "subdivide_loop": ["meshing_surface_subdivision_loop", "subdivision_surfaces_loop"],
}


def apply_filter(ms, name: str, **params):
    """Run the filter known here as ``name`` on ``ms``, whatever its pymeshlab name.

    Parameters
    ----------
    ms : pymeshlab.MeshSet
        The MeshSet the filter changes.
    name : str
        Our name of the filter (a key of the alias table), or a pymeshlab name.
    **params
        The filter's keyword arguments.

    Returns
    -------
    object
        What the pymeshlab filter returns (often a dict of measures).

    Raises
    ------
    MeshLabError
        When pymeshlab has no such filter or the filter fails.
    """
    for candidate in _FILTER_ALIASES.get(name, [name]):
        fn = getattr(ms, candidate, None)
        if fn is None:
            continue
        try:
            return fn(**params)
        except Exception as exc:  # pymeshlab raises its own PyMeshLabException
            raise MeshLabError(
                f"pymeshlab filter {candidate} failed: {' '.join(str(exc).split())}") from exc
    raise MeshLabError(
        f"this pymeshlab has no filter for {name!r} (tried {_FILTER_ALIASES.get(name)})")


def topological_measures(ms) -> dict:
    """Return pymeshlab's own topological measures of the current mesh.

    Parameters
    ----------
    ms : pymeshlab.MeshSet

    Returns
    -------
    dict
        The measures pymeshlab reports (genus, boundary edges, ...).
    """
    return dict(ms.get_topological_measures())


def error_reason(text: str) -> str:
    """Extract the reason a pymeshlab exception gives, in a few words (for messages).

    Parameters
    ----------
    text : str
        The exception's text.

    Returns
    -------
    str
        Its "Error details" line, else its last line, else "malformed file".
    """
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in lines:
        if ln.lower().startswith("error details:"):
            return ln.split(":", 1)[1].strip().rstrip(".").lower() or "malformed file"
    if lines:
        return lines[-1].rstrip(".")
    return "malformed file"
