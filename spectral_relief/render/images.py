"""Images: atomic PNG output, labelled sheets, the eigenvector sheet."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..geometry.camera import fit_camera
from ..mesh import check_mesh_arrays
from .raytrace import Renderer, shared_renderer

__all__ = ["save_png", "render_sheet", "eigenvector_sheet"]

# --------------------------------------------------------------------------- images

def save_png(image, path) -> Path:
    """Write an ``(h, w, 3)`` or ``(h, w)`` uint8 image to a PNG file, atomically.

    The image goes to a temporary file in the target folder first, which then
    replaces ``path``; missing folders are created.

    Parameters
    ----------
    image : (h, w), (h, w, 3) or (h, w, 4) uint8 array
    path : str or Path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        An image that is not uint8 or has another shape.
    OSError
        When the file cannot be written.
    """
    from PIL import Image

    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ParameterError(f"image must be uint8, got {arr.dtype}")
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise ParameterError(
            f"image must have shape (h, w), (h, w, 3) or (h, w, 4), got {arr.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            Image.fromarray(np.ascontiguousarray(arr)).save(fh, format="PNG")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def render_sheet(images, labels=None, *, columns: int | None = None, pad: int = 8,
                 background=(1.0, 1.0, 1.0), title: str | None = None,
                 font_size: int | None = None) -> np.ndarray:
    """Lay out images in a grid, each with a label underneath, as one image.

    Parameters
    ----------
    images : sequence of (h, w, 3) uint8 arrays
        Cells are as large as the largest image; smaller ones are centred.
    labels : sequence of str, optional
        One per image, written under it.
    columns : int, optional
        Default: all in one row up to 4, else ``ceil(sqrt(count))``.
    pad : int, default 8
        Pixels between cells and around the sheet.
    background : (3,) floats in [0, 1], default white
    title : str, optional
        A line of text above the grid.
    font_size : int, optional
        Size of the labels' font; default from the cell size.

    Returns
    -------
    (H, W, 3) uint8 array

    Raises
    ------
    ParameterError
        No image, or images that are not ``(h, w, 3)`` uint8.
    """
    from PIL import Image, ImageDraw

    from .colormap import _font

    imgs = [np.asarray(im) for im in images]
    if not imgs:
        raise ParameterError("render_sheet needs at least one image")
    for im in imgs:
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
            raise ParameterError(f"sheet images must be (h, w, 3) uint8, got {im.shape} {im.dtype}")
    if labels is not None and len(labels) != len(imgs):
        raise ParameterError(f"{len(labels)} labels for {len(imgs)} images")
    n = len(imgs)
    cols = int(columns) if columns else (n if n <= 4 else math.ceil(math.sqrt(n)))
    if cols < 1:
        raise ParameterError(f"columns must be >= 1, got {columns}")
    rows = math.ceil(n / cols)
    ch = max(im.shape[0] for im in imgs)
    cw = max(im.shape[1] for im in imgs)
    fs = int(font_size or max(12, min(28, ch // 16)))
    font = _font(fs)
    lab_h = fs + 8 if labels is not None else 0
    title_h = fs + 14 if title else 0
    W = cols * cw + (cols + 1) * pad
    H = title_h + rows * (ch + lab_h) + (rows + 1) * pad
    bg = tuple(int(round(255 * c)) for c in background)
    sheet = Image.new("RGB", (W, H), bg)
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((pad, pad), title, fill=(20, 20, 20), font=font)
    for k, im in enumerate(imgs):
        rr, cc = divmod(k, cols)
        x0 = pad + cc * (cw + pad)
        y0 = title_h + pad + rr * (ch + lab_h + pad)
        sheet.paste(Image.fromarray(im),
                    (x0 + (cw - im.shape[1]) // 2, y0 + (ch - im.shape[0]) // 2))
        if labels is not None:
            text = str(labels[k])
            tw = draw.textlength(text, font=font)
            draw.text((x0 + (cw - tw) / 2, y0 + ch + 3), text, fill=(20, 20, 20), font=font)
    return np.asarray(sheet, dtype=np.uint8).copy()


def eigenvector_sheet(V, F, eigenvectors, indices, *, eigenvalues=None, view="z",
                      projection: str = "orthographic", size=(320, 320), cmap: str = "coolwarm",
                      light="headlight", columns: int | None = None, title: str | None = None,
                      up=None, renderer: Renderer | None = None) -> np.ndarray:
    """Render several eigenvectors side by side, each labelled with its index (seed Figure 6).

    Each panel colours the mesh by one eigenvector with a range symmetric
    about 0 (blue negative, red positive, so nodal lines read as the neutral
    colour), lit by ``light``.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    eigenvectors : (n, k) float array
    indices : sequence of int
        Columns of ``eigenvectors`` to show.
    eigenvalues : (k,) float array, optional
        Shown in the labels when given.
    view : str or (3,) float, default "z"
        The side the eye is on; one camera frames every panel.
    projection : {"orthographic", "perspective"}
    size : (width, height) int, default (320, 320)
        Size of one panel.
    cmap : str, default "coolwarm"
    light : str, default "headlight"
    columns : int, optional
        Panels per row (:func:`render_sheet`).
    title : str, optional
        A line of text above the panels.
    up : (3,) float, optional
        Image up vector.
    renderer : Renderer, optional
        Default: the process-wide shared one.

    Returns
    -------
    (H, W, 3) uint8 array

    Raises
    ------
    MeshError
        Invalid mesh arrays.
    ParameterError
        Eigenvectors of the wrong shape, no index or one out of range.
    RenderError
        When the ray casting fails.
    """
    from .colormap import scalar_range

    V, F = check_mesh_arrays(V, F)
    Phi = np.asarray(eigenvectors, dtype=np.float64)
    if Phi.ndim != 2 or Phi.shape[0] != V.shape[0]:
        raise ParameterError(f"eigenvectors must have shape ({V.shape[0]}, k), got {Phi.shape}")
    idx = [int(i) for i in indices]
    if not idx:
        raise ParameterError("indices is empty")
    bad = [i for i in idx if not 0 <= i < Phi.shape[1]]
    if bad:
        raise ParameterError(f"eigenvector indices {bad} out of range 0..{Phi.shape[1] - 1}")
    r = renderer if renderer is not None else shared_renderer()
    camera = fit_camera(V, view=view, projection=projection, size=size, up=up)
    panels, labels = [], []
    for i in idx:
        lo, hi = scalar_range(Phi[:, i], symmetric=True)
        panels.append(r.render_mesh(V, F, scalars=Phi[:, i], cmap=cmap, vmin=lo, vmax=hi,
                                    light=light, camera=camera, size=size))
        lab = f"k = {i}"
        if eigenvalues is not None:
            # spelt out: Pillow's default font has no Greek glyphs
            lab += f"   lambda = {float(np.asarray(eigenvalues)[i]):.4g}"
        labels.append(lab)
    return render_sheet(panels, labels, columns=columns, title=title)
