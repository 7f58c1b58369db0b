"""Mesh repair through pymeshlab, only where a numpy check finds something to repair.

:func:`repair_needed` checks in numpy what each pymeshlab step acts on;
:func:`repair` runs the steps it finds work for (through the
:mod:`spectral_relief.meshio.meshlab` adapter) and reports what changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MeshError, ParameterError
from ..mesh import Mesh
from ..meshio import meshlab as _meshlab
from . import topology
from .normals import face_areas
from .topology import sorted_triples

__all__ = ["repair", "repair_needed", "RepairReport"]


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` changed: counts before and after, and per step."""

    vertices_before: int
    faces_before: int
    vertices_after: int
    faces_after: int
    steps: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Return the report as a plain dict (for JSON).

        Returns
        -------
        dict
            The fields by name (``dataclasses.asdict``: ``steps`` deep-copied).
        """
        from dataclasses import asdict

        return asdict(self)


def _duplicate_rows(A: np.ndarray) -> bool:
    """Whether two rows of ``A`` (float or int, up to 3 columns) are equal.

    A 64-bit hash of each row's bits, sorted: distinct hashes prove distinct
    rows; only when two hashes collide are the rows compared exactly (a
    lexsort, much slower alone: docs/benchmarks.md, timing notes).
    """
    if A.shape[0] < 2:
        return False
    bits: np.ndarray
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


def repair_needed(V: np.ndarray, F: np.ndarray) -> list[str]:
    """List the steps of :func:`repair` that would change the mesh, found in numpy.

    Checks what each pymeshlab step of the repair acts on: vertices at the
    same position, faces on the same three vertices, faces of zero area
    (repeated indices included), unreferenced vertices, edges with more than
    two faces and vertices whose faces form more than one fan.  An empty list
    means the repair would return the mesh unchanged, so :func:`repair`
    skips pymeshlab (faster than its passes: docs/benchmarks.md, timing notes).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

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
    if _duplicate_rows(sorted_triples(F)):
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
