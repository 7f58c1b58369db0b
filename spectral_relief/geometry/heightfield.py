"""Heightfields: triangle meshes of a height image, and 16-bit PNG heightmaps.

A heightfield is an ``(H, W)`` float array of heights; pixel ``(i, j)`` (row
``i`` from the top) sits at ``x = j * pixel_size``, ``y = (H - 1 - i) *
pixel_size``, so the image's up is +y and its heights are +z.

- :func:`heightfield_mesh`: the surface as triangles (two per pixel quad),
  optionally closed by side walls and a flat backing plate into a watertight,
  manifold, outward-oriented solid.
- :func:`write_png16` / :func:`read_png16`: 16-bit grayscale PNG (what CNC and
  relief tools import) with the physical scale as PNG text chunks and as the
  pHYs resolution; written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MeshFileError, ParameterError

__all__ = ["heightfield_mesh", "write_png16", "read_png16", "PNG_KEYS"]

#: PNG text keys written by :func:`write_png16`.
PNG_KEYS = ("spectral_relief:pixel_size", "spectral_relief:z_scale",
            "spectral_relief:z_offset", "spectral_relief:units", "Software")


def _check_height(height) -> np.ndarray:
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2 or min(h.shape) < 2:
        raise ParameterError(f"a heightfield must be a 2D array of at least 2 x 2, got {h.shape}")
    if not np.isfinite(h).all():
        raise ParameterError("the heightfield has NaN or infinite values")
    return h


def heightfield_mesh(height, *, pixel_size: float = 1.0, base: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a heightfield, optionally closed into a solid.

    Parameters
    ----------
    height : (H, W) float array
        Heights (z) per pixel; H, W >= 2.
    pixel_size : float
        Distance between neighbouring pixel centres (x, y units), > 0.
    base : float, optional
        Thickness of a backing plate below the lowest height, > 0.  When given,
        the surface is closed by four side walls and a flat bottom at
        ``z = min(height) - base``: the result is watertight, edge-manifold,
        of genus 0 and oriented with outward normals.

    Returns
    -------
    V : (n, 3) float64 array
        ``H * W`` surface vertices in row-major order, then (with ``base``)
        the bottom ring and the bottom centre.
    F : (m, 3) int64 array
        ``2 (H - 1)(W - 1)`` surface triangles, counter-clockwise seen from
        +z, then walls and bottom.

    Raises
    ------
    ParameterError
        A height array that is not 2D of at least 2 x 2 or not finite, or a
        pixel size or base that is not > 0.

    Examples
    --------
    >>> V, F = heightfield_mesh(np.zeros((3, 4)), base=1.0)
    >>> V.shape, F.shape
    ((23, 3), (42, 3))
    """
    h = _check_height(height)
    if not (np.isfinite(pixel_size) and pixel_size > 0):
        raise ParameterError(f"pixel_size must be > 0, got {pixel_size}")
    if base is not None and not (np.isfinite(base) and base > 0):
        raise ParameterError(f"base (plate thickness) must be > 0, got {base}")
    H, W = h.shape
    jj, ii = np.meshgrid(np.arange(W), np.arange(H))
    V = np.empty((H * W, 3))
    V[:, 0] = (jj * pixel_size).ravel()
    V[:, 1] = ((H - 1 - ii) * pixel_size).ravel()
    V[:, 2] = h.ravel()
    idx = np.arange(H * W, dtype=np.int64).reshape(H, W)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    d, c = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    # Split each quad along the same diagonal; (a, c, b) and (a, d, c) are
    # counter-clockwise seen from +z because rows grow toward -y.
    F = np.empty((2 * a.size, 3), dtype=np.int64)
    F[0::2] = np.stack([a, c, b], axis=1)
    F[1::2] = np.stack([a, d, c], axis=1)
    if base is None:
        return V, F

    # Border ring of the top surface, counter-clockwise seen from +z: along
    # the bottom row (y = 0) left to right, up the right column, back along
    # the top row, down the left column.
    ring = np.concatenate([idx[-1, :], idx[-2::-1, -1], idx[0, -2::-1], idx[1:-1, 0]])
    k = ring.size
    z0 = float(h.min()) - float(base)
    bottom = V[ring].copy()
    bottom[:, 2] = z0
    centre = np.array([[0.5 * (W - 1) * pixel_size, 0.5 * (H - 1) * pixel_size, z0]])
    nb = V.shape[0]
    bring = nb + np.arange(k)
    nxt = np.roll(np.arange(k), -1)
    top_i, top_j = ring, ring[nxt]
    bot_i, bot_j = bring, bring[nxt]
    # Walls face outward: the ring runs counter-clockwise, so outward is to its right.
    walls = np.concatenate([np.stack([top_i, bot_i, bot_j], 1), np.stack([top_i, bot_j, top_j], 1)])
    # Bottom faces -z: a fan around the centre, clockwise seen from +z.
    ci = nb + k
    floor = np.stack([np.full(k, ci), bot_j, bot_i], 1)
    V = np.vstack([V, bottom, centre])
    F = np.vstack([F, walls, floor])
    return V, F


