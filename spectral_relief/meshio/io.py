"""Loading and saving meshes through pymeshlab.

Formats are chosen by extension: OBJ, PLY (ascii and binary), STL (ascii and
binary) and OFF.  Loading keeps the file's vertices in their order; the one
merge is STL's, whose facets store their own corners: corners are merged by
exact equality and numbered by first appearance.  Anything else that needs
repair is an explicit step (:func:`spectral_relief.meshops.repairing.repair`).

pymeshlab's readers silently drop vertices with NaN coordinates, faces that
reference missing vertices (OBJ) and faces with a repeated vertex.  Those
would renumber the mesh behind the user's back, so :func:`load` compares what
was read with what the file declares and stops with a clear error when
vertices were lost, and warns (:class:`MeshWarning`) when degenerate faces
were dropped.

Saving is atomic (:mod:`~spectral_relief.meshio.atomic`); the checks of what
was read against the file are in :mod:`~spectral_relief.meshio.filecheck`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MeshError, MeshFileError
from ..mesh import Mesh
from . import meshlab as _meshlab
from .atomic import atomic_path
from .filecheck import MeshWarning, check_against_file, precheck_off, precheck_stl
from .objcheck import precheck_obj
from .plycheck import precheck_ply
from .plyread import read_simple_ply

__all__ = ["load", "save", "format_of", "SUPPORTED_FORMATS", "MeshWarning", "atomic_path"]

SUPPORTED_FORMATS = ("obj", "ply", "stl", "off")


def format_of(path: Path) -> str:
    """Return the mesh format of ``path`` from its extension (``"obj"``, ``"ply"``, ...).

    Parameters
    ----------
    path : pathlib.Path
        The mesh file.

    Returns
    -------
    str
        The lower-case extension without the dot.

    Raises
    ------
    MeshFileError
        When the extension is not one of :data:`SUPPORTED_FORMATS`.
    """
    ext = path.suffix.lower().lstrip(".")
    if ext not in SUPPORTED_FORMATS:
        shown = f"'.{ext}'" if ext else "no extension"
        raise MeshFileError(
            f"{path}: unknown mesh format ({shown}); use one of "
            + ", ".join("." + f for f in SUPPORTED_FORMATS))
    return ext


def load(path, *, name: str | None = None) -> Mesh:
    """Load a triangle mesh from an OBJ, PLY, STL or OFF file.

    Parameters
    ----------
    path : str or path-like
        The file; its extension picks the format.
    name : str, optional
        Name for the mesh in messages (default: the file name).

    Returns
    -------
    Mesh
        Vertices in file order (STL: merged corners in order of first use);
        polygons are split into triangles.

    Raises
    ------
    MeshFileError
        Missing, empty or unreadable file, unknown extension, a file with no
        faces, or vertices that could not be read (NaN or malformed).
    MeshError
        Faces that reference vertices the file does not have.

    Examples
    --------
    >>> mesh = load("data/scene.ply")          # doctest: +SKIP
    >>> V, F = mesh
    """
    path = Path(path)
    fmt = format_of(path)
    label = name or str(path)
    if not path.exists():
        raise MeshFileError(f"{path}: no such file")
    if path.is_dir():
        raise MeshFileError(f"{path}: is a folder, not a mesh file")
    size = path.stat().st_size
    if size == 0:
        raise MeshFileError(f"{path}: the file is empty")
    if fmt == "obj":
        # pymeshlab's OBJ reader reads out of bounds for out-of-range face
        # indices (a segmentation fault later): check them before it reads.
        precheck_obj(path)
    elif fmt == "ply":
        # pymeshlab's PLY reader crashes on some broken headers (fuzzer, issue 17);
        # a plain binary triangle PLY is read by numpy instead (_plyread.py)
        header = precheck_ply(path)
        if (mesh := read_simple_ply(path, header, name=label)) is not None:
            return mesh
    elif fmt == "off":
        # pymeshlab's OFF reader keeps out-of-range face indices as dangling
        # pointers, which corrupt memory later: check them before it reads.
        precheck_off(path)
    elif fmt == "stl":
        # pymeshlab can hang on a file that is neither binary nor ascii STL.
        precheck_stl(path)
    pml = _meshlab.pymeshlab()
    ms = pml.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except Exception as exc:  # PyMeshLabException
        detail = _meshlab.error_reason(str(exc))
        raise MeshFileError(f"{path}: cannot read as {fmt.upper()} ({detail})") from exc
    V, F = _meshlab.arrays_from_meshset(ms, compact=False)
    check_against_file(path, fmt, V.shape[0], F.shape[0])
    if V.shape[0] == 0:
        raise MeshFileError(f"{path}: the file holds no vertices")
    if F.shape[0] == 0:
        raise MeshFileError(
            f"{path}: the file has {V.shape[0]} vertices but no faces; "
            "spectral_relief needs a triangle mesh (point clouds are not supported)")
    if fmt == "stl":
        V, F = _first_use_order(V, F)
    try:
        return Mesh(V, F, name=label)
    except MeshFileError:
        raise
    except MeshError as exc:
        raise MeshFileError(str(exc)) from exc


def _first_use_order(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber vertices by their first appearance in ``F`` (deterministic STL order)."""
    flat = F.reshape(-1)
    uniq, first = np.unique(flat, return_index=True)
    order = uniq[np.argsort(first)]  # old indices in order of first use
    new_of_old = np.full(V.shape[0], -1, dtype=np.int64)
    new_of_old[order] = np.arange(order.size)
    return V[order], new_of_old[F]


