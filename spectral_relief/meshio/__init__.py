"""Mesh files: reading and writing, with the checks that make both safe.

This package owns everything that touches a file: :func:`load` and
:func:`save` (``io``), the OBJ and PLY pre-checks that run before pymeshlab's
readers (``objcheck``, ``plycheck``), the numpy reader of plain binary PLYs
(``plyread``), the numpy PLY and STL writers (``writers``), the checks of
output paths made before any work (``outputs``), and ``meshlab``, the one
adapter through which the whole package calls pymeshlab.
"""

from .io import SUPPORTED_FORMATS, MeshWarning, atomic_path, load, save

__all__ = ["load", "save", "atomic_path", "MeshWarning", "SUPPORTED_FORMATS"]