# ---------------------------------------------------------------------------
# 16-bit PNG
# ---------------------------------------------------------------------------

def write_png16(path, height, *, pixel_size: float, units: str = "mm",
                z_range: tuple[float, float] | None = None) -> dict:
    """Write a heightfield as a 16-bit grayscale PNG, atomically.

    Parameters
    ----------
    path : str or Path
    height : (H, W) float array
    pixel_size : float
        Physical size of one pixel, in ``units``.
    units : str
        Unit of ``pixel_size`` and of the heights ("mm" by default).
    z_range : (lo, hi), optional
        Heights mapped to gray 0 and 65535; default the array's min and max.

    Returns
    -------
    dict
        The scale written: ``pixel_size``, ``z_scale`` (units per gray
        level), ``z_offset`` (height of gray 0), ``units``, ``path``.  Height
        = ``z_offset + gray * z_scale``.

    Raises
    ------
    ParameterError
        A bad height array, pixel size or ``z_range``.
    MeshFileError
        When the file cannot be written.

    Notes
    -----
    The scale is stored as PNG text chunks (keys :data:`PNG_KEYS`) and, for
    mm/cm/m/in units, as the pHYs pixel density, which image tools show as DPI.
    """
    from PIL import Image, PngImagePlugin

    h = _check_height(height)
    if not (np.isfinite(pixel_size) and pixel_size > 0):
        raise ParameterError(f"pixel_size must be > 0, got {pixel_size}")
    lo, hi = (float(h.min()), float(h.max())) if z_range is None else map(float, z_range)
    if not hi >= lo:
        raise ParameterError(f"z_range must have lo <= hi, got {(lo, hi)}")
    z_scale = (hi - lo) / 65535.0 if hi > lo else 1.0
    gray = np.clip(np.rint((h - lo) / z_scale), 0, 65535).astype(np.uint16)
    info = PngImagePlugin.PngInfo()
    meta = {"spectral_relief:pixel_size": repr(float(pixel_size)),
            "spectral_relief:z_scale": repr(float(z_scale)),
            "spectral_relief:z_offset": repr(lo),
            "spectral_relief:units": units,
            "Software": "spectral_relief"}
    for k, v in meta.items():
        info.add_text(k, v)
    kwargs: dict[str, Any] = {"pnginfo": info}
    per_inch = {"mm": 25.4, "cm": 2.54, "m": 0.0254, "in": 1.0}.get(units)
    if per_inch is not None:
        dpi = per_inch / float(pixel_size)
        kwargs["dpi"] = (dpi, dpi)
    from ..meshio.io import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            Image.fromarray(gray).save(tmp, format="PNG", **kwargs)
    except MeshFileError:
        raise
    except OSError as exc:
        raise MeshFileError(f"{path}: could not write the PNG ({exc})") from exc
    return dict(path=str(path), pixel_size=float(pixel_size), z_scale=float(z_scale),
                z_offset=lo, units=units)


def read_png16(path) -> tuple[np.ndarray, dict]:
    """Read a grayscale PNG heightmap.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    height : (H, W) float64 array
        With the scale of :func:`write_png16` when the file has it
        (``z_offset + gray * z_scale``); otherwise gray levels scaled to
        [0, 1] (16-bit and 8-bit files alike).
    info : dict
        ``pixel_size``, ``z_scale``, ``z_offset``, ``units`` (None when the
        file does not record them), ``bit_depth``, ``gray`` (the raw levels).

    Raises
    ------
    MeshFileError
        When the file is missing or not an image.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            im.load()
            text = dict(getattr(im, "text", {}) or {})
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                gray = np.asarray(im).astype(np.float64)
                full = 65535.0
            else:
                if mode != "L":
                    im = im.convert("L")  # 1-bit images become 0 / 255 too
                gray = np.asarray(im).astype(np.float64)
                full = 255.0
    except FileNotFoundError as exc:
        raise MeshFileError(f"{path}: no such file") from exc
    except (UnidentifiedImageError, OSError) as exc:
        raise MeshFileError(f"{path}: not a readable image ({exc})") from exc

    def num(key):
        try:
            return float(text[key])
        except (KeyError, ValueError):
            return None

    z_scale, z_offset = num("spectral_relief:z_scale"), num("spectral_relief:z_offset")
    info = dict(pixel_size=num("spectral_relief:pixel_size"), z_scale=z_scale,
                z_offset=z_offset, units=text.get("spectral_relief:units"),
                bit_depth=16 if full > 255 else 8, gray=gray)
    if z_scale is not None and z_offset is not None:
        return z_offset + gray * z_scale, info
    return gray / full, info