# ---------------------------------------------------------------------------
# What the file declares, to catch what pymeshlab dropped silently.


# ---------------------------------------------------------------------------
# Saving


def save(mesh: Mesh, path, *, binary: bool = True) -> Path:
    """Save a mesh atomically; the extension of ``path`` picks the format.

    Parameters
    ----------
    mesh : Mesh or tuple (V, F)
    path : str or path-like
        Target file (.obj, .ply, .stl or .off).
    binary : bool, default True
        Binary PLY and STL (ignored by OBJ and OFF, which are text).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    MeshFileError
        Unknown extension, missing folder, or a write failure.
    """
    if not isinstance(mesh, Mesh):
        V, F = mesh
        mesh = Mesh(V, F)
    path = Path(path)
    fmt = format_of(path)
    if binary and fmt in ("ply", "stl"):
        from .writers import write_ply_binary, write_stl_binary

        writer = write_ply_binary if fmt == "ply" else write_stl_binary
        try:
            with atomic_path(path) as tmp:
                writer(tmp, mesh.vertices, mesh.faces)
        except MeshFileError:
            raise
        except OSError as exc:
            raise MeshFileError(f"{path}: cannot write ({exc.strerror or exc})") from exc
        return path
    ms = _meshlab.meshset_from_arrays(mesh.vertices, mesh.faces)
    kwargs: dict = {}
    if fmt in ("ply", "stl"):
        kwargs["binary"] = bool(binary)
    if fmt in ("ply", "obj", "off"):
        # Geometry only: no normals, colours or quality that the Mesh does not hold.
        kwargs.update(save_vertex_normal=False, save_vertex_color=False)
        if fmt == "ply":
            kwargs.update(save_vertex_quality=False, save_face_quality=False,
                          save_face_color=False, save_wedge_texcoord=False)
    try:
        with atomic_path(path) as tmp:
            _save_meshset(ms, tmp, kwargs)
    except MeshFileError:
        raise
    except OSError as exc:
        raise MeshFileError(f"{path}: cannot write ({exc.strerror or exc})") from exc
    return path


def _save_meshset(ms, tmp: Path, kwargs: dict) -> None:
    try:
        ms.save_current_mesh(str(tmp), **kwargs)
    except Exception as first:
        # Older pymeshlab versions lack some of the keyword arguments above.
        try:
            ms.save_current_mesh(str(tmp), **{k: v for k, v in kwargs.items() if k == "binary"})
        except Exception as exc:
            raise MeshFileError(f"{tmp}: pymeshlab could not write the file "
                                f"({' '.join(str(exc).split())})") from first
