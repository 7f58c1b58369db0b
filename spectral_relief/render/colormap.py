"""Colour maps for per-vertex scalar fields, and a colour-bar panel.

Pure numpy (and Pillow for the bar's text), so that colouring needs no
plotting library.  The maps are piecewise-linear through anchor colours:
``viridis`` (perceptually uniform, for depth, error, curvature), ``coolwarm``
(diverging, for signed fields such as eigenvectors, centred on 0), ``gray``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

__all__ = ["CMAPS", "apply_cmap", "scalar_range", "colorbar_panel"]

# Anchors sampled from the published maps at evenly spaced positions
# (viridis: van der Walt and Smith 2015; coolwarm: Moreland 2009).
CMAPS: dict[str, np.ndarray] = {
    "viridis": np.array([
        [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530],
        [0.207, 0.372, 0.553], [0.164, 0.471, 0.558], [0.128, 0.567, 0.551],
        [0.135, 0.659, 0.518], [0.267, 0.749, 0.441], [0.478, 0.821, 0.318],
        [0.741, 0.873, 0.150], [0.993, 0.906, 0.144]]),
    "coolwarm": np.array([
        [0.230, 0.299, 0.754], [0.348, 0.466, 0.888], [0.484, 0.622, 0.975],
        [0.619, 0.744, 0.999], [0.754, 0.830, 0.961], [0.865, 0.865, 0.865],
        [0.958, 0.781, 0.692], [0.968, 0.657, 0.537], [0.933, 0.519, 0.406],
        [0.850, 0.350, 0.282], [0.706, 0.016, 0.150]]),
    "gray": np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
}


def _lut(cmap: str) -> np.ndarray:
    try:
        return CMAPS[cmap]
    except KeyError:
        raise ParameterError(
            f"unknown colour map {cmap!r}; choose one of {sorted(CMAPS)}") from None


def scalar_range(scalars: np.ndarray, *, symmetric: bool = False) -> tuple[float, float]:
    """Find the (low, high) range used to colour ``scalars``.

    ``symmetric`` centres the range on 0 (``-max|s|, max|s|``), which is how a
    signed field such as an eigenvector should be read.  A constant field gets
    a range of width 1 around its value, so it maps to the middle colour.

    Parameters
    ----------
    scalars : (n,) float array
        Values per vertex; NaN and infinite values are left out.
    symmetric : bool, default False
        Centre the range on 0.

    Returns
    -------
    lo, hi : float
        ``lo < hi``; ``(-0.5, 0.5)`` when no value is finite (or, with
        ``symmetric``, all are 0).
    """
    s = np.asarray(scalars, dtype=np.float64)
    finite = s[np.isfinite(s)]
    if finite.size == 0:
        return (-0.5, 0.5)
    if symmetric:
        m = float(np.max(np.abs(finite)))
        return (-m, m) if m > 0 else (-0.5, 0.5)
    lo, hi = float(finite.min()), float(finite.max())
    if hi <= lo:
        return (lo - 0.5, lo + 0.5)
    return (lo, hi)


def apply_cmap(scalars, *, cmap: str = "viridis", vmin: float | None = None,
               vmax: float | None = None) -> np.ndarray:
    """Map a scalar per vertex to an RGB colour.

    Parameters
    ----------
    scalars : (n,) float array
        One value per vertex (any shape is flattened).
    cmap : str, default "viridis"
        One of :data:`CMAPS`.
    vmin, vmax : float, optional
        The range mapped onto the ends of the map (default: the data's range);
        values outside are clamped, NaN becomes mid-grey.

    Returns
    -------
    (n, 3) float64 array in [0, 1]

    Raises
    ------
    ParameterError
        When ``cmap`` is not a key of :data:`CMAPS`.
    """
    s = np.asarray(scalars, dtype=np.float64).reshape(-1)
    lut = _lut(cmap)
    lo, hi = scalar_range(s)
    lo = lo if vmin is None else float(vmin)
    hi = hi if vmax is None else float(vmax)
    if not hi > lo:
        hi = lo + 1.0
    t = np.clip((s - lo) / (hi - lo), 0.0, 1.0)
    pos = t * (len(lut) - 1)
    i0 = np.minimum(np.floor(np.nan_to_num(pos)).astype(np.int64), len(lut) - 2)
    w = (pos - i0)[:, None]
    rgb = (1.0 - w) * lut[i0] + w * lut[i0 + 1]
    rgb[~np.isfinite(s)] = 0.5
    return rgb


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has a fixed-size bitmap font only
        return ImageFont.load_default()


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def colorbar_panel(height: int, *, vmin: float, vmax: float, cmap: str = "viridis",
                   width: int | None = None, background=(1.0, 1.0, 1.0),
                   label: str | None = None) -> np.ndarray:
    """Draw a vertical colour bar with its end values (and 0 when the range spans it).

    Parameters
    ----------
    height : int
        Image height in pixels.
    vmin, vmax : float
        The values written at the bottom and top of the bar.
    cmap : str, default "viridis"
        One of :data:`CMAPS`.
    width : int, optional
        Image width in pixels; default ``max(60, height // 6)``.
    background : (3,) floats in [0, 1], default white
        Panel colour.
    label : str, optional
        Text under the bar, in a font shrunk until it fits the width.

    Returns
    -------
    (height, width, 3) uint8 array
        A new RGB image.

    Raises
    ------
    ParameterError
        When ``cmap`` is not a key of :data:`CMAPS`.
    """
    from PIL import Image, ImageDraw

    width = int(width or max(60, height // 6))
    bg = tuple(int(round(255 * c)) for c in background)
    img = Image.new("RGB", (width, height), bg)
    draw = ImageDraw.Draw(img)
    fsize = max(10, min(16, height // 25))
    font = _font(fsize)
    top, bottom = fsize + 8, height - fsize - 8
    if label:
        bottom -= fsize + 4
    bar_w = max(8, width // 4)
    x0 = 6
    n = max(bottom - top, 2)
    ramp = apply_cmap(np.linspace(1.0, 0.0, n), cmap=cmap, vmin=0.0, vmax=1.0)
    strip = np.repeat((ramp * 255 + 0.5).astype(np.uint8)[:, None, :], bar_w, axis=1)
    img.paste(Image.fromarray(strip), (x0, top))
    draw.rectangle([x0 - 1, top - 1, x0 + bar_w, top + n], outline=(80, 80, 80))
    tx = x0 + bar_w + 4
    draw.text((tx, top - fsize // 2), _fmt(vmax), fill=(30, 30, 30), font=font)
    draw.text((tx, top + n - fsize // 2 - 2), _fmt(vmin), fill=(30, 30, 30), font=font)
    if vmin < 0 < vmax:
        y0 = top + int(round(n * vmax / (vmax - vmin)))
        draw.text((tx, y0 - fsize // 2), "0", fill=(30, 30, 30), font=font)
    if label:
        # Shrink the label's font until it fits the panel's width.
        ls = fsize
        lfont = font
        while ls > 8 and draw.textlength(label, font=lfont) > width - 4:
            ls -= 1
            lfont = _font(ls)
        draw.text((2, height - fsize - 6), label, fill=(30, 30, 30), font=lfont)
    return np.asarray(img, dtype=np.uint8).copy()
