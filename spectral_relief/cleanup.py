"""Mesh repair, decimation and description.

:func:`repair` and :func:`decimate` run pymeshlab filters (through the
:mod:`spectral_relief._meshlab` adapter); :func:`describe` is pure numpy
(:mod:`spectral_relief.topology`) and is checked against pymeshlab's own
topological measures in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _meshlab, topology
from .topology import drop_unreferenced
from .errors import MeshError, ParameterError
from .mesh import Mesh

__all__ = ["describe", "repair", "decimate", "cluster_vertices", "face_areas", "RepairReport",
           "MeshDescription"]


@dataclass(frozen=True)
class MeshDescription:
    """What :func:`describe` reports about a mesh.

    ``genus`` is given for two-manifold meshes with one component
    (``(2 - chi - boundary_loops) / 2``) and is ``None`` otherwise.
    ``components`` counts edge-connected parts, as MeshLab does;
    ``vertex_components`` counts parts joined by shared vertices, which is
    what a Laplacian's null space sees.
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

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area of every triangle, ``(m,)``."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    out = np.empty(F.shape[0])
    # Chunks of 256k faces keep the temporaries small enough to be recycled:
    # 4.4M faces (2.2M-vertex bunny) took 0.45 s so, 1.7 s with whole-array
    # temporaries (fresh pages for each).
    for a in range(0, F.shape[0], 1 << 18):
        f = F[a:a + (1 << 18)]
        e1 = V[f[:, 1]] - V[f[:, 0]]
        e2 = V[f[:, 2]] - V[f[:, 0]]
        out[a:a + f.shape[0]] = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return out


