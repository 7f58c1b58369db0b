"""Large benchmark meshes made from the shared scans, cached in a scratch folder.

``subdivided("stanford-bunny.obj", 500_000, scratch)`` returns the path of a
binary PLY made by Loop subdivision of ``../shared/meshes/stanford-bunny.obj``
with the number of iterations whose vertex count is closest (in ratio) to the
target (each iteration multiplies the vertex count by about 4, so the
35,947-vertex bunny gives ~0.57M vertices after 2 iterations and ~2.3M after 3).  The file is
made once and reused by every benchmark (its name records the source and the
number of iterations); it is written atomically, so a run that is interrupted
leaves no half-written mesh.  Generated meshes are never committed.

Used by the benchmark scripts only (not part of the package), so it may call
pymeshlab directly.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED_MESHES = Path(os.environ.get("SPECTRAL_RELIEF_MESHES", ROOT.parent / "shared" / "meshes"))

__all__ = ["SHARED_MESHES", "shared", "subdivided", "load_arrays", "used_part"]


def shared(name: str) -> Path:
    """Path of a mesh in ``../shared/meshes``; FileNotFoundError when absent."""
    p = SHARED_MESHES / name
    if not p.is_file():
        raise FileNotFoundError(f"{p} not found (set SPECTRAL_RELIEF_MESHES to the shared mesh folder)")
    return p


def _iterations_for(n0: int, target: int) -> int:
    # Loop subdivision multiplies the vertex count by ~4 (V' = V + E, E ~ 3V).
    return max(0, round(math.log(max(target, 1) / n0, 4)))


def subdivided(name: str, target_vertices: int, scratch: Path) -> Path:
    """A Loop-subdivided copy of a shared mesh with about ``target_vertices`` vertices.

    Parameters
    ----------
    name : str
        File name in ``../shared/meshes`` (e.g. ``"stanford-bunny.obj"``, ``"horse.ply"``).
    target_vertices : int
        Wanted vertex count; the result is the subdivision level closest to it
        (within a factor of 2).
    scratch : Path
        Folder for the cached result (created when missing).

    Returns
    -------
    Path
        ``scratch / "<stem>-sub<k>.ply"`` (binary PLY; unreferenced vertices of
        the source removed, so ``k = 0`` is a cleaned copy of the source).
    """
    import pymeshlab

    src = shared(name)
    scratch = Path(scratch)
    scratch.mkdir(parents=True, exist_ok=True)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(src))
    # The bunny holds 1,113 vertices no face uses: each would be a component of
    # its own (a singular Laplacian block), so drop them before subdividing.
    ms.apply_filter("meshing_remove_unreferenced_vertices")
    n0 = ms.current_mesh().vertex_number()
    k = _iterations_for(n0, target_vertices)
    out = scratch / f"{Path(name).stem}-sub{k}.ply"
    if out.is_file():
        return out
    for _ in range(k):
        # threshold 0: subdivide every edge (the default, 1% of the diagonal,
        # leaves short edges alone and the count would stop growing).
        ms.apply_filter("meshing_surface_subdivision_loop", iterations=1,
                        threshold=pymeshlab.PercentageValue(0.0))
    tmp = out.with_name(out.stem + f".{os.getpid()}.tmp.ply")
    ms.save_current_mesh(str(tmp), binary=True, save_vertex_normal=False,
                         save_vertex_color=False, save_face_color=False)
    os.replace(tmp, out)
    return out


def load_arrays(path: Path):
    """``(V, F)`` float64/int64 arrays of a mesh file (project loader when present)."""
    import numpy as np

    try:
        from spectral_relief.meshio.io import load
    except ImportError:
        load = None
    if load is not None:
        m = load(path)
        return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    return (np.ascontiguousarray(m.vertex_matrix(), dtype=np.float64),
            np.ascontiguousarray(m.face_matrix(), dtype=np.int64))


def used_part(V, F):
    """``(V, F)`` without the vertices no face uses (indices renumbered)."""
    from spectral_relief.meshops.topology import drop_unreferenced

    return drop_unreferenced(V, F)[:2]
