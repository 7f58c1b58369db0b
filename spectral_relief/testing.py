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

__all__ = ["ImageDifference", "image_difference", "assert_images_close", "load_png",
           "check_reference_image", "regenerate_images", "REGEN_ENV"]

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
        raise ParameterError(f"{name} must be an (h, w), (h, w, 3) or (h, w, 4) image, got {arr.shape}")
    if arr.dtype != np.uint8:
        raise ParameterError(f"{name} must be uint8, got {arr.dtype}")
    return arr


def image_difference(actual, expected, *, pixel_tol: int = 16) -> dict:
    """Statistics of ``actual - expected`` (uint8 images of the same shape).

    Returns a dict with ``rms`` (RMS over all channels, in 0-255 units),
    ``max`` (largest channel difference), and ``bad_fraction`` (share of pixels
    where some channel differs by more than ``pixel_tol``).
    """
    a = _as_image(actual, "actual").astype(np.int16)
    e = _as_image(expected, "expected").astype(np.int16)
    if a.shape != e.shape:
        raise ParameterError(f"images differ in shape: actual {a.shape}, expected {e.shape}")
    d = np.abs(a - e)
    return {"rms": float(np.sqrt(np.mean(d.astype(np.float64) ** 2))),
            "max": int(d.max()) if d.size else 0,
            "bad_fraction": float(np.mean(d.max(axis=2) > pixel_tol)) if d.size else 0.0}


def _diff_image(actual: np.ndarray, expected: np.ndarray, pixel_tol: int) -> np.ndarray:
    """Side by side: expected | actual | difference (amplified, bad pixels in red)."""
    a, e = actual[:, :, :3], expected[:, :, :3]
    if a.shape[2] == 1:
        a, e = np.repeat(a, 3, axis=2), np.repeat(e, 3, axis=2)
    d = np.abs(a.astype(np.int16) - e.astype(np.int16)).max(axis=2)
    amp = np.clip(d * 4, 0, 255).astype(np.uint8)
    diff = np.repeat(amp[:, :, None], 3, axis=2)
    diff[d > pixel_tol] = (255, 0, 0)
    return np.concatenate([e, a, diff], axis=1)


def assert_images_close(actual, expected, *, rms_tol: float = 2.0, pixel_tol: int = 16,
                        max_bad_fraction: float = 0.005, diff_path=None) -> dict:
    """Assert that two images match within tolerances.

    Parameters
    ----------
    actual, expected : (h, w[, c]) uint8 arrays
    rms_tol : float
        Largest RMS difference allowed, in 0-255 units.
    pixel_tol : int
        A pixel is *bad* when a channel differs by more than this.
    max_bad_fraction : float
        Largest share of bad pixels allowed.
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
    stats = image_difference(a, e, pixel_tol=pixel_tol)
    if stats["rms"] <= rms_tol and stats["bad_fraction"] <= max_bad_fraction:
        return stats
    written = None
    if diff_path is not None:
        from .render import save_png

        written = save_png(_diff_image(a, e, pixel_tol), diff_path)
    raise ImageDifference(
        f"images differ: RMS {stats['rms']:.3f} (tolerance {rms_tol}), "
        f"{100 * stats['bad_fraction']:.3f}% of pixels off by more than {pixel_tol} "
        f"(tolerance {100 * max_bad_fraction:.3f}%), largest difference {stats['max']}"
        + (f"; diff image: {written}" if written else ""),
        stats=stats, diff_path=written)


def load_png(path) -> np.ndarray:
    """Read a PNG as an ``(h, w, 3)`` uint8 array."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8).copy()


def regenerate_images() -> bool:
    """Whether reference images should be rewritten (``SPECTRAL_RELIEF_REGEN_IMAGES=1``)."""
    return os.environ.get(REGEN_ENV, "").strip().lower() in ("1", "true", "yes")


def check_reference_image(actual, reference_path, *, diff_dir=None, regenerate: bool | None = None,
                          **tolerances) -> dict:
    """Compare ``actual`` with the reference PNG at ``reference_path``.

    With regeneration on (``regenerate=True`` or ``SPECTRAL_RELIEF_REGEN_IMAGES=1``)
    the image is written as the new reference and the comparison is skipped
    (the return value says so); a missing reference fails otherwise.  On a
    mismatch the diff image goes to ``diff_dir`` (default: next to the
    reference, named ``NAME.diff.png``).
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
