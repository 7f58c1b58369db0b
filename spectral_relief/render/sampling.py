"""Which pixels the ray-cast renderer samples, in which order, and where it re-samples.

Primary rays go only through the pixels that the mesh's bounding box covers
(:func:`footprint`), tile by tile (:func:`tile_order`); the pixels on an edge
(:func:`edge_pixels`) get a grid of ``supersample x supersample`` rays.  Colours
are planar ``(3, n)`` arrays, written into the image with :func:`put_planar`.
:func:`silhouette_mask` gives the pixels whose centre ray hits the mesh.
"""

from __future__ import annotations

import functools

import numpy as np

from ..geometry.camera import Camera

__all__ = ["EDGE_CONTRAST", "TILE", "footprint", "put_planar", "tile_order", "edge_pixels",
           "silhouette_mask"]

#: A pixel is re-sampled when its colour's second difference along a row or a column
#: exceeds this (0-1 units, channel sum), or it differs from a neighbour in coverage or shadow.
EDGE_CONTRAST = 0.08
#: Rays are cast in tiles of TILE x TILE pixels (cache locality in Embree's tree).
TILE = 16


def footprint(camera: Camera, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int, int]:
    """Find the pixel rows and columns that can see the box ``[lo, hi]``.

    The box's eight corners are projected, with a pixel's margin; the whole
    image when a corner lies behind a perspective eye (or projects to a
    non-finite position).

    Parameters
    ----------
    camera : Camera
    lo, hi : (3,) float arrays
        Opposite corners of the box, in world coordinates.

    Returns
    -------
    r0, r1, c0, c1 : int
        Rows ``[r0, r1)`` and columns ``[c0, c1)``, within the image
        (``r0 <= r1``, ``c0 <= c1``).
    """
    H, W = camera.shape
    corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), axis=-1).reshape(-1, 3)
    rows, cols, depth = camera.project(corners)
    if (camera.projection != "orthographic" and not np.all(depth > 0)) or \
            not (np.isfinite(rows).all() and np.isfinite(cols).all()):
        return 0, H, 0, W
    r0, c0 = (int(np.clip(np.floor(a.min()) - 1, 0, n)) for a, n in ((rows, H), (cols, W)))
    r1, c1 = (int(np.clip(np.ceil(a.max()) + 2, 0, n)) for a, n in ((rows, H), (cols, W)))
    return r0, max(r0, r1), c0, max(c0, c1)


def put_planar(dst: np.ndarray, idx: np.ndarray, src: np.ndarray) -> None:
    """Assign ``dst[:, idx] = src`` for planar arrays, one row at a time.

    numpy's 2-D fancy assignment takes a slow general path
    (docs/benchmarks/docstring_timings.md); a row at a time is one fast 1-D
    assignment per channel.

    Parameters
    ----------
    dst : (c, N) array
        Written in place.
    idx : (n,) int array
        Columns of ``dst``.
    src : (c, n) array
        The values.
    """
    for c in range(dst.shape[0]):
        dst[c][idx] = src[c]


@functools.lru_cache(maxsize=2)
def tile_order(rows: int, cols: int, tile: int) -> np.ndarray:
    """Reorder the row-major indices of a ``rows x cols`` block tile by tile.

    Tiles of ``tile x tile`` pixels; row-major within a tile and between
    tiles.  The result is cached (for the next image of the same footprint:
    a sheet's views share it) and read-only.

    Parameters
    ----------
    rows, cols : int
        Size of the block.
    tile : int
        Side of a tile, in pixels.

    Returns
    -------
    (rows * cols,) int64 array
        A permutation of ``arange(rows * cols)``, not writeable.
    """
    tr, tc = -(-rows // tile), -(-cols // tile)
    grid = np.full((tr * tile, tc * tile), -1, dtype=np.int64)
    grid[:rows, :cols] = np.arange(rows * cols).reshape(rows, cols)
    order = grid.reshape(tr, tile, tc, tile).transpose(0, 2, 1, 3).reshape(-1)
    order = order[order >= 0]
    order.flags.writeable = False
    return order


def edge_pixels(signal: np.ndarray, hit: np.ndarray, shadow: np.ndarray) -> np.ndarray:
    """Mark the pixels to re-sample.

    Those that differ from a 4-neighbour in coverage or shadow, and those
    whose ``signal`` (a colour's channel sum) departs from the mean of its two
    neighbours along a row or a column by more than :data:`EDGE_CONTRAST` / 2.
    A second difference: a jump marks the pixels on both of its sides, a
    smooth shading gradient (which needs no anti-aliasing) none.

    Parameters
    ----------
    signal : (H, W) float array
        Channel sum of each pixel's colour, lit without AO.
    hit : (H, W) bool array
        Pixels whose primary ray hit the mesh.
    shadow : (H, W) bool array
        Pixels in the first light's shadow.

    Returns
    -------
    (H, W) bool array
    """
    edge = np.zeros(hit.shape, dtype=bool)
    key = hit.view(np.uint8) + 2 * shadow.view(np.uint8)
    dy, dx = key[1:] != key[:-1], key[:, 1:] != key[:, :-1]
    edge[1:] |= dy
    edge[:-1] |= dy
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    g = signal
    edge[1:-1] |= np.abs(g[2:] - 2.0 * g[1:-1] + g[:-2]) > EDGE_CONTRAST
    edge[:, 1:-1] |= np.abs(g[:, 2:] - 2.0 * g[:, 1:-1] + g[:, :-2]) > EDGE_CONTRAST
    return edge


def silhouette_mask(V, F, camera: Camera) -> np.ndarray:
    """Find the pixels whose centre ray hits the mesh, ray-cast with open3d.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    camera : Camera

    Returns
    -------
    (height, width) bool array

    Raises
    ------
    MeshError
        Invalid mesh arrays.
    RenderError
        When open3d's ray casting fails.
    """
    from ..geometry.raycast import RayCaster

    O, D = camera.rays()
    t, _ = RayCaster(V, F).cast(O, D)
    return np.isfinite(t).reshape(camera.height, camera.width)
