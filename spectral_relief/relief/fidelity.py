"""How faithful a relief solid looks against its input, from the two meshes alone.

The figures of issue 24 (docs/quality.md), computed on the written solid as
a file-based check does, so that the JSON says what the renders show:

- **appearance**: the structural similarity (SSIM, Wang et al. 2004, Gaussian
  window of 1.5 grid points) of Lambertian shading images of the relief and
  of the input, each seen orthographically along the view axis over its own
  outline's box, under three lights 45 degrees off the axis (upper left,
  upper right, below), averaged over the union of the two outlines;
- **roughness gain**, **steps gain**, **needles**: the grid figures of
  :mod:`~spectral_relief.relief.quality` on the two height maps, the
  relief's over the input's;
- **outline IoU**: the overlap of the two outlines on the common grid.

The relief's figure is what stands off its plate: the solid's top with the
plate (and everything at or below it) masked out.  Each map spans its own
outline's box, 400 points across; for the images, the relief's is
resampled onto the input's grid, so that pixel ``(i, j)`` of one is the same
place of the figure in the other.  The grid figures take each map as cast.
These are the definitions of ``../shared/tools/reliefcheck.py``, the
project's independent check, written anew here; they agree to within 0.001
on homer and the cow (tests/relief/test_fidelity.py).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..geometry.raycast import RayCaster
from ..meshops.normals import face_normals
from .quality import needle_count, roughness, step_share

__all__ = ["LIGHTS", "FrontView", "front_view", "shading", "ssim", "solid_fidelity"]

#: Unit light directions (toward the light), 45 degrees off the view axis +z:
#: upper left, upper right, below.
LIGHTS = np.array([[-0.5, 0.5, np.sqrt(0.5)], [0.5, 0.5, np.sqrt(0.5)],
                   [0.0, -np.sqrt(0.5), np.sqrt(0.5)]])
#: Grid points across the figure's box (x) on every map.
RESOLUTION = 400


class FrontView:
    """A mesh seen along -z on a grid: height, shading normal and mask.

    Attributes
    ----------
    height : (H, W) float array
        Height of the first hit (NaN where no ray hits).
    normal : (H, W, 3) float array
        Unit normal of the face hit, turned toward the viewer (0 off the mask).
    mask : (H, W) bool array
        Where the figure is.
    """

    def __init__(self, height: np.ndarray, normal: np.ndarray, mask: np.ndarray):
        self.height = height
        self.normal = normal
        self.mask = mask


def front_view(caster: RayCaster, normals: np.ndarray, box: tuple[float, float, float, float],
               shape: tuple[int, int], top: float) -> FrontView:
    """Cast one vertical ray per grid point of ``box`` and shade with the faces' normals.

    Parameters
    ----------
    caster : RayCaster
        The mesh's caster.
    normals : (m, 3) float array
        Unit normals of its faces.
    box : (x0, y0, x1, y1)
        The grid's corners: column 0 at ``x0``, row 0 at ``y1`` (image
        convention, up is up).
    shape : (H, W)
        Rows and columns.
    top : float
        A height above the mesh, where the rays start.

    Returns
    -------
    FrontView
    """
    x0, y0, x1, y1 = box
    H, W = shape
    gx, gy = np.meshgrid(np.linspace(x0, x1, W), np.linspace(y1, y0, H))
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)], axis=1)
    t, tri = caster.cast(origins, np.array([0.0, 0.0, -1.0]))
    mask = (tri >= 0).reshape(H, W)
    n = np.zeros((tri.size, 3))
    n[tri >= 0] = normals[tri[tri >= 0]]
    n[n[:, 2] < 0] *= -1.0  # a face seen from either side shades the same
    height = np.where(mask, top - t.reshape(H, W), np.nan)
    return FrontView(height, n.reshape(H, W, 3), mask)


def shading(view: FrontView, light: np.ndarray) -> np.ndarray:
    """Lambertian image ``max(0, n . l)`` of a view under a unit light, 0 off its mask.

    Parameters
    ----------
    view : FrontView
    light : (3,) float array
        Unit direction toward the light.

    Returns
    -------
    (H, W) float array
        In [0, 1].
    """
    return np.where(view.mask, np.clip(view.normal @ light, 0.0, 1.0), 0.0)


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray, sigma: float = 1.5) -> float:
    """Mean structural similarity of two images in [0, 1] over a mask.

    Wang, Bovik, Sheikh and Simoncelli (2004) with a Gaussian window of
    standard deviation ``sigma`` pixels and their constants ``K1 = 0.01``,
    ``K2 = 0.03`` for a dynamic range of 1.

    Parameters
    ----------
    a, b : (H, W) float array
    mask : (H, W) bool array
        Where the mean is taken.
    sigma : float
        The window's standard deviation, in pixels.

    Returns
    -------
    float
        1 for identical images; NaN on an empty mask.
    """
    if not mask.any():
        return float("nan")
    c1, c2 = 0.01 ** 2, 0.03 ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return ndimage.gaussian_filter(x, sigma)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a ** 2
    var_b = blur(b * b) - mu_b ** 2
    cov = blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / (
        (mu_a ** 2 + mu_b ** 2 + c1) * (var_a + var_b + c2))
    return float(s[mask].mean())


def _box(P: np.ndarray) -> tuple[float, float, float, float]:
    lo, hi = P.min(axis=0), P.max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _top(V: np.ndarray) -> float:
    return float(V[:, 2].max() + 1.0 + np.abs(V[:, 2]).max())


def _figure_box(V: np.ndarray, F: np.ndarray, plate: float,
                tol: float) -> tuple[float, float, float, float] | None:
    """Return the box of the faces that stand more than ``tol`` above the plate, or None.

    Taken from the mesh, not from a coarse cast: a box snapped to a coarse
    grid shifts the relief's image against the input's by up to a pixel,
    which alone costs an identical faceted copy 0.04-0.07 of SSIM.
    """
    up = V[:, 2] > plate + tol
    faces = F[up[F].any(axis=1)]
    if not faces.size:
        return None
    P = V[faces.reshape(-1)]
    return _box(P)


def _onto(view: FrontView, shape: tuple[int, int]) -> FrontView:
    """Resample a view onto another grid over the same box (normals bilinear, mask nearest)."""
    zoom = (shape[0] / view.mask.shape[0], shape[1] / view.mask.shape[1])
    floor = float(np.nanmin(view.height[view.mask])) if view.mask.any() else 0.0
    height = ndimage.zoom(np.where(view.mask, view.height, floor), zoom, order=1)
    normal = ndimage.zoom(view.normal, zoom + (1,), order=1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True) + 1e-12
    mask = ndimage.zoom(view.mask.astype(np.float64), zoom, order=0) > 0.5
    H, W = shape
    return FrontView(height[:H, :W], normal[:H, :W], mask[:H, :W])


def solid_fidelity(input_V: np.ndarray, input_F: np.ndarray, solid_V: np.ndarray,
                   solid_F: np.ndarray, *, plate: float = 0.0,
                   box: tuple[float, float, float, float] | None = None,
                   register: bool = True) -> dict:
    """Compare a relief solid with its input as a viewer sees them.

    Parameters
    ----------
    input_V : (n, 3) float array
    input_F : (m, 3) int array
        The input scene in the relief frame, undeformed (the viewer along +z,
        any scale: only the images are compared).
    solid_V : (p, 3) float array
    solid_F : (q, 3) int array
        The relief solid (or the relief surface), its plate's top at height
        ``plate``.
    plate : float
        Height of the plate's top (the relief plane).
    box : (x0, y0, x1, y1), optional
        The relief's figure box; by default the box of the faces that stand
        off the plate.
    register : bool
        Move each edge of the box by up to a pixel where that raises the
        appearance (the default).  Without it, and with the box a file-based
        check found, the figures are that check's.

    Returns
    -------
    dict
        ``appearance`` (mean SSIM over the three :data:`LIGHTS`),
        ``appearance_unregistered`` (on the box as found),
        ``registration_px`` (the largest edge move), ``roughness_gain``,
        ``steps_gain``, ``needles``, ``needles_input``, ``outline_iou``;
        the relief's figures are NaN (and ``needles`` 0) when nothing
        stands off the plate.
    """
    in_caster = RayCaster(input_V, input_F)
    box_in = _box(input_V)
    w = max(box_in[2] - box_in[0], 1e-12)
    shape = (max(8, int(round(RESOLUTION * (box_in[3] - box_in[1]) / w))), RESOLUTION)
    ref = front_view(in_caster, face_normals(input_V, input_F), box_in, shape, _top(input_V))
    del in_caster
    caster = RayCaster(solid_V, solid_F)
    normals = face_normals(solid_V, solid_F)
    rng = float(np.ptp(solid_V[:, 2]))
    tol = 1e-3 * rng if rng > 0 else 1e-9
    box = _figure_box(solid_V, solid_F, plate, tol) if box is None else box
    nan = float("nan")
    if box is None:
        return {"appearance": nan, "roughness_gain": nan, "steps_gain": nan, "needles": 0,
                "needles_input": needle_count(ref.height, ref.mask), "outline_iou": 0.0}

    def cast_box(b: tuple[float, float, float, float]) -> FrontView:
        """Cast the relief over ``b`` at its own aspect, 400 points across."""
        own = (max(8, int(round(RESOLUTION * (b[3] - b[1]) / max(b[2] - b[0], 1e-12)))),
               RESOLUTION)
        v = front_view(caster, normals, b, own, _top(solid_V))
        v.mask &= v.height > plate + tol
        return v

    def look(b: tuple[float, float, float, float]) -> tuple[float, FrontView]:
        """Score the relief's box ``b``: its image resampled onto the input's grid."""
        v = _onto(cast_box(b), shape)
        u = ref.mask | v.mask
        return float(np.mean([ssim(shading(ref, L), shading(v, L), u) for L in LIGHTS])), v

    own_view = cast_box(box)
    appearance, out = look(box)
    unregistered = appearance
    best = box
    px = (box[2] - box[0]) / (shape[1] - 1), (box[3] - box[1]) / (shape[0] - 1)
    # Register: each edge of the box in turn, within a pixel.  A relief's
    # outline is known only to its own sampling (a heightfield's pixel, the
    # tolerance above the plate), and SSIM drops with a one-pixel scale error
    # (the cow: 0.71 -> 0.63), which is not what a viewer sees.
    for edge in range(4 if register else 0):
        start = best
        for move in (-1.0, -0.5, 0.5, 1.0):
            b = list(start)
            b[edge] += move * px[edge % 2]
            score, v = look((b[0], b[1], b[2], b[3]))
            if score > appearance:
                appearance, out, best = score, v, (b[0], b[1], b[2], b[3])
    shift = max(abs(a - b) / px[i % 2] for i, (a, b) in enumerate(zip(best, box)))
    union = ref.mask | out.mask
    r_in = roughness(ref.height, ref.mask)
    steps_in = step_share(ref.height, ref.mask)
    return {
        "appearance": appearance,
        "appearance_unregistered": unregistered,
        "registration_px": float(shift),
        # The grid figures on the relief's own grid, as sampled.
        "roughness_gain": roughness(own_view.height, own_view.mask) / r_in if r_in > 0 else nan,
        "steps_gain": step_share(own_view.height, own_view.mask) / max(steps_in, 1e-4),
        "needles": needle_count(own_view.height, own_view.mask),
        "needles_input": needle_count(ref.height, ref.mask),
        "outline_iou": float(np.count_nonzero(ref.mask & out.mask))
        / max(float(np.count_nonzero(union)), 1.0),
    }
