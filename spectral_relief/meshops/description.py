"""What a mesh is made of: counts, components, boundary, manifoldness, genus, size.

Pure numpy (:mod:`spectral_relief.meshops.topology`), checked against
pymeshlab's own topological measures in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from ..errors import MeshError
from ..mesh import Mesh, check_mesh_arrays
from . import topology
from .normals import face_areas

__all__ = ["describe", "MeshDescription", "degeneracy", "check_surface"]


@dataclass(frozen=True)
class MeshDescription:
    """What :func:`describe` reports about a mesh.

    ``genus`` is given for two-manifold meshes with one component
    (``(2 - chi - boundary_loops) / 2``) and is ``None`` otherwise.
    ``components`` counts edge-connected parts, as MeshLab does;
    ``vertex_components`` counts parts joined by shared vertices, which is
    what a Laplacian's null space sees.  ``degenerate`` says why the mesh has
    no surface (:func:`degeneracy`), or is ``None``.
    """

    vertices: int
    faces: int
    edges: int
    components: int
    vertex_components: int
    boundary_edges: int
    boundary_loops: int
    non_manifold_edges: int
    faces_on_non_manifold_edges: int
    non_manifold_vertices: int
    unreferenced_vertices: int
    degenerate_faces: int
    duplicate_vertices: int
    is_two_manifold: bool
    is_closed: bool
    genus: int | None
    euler_characteristic: int
    bbox_min: tuple[float, float, float]
    bbox_max: tuple[float, float, float]
    bbox_diagonal: float
    area: float
    degenerate: str | None = None

    def as_dict(self) -> dict:
        """Return the description as a plain dict (for JSON).

        Returns
        -------
        dict
            The fields by name (``dataclasses.asdict``).
        """
        from dataclasses import asdict

        return asdict(self)



def describe(mesh: Mesh) -> MeshDescription:
    """Count and measure a mesh: topology, defects, size.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    MeshDescription
    """
    V, F = mesh.vertices, mesh.faces
    n = V.shape[0]
    edges, counts = topology.edge_face_counts(F)
    n_comp, _ = topology.face_components(n, F)
    vcomp_labels = topology.vertex_components(n, F)[1]
    referenced = np.zeros(n, bool)
    referenced[F.reshape(-1)] = True
    n_vcomp = int(np.unique(vcomp_labels[referenced]).size) if referenced.any() else 0
    boundary = edges[counts == 1]
    nm_edges = int(np.count_nonzero(counts > 2))
    nm_verts = topology.non_manifold_vertex_count(n, F)
    loops = _boundary_loops(n, boundary)
    chi = topology.euler_characteristic(n, F)
    manifold = nm_edges == 0 and nm_verts == 0
    genus = None
    if manifold and n_comp == 1:
        g2 = 2 - chi - loops
        genus = g2 // 2 if g2 >= 0 and g2 % 2 == 0 else None
    areas = face_areas(V, F)
    scale = float(np.linalg.norm(V.max(0) - V.min(0))) if n else 0.0
    degenerate = int(np.count_nonzero(areas <= 1e-14 * max(scale, 1e-300) ** 2))
    dup = n - int(np.unique(V, axis=0).shape[0]) if n else 0
    lo = V.min(axis=0) if n else np.zeros(3)
    hi = V.max(axis=0) if n else np.zeros(3)
    return MeshDescription(
        vertices=n, faces=int(F.shape[0]), edges=int(edges.shape[0]),
        components=n_comp, vertex_components=n_vcomp,
        boundary_edges=int(boundary.shape[0]), boundary_loops=loops,
        non_manifold_edges=nm_edges,
        faces_on_non_manifold_edges=int(counts[counts > 2].sum()),
        non_manifold_vertices=nm_verts,
        unreferenced_vertices=int(n - np.count_nonzero(referenced)),
        degenerate_faces=degenerate, duplicate_vertices=dup,
        is_two_manifold=manifold, is_closed=bool(boundary.shape[0] == 0),
        genus=genus, euler_characteristic=chi,
        bbox_min=cast("tuple[float, float, float]", tuple(float(x) for x in lo)),
        bbox_max=cast("tuple[float, float, float]", tuple(float(x) for x in hi)),
        bbox_diagonal=scale, area=float(areas.sum()),
        degenerate=_degeneracy(V, F, referenced, areas),
    )


def degeneracy(V, F) -> str | None:
    """Why a mesh has no surface to work on, or ``None`` when it has one.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    str or None
        ``"all 4 vertices are at one point"``, ``"all 2 faces have zero
        area"`` or ``"it has no faces"``.
    """
    V, F = check_mesh_arrays(V, F)
    referenced = np.zeros(V.shape[0], bool)
    referenced[F.reshape(-1)] = True
    return _degeneracy(V, F, referenced, face_areas(V, F))


def _degeneracy(V, F, referenced, areas) -> str | None:
    if F.shape[0] == 0:
        return "it has no faces"
    P = V[referenced]
    extent = float(np.linalg.norm(P.max(0) - P.min(0)))
    if extent <= 1e-12 * max(1.0, float(np.abs(P).max())):
        return f"all {P.shape[0]} vertices are at one point"
    # the same relative threshold as describe's count of degenerate faces
    if np.all(areas <= 1e-14 * extent ** 2):
        return f"all {F.shape[0]} faces have zero area"
    return None


def check_surface(V, F, *, name: str | None = None) -> None:
    """Refuse a degenerate mesh (:func:`degeneracy`) with a one-line message.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    name : str, optional
        The file or mesh name the message starts with.

    Raises
    ------
    MeshError
        ``"x.ply: degenerate mesh: all 4 vertices are at one point; ..."``.
    """
    why = degeneracy(V, F)
    if why is not None:
        raise MeshError(f"{name or 'mesh'}: degenerate mesh: {why}; there is no surface to "
                        "work on (check the file's coordinates)")



def _boundary_loops(n: int, boundary_edges: np.ndarray) -> int:
    if boundary_edges.shape[0] == 0:
        return 0
    from scipy.sparse.csgraph import connected_components

    verts, inv = np.unique(boundary_edges, return_inverse=True)
    G = topology.adjacency(verts.size, inv.reshape(-1, 2))
    return int(connected_components(G, directed=False)[0])
