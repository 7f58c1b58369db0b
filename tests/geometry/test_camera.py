"""spectral_relief.geometry.camera: one table of views, one meaning of a view vector
(object -> eye), right-handed bases, pixel rays."""

from __future__ import annotations

import numpy as np
import pytest

from spectral_relief.geometry import camera as C
from spectral_relief.geometry import depthmap
from spectral_relief.errors import ParameterError


@pytest.mark.parametrize("name, eye", [
    ("front", (0, 0, 1)), ("z", (0, 0, 1)), ("back", (0, 0, -1)), ("-z", (0, 0, -1)),
    ("right", (1, 0, 0)), ("x", (1, 0, 0)), ("left", (-1, 0, 0)), ("-x", (-1, 0, 0)),
    ("top", (0, 1, 0)), ("y", (0, 1, 0)), ("bottom", (0, -1, 0)), ("-y", (0, -1, 0)),
    ("iso", np.ones(3) / np.sqrt(3)), ("+Z", (0, 0, 1))])
def test_named_views_point_from_the_object_to_the_eye(name, eye):
    assert np.allclose(C.eye_direction(name), eye)
    f, r, u = C.view_basis(name)
    assert np.allclose(f, -np.asarray(eye, float))
    # right-handed, orthonormal: right x up = -forward
    assert np.allclose(np.cross(r, u), -f)
    assert np.allclose([f @ r, f @ u, r @ u], 0, atol=1e-12)
    # the one wrapper the relief code calls: forward, for names and vectors alike
    assert np.allclose(depthmap.view_direction(name), f)


def test_a_vector_means_the_same_as_the_name():
    for name, vec in [("front", "0,0,3"), ("left", (-2.0, 0, 0)), ("top", [0, 5, 0])]:
        assert np.allclose(C.eye_direction(vec), C.eye_direction(name))
        assert np.allclose(depthmap.view_direction(vec), depthmap.view_direction(name))


def test_default_up_keeps_images_unmirrored():
    # side views: y up; top: -z up, bottom: +z up; +x on the image's right
    # for front, top and bottom
    for name, up in [("front", (0, 1, 0)), ("right", (0, 1, 0)), ("top", (0, 0, -1)),
                     ("bottom", (0, 0, 1))]:
        f, r, u = C.view_basis(name)
        assert np.allclose(u, up)
    for name in ("front", "top", "bottom"):
        assert np.allclose(C.view_basis(name)[1], (1, 0, 0))
    # a vector view straight down gets the top view's frame
    assert np.allclose(np.stack(C.view_basis((0, 3, 0))), np.stack(C.view_basis("top")))


def test_up_is_orthogonalised_and_checked():
    f, r, u = C.view_basis("front", up=(1, 1, 0))
    assert np.allclose(u, np.array([1, 1, 0]) / np.sqrt(2))
    with pytest.raises(ParameterError, match="up"):
        C.view_basis("front", up=(0, 0, 2))
    with pytest.raises(ParameterError, match="up"):
        C.view_basis("front", up=(0, 0, 0))


@pytest.mark.parametrize("bad", ["sideways", "1,2", (0, 0, 0), (np.nan, 0, 1), "a,b,c", None])
def test_bad_views_raise_one_line_parameter_errors(bad):
    with pytest.raises(ParameterError) as info:
        C.eye_direction(bad)
    assert "\n" not in str(info.value)


def test_fit_camera_rays_and_projection_agree():
    V = np.random.default_rng(0).normal(size=(50, 3))
    for proj in ("orthographic", "perspective"):
        cam = C.fit_camera(V, view=(1, 2, 3), projection=proj, size=(64, 48))
        rows, cols, depth = cam.project(V)
        assert (depth > 0).all()
        assert rows.min() >= 0 and rows.max() <= 47 and cols.min() >= 0 and cols.max() <= 63
        # the ray through a point's projected pixel coordinates passes through it
        O, D = cam.rays_at(rows, cols)
        X = O + depth[:, None] * D
        assert np.allclose(X, V, atol=1e-9)
        # the eye is on the side the view names
        assert (cam.eye - V.mean(axis=0)) @ np.array([1, 2, 3]) > 0


def test_rays_at_pixel_centres_are_rays():
    cam = C.fit_camera(np.eye(3), size=(20, 16))
    O, D = cam.rays()
    rows, cols = np.divmod(np.arange(20 * 16), 20)
    O2, D2 = cam.rays_at(rows, cols)
    assert np.allclose(O, O2) and np.allclose(D, D2)
    O3, _ = cam.rays_at(rows, cols, shift=np.ones(3), dtype=np.float32)
    assert O3.dtype == np.float32 and np.allclose(O3, O - 1, atol=1e-5)
