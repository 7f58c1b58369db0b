"""Geometry seen from a viewpoint: cameras and views, rays, depth maps, solids.

``camera`` holds the named views and the meaning of a view vector for every
command; ``raycast`` is the one adapter for open3d's ray casting (a reusable
:class:`~spectral_relief.geometry.raycast.RayCaster`, depth maps);
``heightfield`` turns height images into meshes and 16-bit PNGs; ``solid``
cuts a relief at its plane and closes it into a printable solid.
"""

__all__: list[str] = []
