"""Operations on a mesh's structure: topology, normals, description, repair, decimation.

``topology`` holds the pure numpy counts (unique edges, components,
non-manifold edges and vertices, Euler characteristic), with ``fans`` the
walk around each vertex that finds non-manifold ones; ``normals`` the face
and vertex normals and areas every other module uses; ``description`` sums
a mesh up; ``repairing`` fixes it through pymeshlab (only where a numpy
check finds something to repair); ``simplify`` decimates it (quadric
collapse or vertex clustering).
"""

from .description import MeshDescription, describe
from .repairing import RepairReport, repair
from .simplify import cluster_vertices, decimate

__all__ = ["describe", "repair", "decimate", "cluster_vertices", "MeshDescription",
           "RepairReport"]
