"""Shared fixtures: small generated meshes, and the optional real meshes of
``../shared/meshes`` (tests that use them skip when the folder is absent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_MESHES = Path(os.environ.get("SPECTRAL_RELIEF_MESHES", REPO.parent / "shared" / "meshes"))


def shared_mesh_paths() -> list[Path]:
    """Every mesh file in ``../shared/meshes`` (empty when absent)."""
    if not SHARED_MESHES.is_dir():
        return []
    return sorted(p for p in SHARED_MESHES.iterdir() if p.suffix.lower() in {".obj", ".ply", ".stl", ".off"})


def shared_mesh(name: str) -> Path:
    """Path of one shared mesh, skipping the test when it is not there."""
    p = SHARED_MESHES / name
    if not p.is_file():
        pytest.skip(f"{p} not present")
    return p


def icosphere(subdivisions: int = 2, radius: float = 1.0):
    """A unit icosphere as ``(V, F)`` built with numpy (no external library)."""
    t = (1.0 + 5 ** 0.5) / 2.0
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(subdivisions):
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(E, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        mids = V.shape[0] + inv.reshape(3, -1).T  # (m, 3): edges 01, 12, 20
        V = np.vstack([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        ab, bc, ca = mids[:, 0], mids[:, 1], mids[:, 2]
        F = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                            np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    V = radius * V / np.linalg.norm(V, axis=1, keepdims=True)
    return V, F.astype(np.int64)


def grid(nx: int = 10, ny: int = 10, size: float = 1.0):
    """A flat square grid in the z = 0 plane as ``(V, F)``, with a free boundary."""
    xs, ys = np.meshgrid(np.linspace(0, size, nx), np.linspace(0, size, ny), indexing="ij")
    V = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F.astype(np.int64)


def process_state() -> dict:
    """What a test could leave behind in the process: the environment, the
    native thread pools' sizes (threadpoolctl) and the working folder."""
    from threadpoolctl import threadpool_info

    return {"environ": dict(os.environ),
            "threads": {(i["internal_api"], i["filepath"]): i["num_threads"] for i in threadpool_info()},
            "cwd": os.getcwd()}


def restore_process_state(saved: dict) -> None:
    """Put back what :func:`process_state` recorded."""
    from threadpoolctl import ThreadpoolController

    os.environ.clear()
    os.environ.update(saved["environ"])
    for lib in ThreadpoolController().lib_controllers:
        n = saved["threads"].get((lib.internal_api, lib.filepath))
        if n is not None and lib.num_threads != n:  # a pool loaded since has no saved size
            lib.set_num_threads(n)
    os.chdir(saved["cwd"])


@pytest.fixture(scope="module", autouse=True)
def _leave_no_trace():
    """Each test module starts from the process state the one before it had:
    ``tests/batch`` once left ``OMP_NUM_THREADS=1`` behind, and a later
    eigensolve on one thread lost an eigenvalue (issue 25)."""
    saved = process_state()
    yield
    restore_process_state(saved)


@pytest.fixture
def sphere_mesh():
    from spectral_relief import Mesh

    V, F = icosphere(2)
    return Mesh(V, F, name="icosphere")


@pytest.fixture
def grid_mesh():
    from spectral_relief import Mesh

    V, F = grid(8, 8)
    return Mesh(V, F, name="grid")


#: Broken mesh files and the words their error message must contain (io and cli tests).
BAD = {
    "empty.obj": (b"", "the file is empty"),
    "garbage.ply": (bytes(range(256)) * 8, "cannot read as PLY"),
    "garbage.stl": (b"\x00\x01garbage" * 10, "cannot read as STL"),
    "garbage2.stl": (b"solid x\n" + bytes(range(200)), "no facets"),
    "garbage.off": (b"OFF\nnonsense here\n", "cannot read as OFF"),
    "nan.obj": (b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "NaN, infinite or malformed"),
    "nan.ply": (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                b"end_header\n0 0 0\n1 0 0\nnan 1 0\n3 0 1 2\n", "NaN, infinite or malformed"),
    "nan.stl": (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                b"vertex nan 1 0\nendloop\nendfacet\nendsolid x\n", "NaN or infinite"),
    "nofaces.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    "range.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "references vertex 9"),
    "range.off": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n", "references vertex 9"),
    "range.ply": (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                  b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                  b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n", "bad vertex index"),
    "mesh.xyz": (b"1 2 3\n", "unknown mesh format"),
    "noext": (b"1 2 3\n", "unknown mesh format"),
}
