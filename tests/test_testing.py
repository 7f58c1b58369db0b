"""spectral_relief.testing: image comparison with tolerances and diff images."""

from __future__ import annotations

import numpy as np
import pytest

from spectral_relief.errors import ParameterError
from spectral_relief.testing import (REGEN_ENV, ImageDifference, assert_images_close,
                                     check_reference_image, image_difference, load_png)


def _img(seed=0, shape=(30, 40, 3)):
    return np.random.default_rng(seed).integers(0, 256, size=shape, dtype=np.uint8)


def test_identical_images_pass():
    a = _img()
    stats = assert_images_close(a, a.copy())
    assert stats == {"rms": 0.0, "max": 0, "bad_fraction": 0.0, "ssim": 1.0}


def test_statistics_against_hand_computed_values():
    a = np.zeros((10, 10, 3), np.uint8)
    b = a.copy()
    b[0, 0] = (30, 0, 0)    # one bad pixel (30 > 16)
    b[1, 1] = (10, 10, 10)  # one pixel within pixel_tol
    s = image_difference(a, b, pixel_tol=16, blur=0)
    assert s["max"] == 30
    assert s["bad_fraction"] == pytest.approx(0.01)
    assert s["rms"] == pytest.approx(np.sqrt((30 ** 2 + 3 * 10 ** 2) / 300))
    # blurred over a pixel, one isolated pixel off by 30 is no longer bad
    assert image_difference(a, b, pixel_tol=16)["bad_fraction"] == 0.0


def test_ssim_is_one_for_equal_images_and_drops_with_structure():
    from spectral_relief.testing import ssim

    a = _img(4, shape=(40, 40, 3))
    assert ssim(a, a) == pytest.approx(1.0)
    b = a.copy()
    b[10:30, 10:30] = 0
    assert ssim(a, b) < 0.8
    # a one-pixel shift of a smooth image is nearly invisible to SSIM
    x = np.linspace(0, 255, 64)
    smooth = np.repeat(np.tile(x, (64, 1))[:, :, None], 3, axis=2).astype(np.uint8)
    assert ssim(smooth[:, 1:], smooth[:, :-1]) > 0.95


def test_subpixel_edge_shift_passes_a_moved_block_fails():
    a = np.full((40, 40, 3), 200, np.uint8)
    a[:, :20] = 40
    a[:, 20] = 120  # an anti-aliased edge
    b = a.copy()
    b[:, 20] = 80  # the edge moves by a quarter of a pixel
    assert_images_close(a, b)
    c = a.copy()
    c[:, 20:24] = 40  # the edge moves by 4 px
    with pytest.raises(ImageDifference):
        assert_images_close(a, c)


def test_small_noise_within_tolerance_passes():
    a = _img(1).astype(int)
    b = np.clip(a + np.random.default_rng(2).integers(-2, 3, size=a.shape), 0, 255)
    assert_images_close(a.astype(np.uint8), b.astype(np.uint8), rms_tol=2.0)


def test_failure_writes_a_diff_image(tmp_path):
    a = np.zeros((20, 30, 3), np.uint8)
    b = a.copy()
    b[5:10, 5:10] = 255
    diff = tmp_path / "d.png"
    with pytest.raises(ImageDifference) as info:
        assert_images_close(a, b, diff_path=diff)
    assert isinstance(info.value, AssertionError)
    assert info.value.diff_path == diff and diff.exists()
    d = load_png(diff)
    assert d.shape == (20, 90, 3)  # expected | actual | difference
    assert (d[5:10, 65:70] == (255, 0, 0)).all()  # bad pixels in red
    assert "SSIM" in str(info.value)


def test_bad_fraction_tolerance_is_respected():
    a = np.zeros((10, 10, 3), np.uint8)
    b = a.copy()
    b[0, :5] = 100  # 5% of pixels bad
    assert_images_close(a, b, min_ssim=0, blur=0, max_bad_fraction=0.05)
    with pytest.raises(ImageDifference):
        assert_images_close(a, b, min_ssim=0, blur=0, max_bad_fraction=0.04)


def test_shape_and_dtype_errors():
    with pytest.raises(ImageDifference, match="shape"):
        assert_images_close(_img(shape=(10, 10, 3)), _img(shape=(10, 11, 3)))
    with pytest.raises(ParameterError, match="uint8"):
        assert_images_close(np.zeros((4, 4, 3)), np.zeros((4, 4, 3)))


def test_reference_regeneration_and_missing(tmp_path, monkeypatch):
    ref = tmp_path / "ref.png"
    a = _img(3)
    monkeypatch.delenv(REGEN_ENV, raising=False)
    with pytest.raises(ImageDifference, match="missing"):
        check_reference_image(a, ref)
    monkeypatch.setenv(REGEN_ENV, "1")
    assert check_reference_image(a, ref) == {"written": str(ref)}
    monkeypatch.delenv(REGEN_ENV)
    assert check_reference_image(a, ref)["rms"] == 0.0
    with pytest.raises(ImageDifference):
        check_reference_image(_img(4), ref, diff_dir=tmp_path)
    assert (tmp_path / "ref.diff.png").exists()