def cluster_vertices(V: np.ndarray, F: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a uniform grid (Rossignac and Borrel 1993).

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
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not (np.isfinite(cell) and cell > 0):
        raise ParameterError(f"cell size must be positive and finite, got {cell}")
    V, F, _ = drop_unreferenced(V, F)  # they would shift their cells' means
    lo = V.min(axis=0)
    cells_per_axis = np.floor((V.max(axis=0) - lo) / cell) + 1.0
    if not np.all(np.isfinite(cells_per_axis)) or float(np.sum(np.log2(cells_per_axis))) > 62:
        raise ParameterError(f"cell size {cell:g} is too small for this mesh's extent; use a larger one")
    ijk = np.floor((V - lo) / cell).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    cells, label = np.unique(key, return_inverse=True)
    q = cells.size
    Fc = label[F]
    Fc = Fc[(Fc[:, 0] != Fc[:, 1]) & (Fc[:, 1] != Fc[:, 2]) & (Fc[:, 0] != Fc[:, 2])]
    srt = _sorted_triples(Fc)
    order = np.lexsort((srt[:, 2], srt[:, 1], srt[:, 0]))
    new_row = np.ones(order.size, dtype=bool)
    new_row[1:] = np.any(srt[order[1:]] != srt[order[:-1]], axis=1)
    # the first face of each group of equal rows, in the input order
    first = np.minimum.reduceat(order, np.flatnonzero(new_row)) if order.size else order
    Fc = Fc[np.sort(first)]
    count = np.bincount(label, minlength=q).astype(np.float64)
    Vc = np.stack([np.bincount(label, weights=V[:, d], minlength=q) for d in range(3)], axis=1)
    Vc /= count[:, None]
    Fc = Fc[face_areas(Vc, Fc) > 0]  # three cells in a row: no area
    Vc, Fc, _ = drop_unreferenced(Vc, Fc)
    return Vc, Fc


def describe(mesh: Mesh) -> MeshDescription:
    """Counts and measures of a mesh: topology, defects, size.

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
        bbox_min=tuple(float(x) for x in lo), bbox_max=tuple(float(x) for x in hi),
        bbox_diagonal=scale, area=float(areas.sum()),
    )


def _boundary_loops(n: int, boundary_edges: np.ndarray) -> int:
    if boundary_edges.shape[0] == 0:
        return 0
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    verts, inv = np.unique(boundary_edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    G = sp.coo_matrix((np.ones(inv.shape[0]), (inv[:, 0], inv[:, 1])), shape=(verts.size,) * 2)
    return int(connected_components(G, directed=False)[0])


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` changed: counts before and after, and per step."""

    vertices_before: int
    faces_before: int
    vertices_after: int
    faces_after: int
    steps: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def _duplicate_rows(A: np.ndarray) -> bool:
    """Whether two rows of ``A`` (float or int, up to 3 columns) are equal.

    A 64-bit hash of each row's bits, sorted: distinct hashes prove distinct
    rows; only when two hashes collide are the rows compared exactly (a
    lexsort).  On the 2.2M-vertex bunny the lexsort alone took 2.6 s.
    """
    if A.shape[0] < 2:
        return False
    if A.dtype.kind == "f":
        bits = np.ascontiguousarray(A, dtype=np.float64) + 0.0  # -0.0 == 0.0: one pattern
    else:
        bits = np.ascontiguousarray(A, dtype=np.int64)
    bits = bits.view(np.uint64)
    h = np.zeros(A.shape[0], np.uint64)
    for c in range(A.shape[1]):  # FNV-style mixing; uint64 arithmetic wraps
        h ^= bits[:, c]
        h *= np.uint64(0x100000001B3)
        h ^= h >> np.uint64(29)
    h.sort()
    if not np.any(h[1:] == h[:-1]):
        return False
    order = np.lexsort(A.T[::-1])
    S = A[order]
    return bool(np.any(np.all(S[1:] == S[:-1], axis=1)))


def _sorted_triples(F: np.ndarray) -> np.ndarray:
    """Each face's indices in increasing order (min, middle, max: no row sort)."""
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    return np.stack([lo, a + b + c - lo - hi, hi], axis=1)


def repair_needed(V: np.ndarray, F: np.ndarray) -> list[str]:
    """The steps of :func:`repair` that would change the mesh, found in numpy.

    Checks what each pymeshlab step of the repair acts on: vertices at the
    same position, faces on the same three vertices, faces of zero area
    (repeated indices included), unreferenced vertices, edges with more than
    two faces and vertices whose faces form more than one fan.  An empty list
    means the repair would return the mesh unchanged, so :func:`repair`
    skips pymeshlab (on a clean 556k-vertex mesh the checks take about half
    of what the pymeshlab passes took).

    Returns
    -------
    list of str
        Names of the steps with something to do (``[]``: none).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = V.shape[0]
    needed = []
    if _duplicate_rows(V):
        needed.append("merge_duplicate_vertices")
    if _duplicate_rows(_sorted_triples(F)):
        needed.append("remove_duplicate_faces")
    if F.size and np.any(face_areas(V, F) == 0.0):
        needed.append("remove_zero_area_faces")
    if np.count_nonzero(np.bincount(F.reshape(-1), minlength=n)) < n:
        needed.append("remove_unreferenced_vertices")
    most, split_fans = topology.edge_checks(n, F)  # one sort of the edges for both
    if most > 2:
        needed.append("repair_non_manifold_edges")
    elif split_fans:
        needed.append("repair_non_manifold_vertices")
    return needed


def repair(
    mesh: Mesh,
    *,
    min_component: int | None = None,
    close_holes: int | None = None,
    max_passes: int = 3,
) -> tuple[Mesh, RepairReport]:
    """Repair a mesh with pymeshlab and report what changed.

    Merges duplicate vertices (exact equality), removes duplicate faces,
    zero-area faces and unreferenced vertices, repairs non-manifold edges (by
    removing faces) and non-manifold vertices (by splitting them), repeating
    the non-manifold repair until none is left (at most ``max_passes``).

    Parameters
    ----------
    mesh : Mesh
    min_component : int, optional
        Remove connected components with fewer faces than this.
    close_holes : int, optional
        Close holes whose boundary has at most this many edges.
    max_passes : int, default 3
        Passes of the non-manifold repair.

    Returns
    -------
    mesh : Mesh
        The repaired mesh (a new object; the input is untouched).
    report : RepairReport
        Vertices and faces removed (or added) per step.

    Raises
    ------
    ParameterError
        For a negative ``min_component`` or ``close_holes``.
    MeshError
        When nothing is left after repair.
    """
    if min_component is not None and min_component < 0:
        raise ParameterError(f"min_component must be >= 0, got {min_component}")
    if close_holes is not None and close_holes < 0:
        raise ParameterError(f"close_holes must be >= 0, got {close_holes}")
    if not min_component and not close_holes and not repair_needed(mesh.vertices, mesh.faces):
        # nothing for pymeshlab to change: skip its copies and passes
        out = Mesh(np.array(mesh.vertices, dtype=np.float64), np.array(mesh.faces),
                   name=mesh.name)
        return out, RepairReport(vertices_before=mesh.n_vertices, faces_before=mesh.n_faces,
                                 vertices_after=out.n_vertices, faces_after=out.n_faces)
    ms = _meshlab.meshset_from_arrays(mesh.vertices, mesh.faces)
    steps: dict[str, dict[str, int]] = {}

    def run(label: str, name: str, **params) -> None:
        m = ms.current_mesh()
        v0, f0 = m.vertex_number(), m.face_number()
        _meshlab.apply_filter(ms, name, **params)
        m = ms.current_mesh()
        dv, df = m.vertex_number() - v0, m.face_number() - f0
        entry = steps.setdefault(label, {"vertices": 0, "faces": 0})
        entry["vertices"] += dv
        entry["faces"] += df

    run("merge_duplicate_vertices", "remove_duplicate_vertices")
    run("remove_duplicate_faces", "remove_duplicate_faces")
    run("remove_zero_area_faces", "remove_null_faces")
    run("remove_unreferenced_vertices", "remove_unreferenced_vertices")
    for _ in range(max(1, max_passes)):
        run("repair_non_manifold_edges", "repair_non_manifold_edges", method="Remove Faces")
        run("repair_non_manifold_vertices", "repair_non_manifold_vertices", vertdispratio=0.0)
        run("remove_unreferenced_vertices", "remove_unreferenced_vertices")
        tm = _meshlab.topological_measures(ms)
        if tm["non_two_manifold_edges"] == 0 and tm["non_two_manifold_vertices"] == 0:
            break
    if min_component:
        run("remove_small_components", "remove_small_components",
            mincomponentsize=int(min_component), removeunref=True)
    if close_holes:
        run("close_holes", "close_holes", maxholesize=int(close_holes))
    V, F = _meshlab.arrays_from_meshset(ms)
    if F.shape[0] == 0:
        raise MeshError(f"{mesh.name or 'mesh'}: nothing is left after repair "
                        "(every face was degenerate or removed)")
    out = Mesh(V, F, name=mesh.name)
    report = RepairReport(
        vertices_before=mesh.n_vertices, faces_before=mesh.n_faces,
        vertices_after=out.n_vertices, faces_after=out.n_faces,
        steps={k: v for k, v in steps.items() if v["vertices"] or v["faces"]},
    )
    return out, report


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
            cell_size = float(np.sqrt(2.0 * area / max(target_faces, 1)))
        # Our own clustering, not pymeshlab's: at 2.2M vertices its filter took
        # 7.8 s plus 3.1 s to copy the mesh in; this takes 0.46 s.
        V, F = cluster_vertices(mesh.vertices, mesh.faces, cell_size)
        if F.shape[0] == 0:
            raise MeshError(f"{mesh.name or 'mesh'}: decimation left no faces; ask for more faces")
        return Mesh(V, F, name=mesh.name)
    ms = _meshlab.meshset_from_arrays(mesh.vertices, mesh.faces)
    _meshlab.apply_filter(
        ms, "quadric_decimation", targetfacenum=int(target_faces),
        preserveboundary=preserve_boundary, preservetopology=preserve_topology,
        preservenormal=True, optimalplacement=True, planarquadric=True, autoclean=True)
    _meshlab.apply_filter(ms, "remove_null_faces")
    _meshlab.apply_filter(ms, "remove_unreferenced_vertices")
    V, F = _meshlab.arrays_from_meshset(ms)
    if F.shape[0] == 0:
        raise MeshError(f"{mesh.name or 'mesh'}: decimation left no faces; ask for more faces")
    return Mesh(V, F, name=mesh.name)
