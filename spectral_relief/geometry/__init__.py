"""Geometry seen from a viewpoint: cameras and views, rays, depth maps, solids.

``camera`` holds the named views and the meaning of a view vector for every
command; ``raycast`` is the one adapter for open3d's ray casting (a reusable
:class:`~spectral_relief.geometry.raycast.RayCaster`, depth maps);
``heightfield`` turns height images into meshes and 16-bit PNGs; ``solid``
cuts a relief at its plane and samples its front envelope; ``outline``
traces a mesh's outline seen from +z from its own edges; ``printable``
closes a relief into a printable solid (heightfield or undercut) with
``booleans``, the one adapter for manifold3d.
"""

__all__: list[str] = []
