"""Helpers for tests that compare images: renders against reference images.

:func:`assert_images_close` compares two images with tolerances on the RMS
difference and on the share of pixels that differ by more than a threshold,
and writes a diff image when they do not match, so that a failing visual test
leaves something to look at.  :func:`check_reference_image` compares against
a PNG kept with the tests and rewrites it when regeneration is asked for
(environment variable ``SPECTRAL_RELIEF_REGEN_IMAGES=1``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import ParameterError

__all__ = ["ImageDifference", "image_difference", "assert_images_close", "ssim", "load_png",
           "check_reference_image", "regenerate_images", "REGEN_ENV", "midpoint_subdivide",
           "sphere_on_ground", "shadow_outline_shift", "ground_region"]

#: Set this environment variable to 1 to rewrite reference images.
REGEN_ENV = "SPECTRAL_RELIEF_REGEN_IMAGES"


class ImageDifference(AssertionError):
    """Two images differ by more than the tolerances; ``diff_path`` names the diff image."""

    def __init__(self, message: str, *, stats: dict, diff_path: Path | None):
        super().__init__(message)
        self.stats = stats
        self.diff_path = diff_path


def _as_image(a, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 3, 4):
        raise ParameterError(
            f"{name} must be an (h, w), (h, w, 3) or (h, w, 4) image, got {arr.shape}")
    if arr.dtype != np.uint8:
        raise ParameterError(f"{name} must be uint8, got {arr.dtype}")
    return arr


def _luma(img: np.ndarray) -> np.ndarray:
    img = img.astype(np.float64)
    if img.shape[2] >= 3:
        return img[:, :, 0] * 0.299 + img[:, :, 1] * 0.587 + img[:, :, 2] * 0.114
    return img[:, :, 0]


def ssim(actual, expected, *, sigma: float = 1.5) -> float:
    """Compute the mean SSIM of two images' luminance (Wang et al. 2004, K1 0.01, K2 0.03).

    Parameters
    ----------
    actual, expected : (h, w), (h, w, 3) or (h, w, 4) uint8 arrays
        The two images, of the same height and width.
    sigma : float
        Standard deviation of the Gaussian window, pixels.

    Returns
    -------
    float
        The mean SSIM (1 for equal images).

    Raises
    ------
    ParameterError
        When an image is not uint8 of one of these shapes, or the shapes differ.
    """
    from .relief.fidelity import ssim as masked_ssim

    x, y = _luma(_as_image(actual, "actual")), _luma(_as_image(expected, "expected"))
    if x.shape != y.shape:
        raise ParameterError(f"images differ in shape: actual {x.shape}, expected {y.shape}")
    return masked_ssim(x / 255.0, y / 255.0, np.ones(x.shape, bool), sigma=sigma)


def _blurred_diff(a: np.ndarray, e: np.ndarray, blur: float) -> np.ndarray:
    """Largest channel of the (Gaussian-blurred, ``blur`` px) absolute difference, ``(h, w)``."""
    d = np.abs(a.astype(np.float64) - e.astype(np.float64))
    if blur > 0:
        from scipy.ndimage import gaussian_filter

        d = gaussian_filter(d, (blur, blur, 0), mode="nearest")
    return d.max(axis=2)


def image_difference(actual, expected, *, pixel_tol: int = 16, blur: float = 1.0) -> dict:
    """Compute statistics of ``actual - expected``.

    Parameters
    ----------
    actual, expected : (h, w[, c]) uint8 arrays
        The two images, of the same shape (c is 1, 3 or 4).
    pixel_tol : int
        A pixel is *bad* when its blurred difference exceeds this in a channel.
    blur : float
        Gaussian blur of the difference, pixels (0: not blurred).

    Returns
    -------
    dict
        ``rms`` (over all channels, 0-255 units), ``max`` (largest channel
        difference), ``bad_fraction`` (share of bad pixels), ``ssim``.

    Raises
    ------
    ParameterError
        When an image is not uint8 of a valid shape, or the shapes differ.
    """
    a = _as_image(actual, "actual")
    e = _as_image(expected, "expected")
    if a.shape != e.shape:
        raise ParameterError(f"images differ in shape: actual {a.shape}, expected {e.shape}")
    d = np.abs(a.astype(np.int16) - e.astype(np.int16))
    if not d.size:
        return {"rms": 0.0, "max": 0, "bad_fraction": 0.0, "ssim": 1.0}
    return {"rms": float(np.sqrt(np.mean(d.astype(np.float64) ** 2))),
            "max": int(d.max()),
            "bad_fraction": float(np.mean(_blurred_diff(a, e, blur) > pixel_tol)),
            "ssim": 1.0 if not d.any() else ssim(a, e)}


def _diff_image(actual: np.ndarray, expected: np.ndarray, pixel_tol: int,
                blur: float = 0.0) -> np.ndarray:
    """Side by side: expected | actual | difference (amplified, bad pixels in red)."""
    a, e = actual[:, :, :3], expected[:, :, :3]
    if a.shape[2] == 1:
        a, e = np.repeat(a, 3, axis=2), np.repeat(e, 3, axis=2)
    d = np.abs(a.astype(np.int16) - e.astype(np.int16)).max(axis=2)
    amp = np.clip(d * 4, 0, 255).astype(np.uint8)
    diff = np.repeat(amp[:, :, None], 3, axis=2)
    diff[_blurred_diff(a, e, blur) > pixel_tol] = (255, 0, 0)
    return np.concatenate([e, a, diff], axis=1)


def assert_images_close(actual, expected, *, min_ssim: float = 0.98, pixel_tol: int = 16,
                        max_bad_fraction: float = 0.005, blur: float = 1.0,
                        rms_tol: float | None = None, diff_path=None) -> dict:
    """Assert that two images match perceptually, within tolerances.

    Parameters
    ----------
    actual, expected : (h, w[, c]) uint8 arrays
    min_ssim : float
        Smallest structural similarity allowed (1: identical).
    pixel_tol : int
        A pixel is *bad* when its blurred difference exceeds this in a channel.
    max_bad_fraction : float
        Largest share of bad pixels allowed.
    blur : float
        Gaussian blur of the difference, pixels (0: compare pixel by pixel).
    rms_tol : float, optional
        Largest RMS difference allowed, in 0-255 units (not checked by default).
    diff_path : path, optional
        Where to write a diff image (expected | actual | difference) on failure.

    Returns
    -------
    dict
        The statistics of :func:`image_difference` (when the images match).

    Raises
    ------
    ImageDifference
        (an ``AssertionError``) when the shapes differ or a tolerance is exceeded.
    """
    a = _as_image(actual, "actual")
    e = _as_image(expected, "expected")
    if a.shape != e.shape:
        raise ImageDifference(f"images differ in shape: actual {a.shape}, expected {e.shape}",
                              stats={}, diff_path=None)
    stats = image_difference(a, e, pixel_tol=pixel_tol, blur=blur)
    if (stats["ssim"] >= min_ssim and stats["bad_fraction"] <= max_bad_fraction
            and (rms_tol is None or stats["rms"] <= rms_tol)):
        return stats
    written = None
    if diff_path is not None:
        from .render import save_png

        written = save_png(_diff_image(a, e, pixel_tol, blur), diff_path)
    raise ImageDifference(
        f"images differ: SSIM {stats['ssim']:.4f} (minimum {min_ssim}), "
        f"{100 * stats['bad_fraction']:.3f}% of pixels off by more than {pixel_tol} after a "
        f"{blur:g} px blur (tolerance {100 * max_bad_fraction:.3f}%), RMS {stats['rms']:.3f}"
        + (f" (tolerance {rms_tol})" if rms_tol is not None else "")
        + f", largest difference {stats['max']}"
        + (f"; diff image: {written}" if written else ""),
        stats=stats, diff_path=written)


def load_png(path) -> np.ndarray:
    """Read a PNG as an ``(h, w, 3)`` uint8 array.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    (h, w, 3) uint8 array
    """
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8).copy()


def regenerate_images() -> bool:
    """Say whether reference images are to be rewritten.

    Returns
    -------
    bool
        True when ``REGEN_ENV`` is 1, true or yes.
    """
    return os.environ.get(REGEN_ENV, "").strip().lower() in ("1", "true", "yes")


def check_reference_image(actual, reference_path, *, diff_dir=None, regenerate: bool | None = None,
                          **tolerances) -> dict:
    """Compare ``actual`` with the reference PNG at ``reference_path``.

    With regeneration on, the image is written as the new reference and the
    comparison is skipped; a missing reference fails otherwise.

    Parameters
    ----------
    actual : (h, w[, c]) uint8 array
    reference_path : str or os.PathLike
        The reference PNG.
    diff_dir : str or os.PathLike, optional
        Folder of the diff image on a mismatch (default: beside the reference,
        named ``NAME.diff.png``).
    regenerate : bool, optional
        Write ``actual`` as the new reference (default: :func:`regenerate_images`).
    **tolerances
        Passed on to :func:`assert_images_close`.

    Returns
    -------
    dict
        ``{"written": path}`` when the reference was rewritten, else the
        statistics of :func:`image_difference`.

    Raises
    ------
    ImageDifference
        When the reference is missing or the images differ beyond the tolerances.
    """
    ref = Path(reference_path)
    regen = regenerate_images() if regenerate is None else bool(regenerate)
    if regen:
        from .render import save_png

        save_png(np.asarray(actual), ref)
        return {"written": str(ref)}
    if not ref.exists():
        raise ImageDifference(f"reference image {ref} is missing; create it with {REGEN_ENV}=1",
                              stats={}, diff_path=None)
    diff = Path(diff_dir) / f"{ref.stem}.diff.png" if diff_dir else ref.with_suffix(".diff.png")
    return assert_images_close(actual, load_png(ref), diff_path=diff, **tolerances)


# --------------------------------------------------------------------------- test scenes

def midpoint_subdivide(V, F, times: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle into four at its edge midpoints, ``times`` times.

    The surface does not move, so shadows cast by the result must not move either.

    Parameters
    ----------
    V, F : (n, 3) float and (m, 3) int arrays
    times : int
        Number of subdivisions.

    Returns
    -------
    V, F : (n', 3) float64 and (m * 4**times, 3) int64 arrays
        The old vertices then the edge midpoints; the triangles of the subdivided mesh.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    for _ in range(times):
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(E, axis=0, return_inverse=True)
        mids = V.shape[0] + inv.reshape(3, -1).T  # (m, 3): edges 01, 12, 20
        V = np.vstack([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
        a, b, c = F.T
        ab, bc, ca = mids.T
        F = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                            np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    return V, F


def sphere_on_ground(nx: int = 24, ny: int = 12, *, sphere_subdivisions: int = 3
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """Build the shadow test scene: a sphere (radius 0.5) 0.05 above a 4 x 2 ground in z = 0.

    Parameters
    ----------
    nx, ny : int
        Ground grid vertices along x and y (the issue's grid is 24 x 12).
    sphere_subdivisions : int
        Midpoint subdivisions of the icosahedron the sphere starts from.

    Returns
    -------
    V, F : (n, 3) float64 and (m, 3) int64 arrays
        The scene; ground vertices and faces come first.
    n_ground_faces : int
    """
    xs, ys = np.meshgrid(np.linspace(-2.0, 2.0, nx), np.linspace(-1.0, 1.0, ny), indexing="ij")
    Vg = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    Fg = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    t = (1.0 + 5 ** 0.5) / 2.0
    Vs = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                   [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    Fs = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                   [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                   [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                   [8, 6, 7], [9, 8, 1]])
    Vs, Fs = midpoint_subdivide(Vs, Fs, sphere_subdivisions)
    Vs = 0.5 * Vs / np.linalg.norm(Vs, axis=1, keepdims=True) + (0.0, 0.0, 0.55)
    return np.vstack([Vg, Vs]), np.vstack([Fg, Fs + len(Vg)]), len(Fg)


def shadow_outline_shift(a, b, region) -> float:
    """Measure the mean distance between the shadow outlines of two renders of a ground.

    Each pixel's shadow coverage is read from its luminance between the lit and
    the shadowed ground's levels (so anti-aliased edges count with their
    sub-pixel position); the area between the two outlines divided by the
    outline's length is the mean shift along it.

    Parameters
    ----------
    a, b : (h, w[, c]) uint8 arrays
    region : (h, w) bool array
        The pixels to compare: ground only, no occluder.

    Returns
    -------
    float
        The mean shift, pixels.

    Raises
    ------
    ParameterError
        When the region shows no shadow, or an image is invalid.
    """
    la, lb = _luma(_as_image(a, "a")), _luma(_as_image(b, "b"))
    region = np.asarray(region, dtype=bool)
    vals = la[region]
    lit, dark = float(np.percentile(vals, 99)), float(np.percentile(vals, 1))
    if lit - dark < 20:
        raise ParameterError("no shadow on the ground region: lit and shadowed levels are equal")
    ca = np.clip((lit - la) / (lit - dark), 0.0, 1.0) * region
    cb = np.clip((lit - lb) / (lit - dark), 0.0, 1.0) * region
    m = ca > 0.5
    length = (np.count_nonzero(m[1:] != m[:-1]) + np.count_nonzero(m[:, 1:] != m[:, :-1])) / 1.27
    # 1.27 ~ 4/pi: a 4-neighbour count over-counts a curve's length on average
    return float(np.abs(ca - cb).sum() / max(length, 1.0))


def ground_region(V, F, n_ground_faces: int, camera, *, margin: int = 2) -> np.ndarray:
    """Find the pixels whose centre ray hits the ground, away from anything else.

    Parameters
    ----------
    V, F : (n, 3) float and (m, 3) int arrays
        The scene; its first ``n_ground_faces`` triangles are the ground.
    n_ground_faces : int
    camera : Camera
        The camera whose pixel-centre rays are cast.
    margin : int
        Pixels of erosion away from any non-ground pixel.

    Returns
    -------
    (h, w) bool array
    """
    from scipy.ndimage import binary_erosion

    from .geometry.raycast import RayCaster

    O, D = camera.rays()
    _, ids = RayCaster(V, F).cast(O, D)
    g = ((ids >= 0) & (ids < n_ground_faces)).reshape(camera.height, camera.width)
    return binary_erosion(g, iterations=margin) if margin else g
