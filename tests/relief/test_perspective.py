import numpy as np
import pytest

from spectral_relief import ParameterError
from spectral_relief.relief.perspective import forced_perspective, vanishing_point_for_strength


def test_hand_cases():
    u = [0.0, 0.0, 10.0]
    a = [1.0, 2.0, -10.0]
    V = np.array([[3.0, 4.0, 10.0],    # on the view plane: does not move
                  [5.0, -6.0, -10.0],  # at the vanishing depth: lands on a
                  [3.0, 4.0, 0.0]])    # halfway in t: t = (0 - 10) / (-20) = 0.5
    out = forced_perspective(V, viewpoint=u, vanishing=a)
    np.testing.assert_allclose(out[0], V[0])
    np.testing.assert_allclose(out[1], [1.0, 2.0, -10.0])
    np.testing.assert_allclose(out[2], [3 - (3 - 1) * 0.5, 4 - (4 - 2) * 0.5, 0.0])
    assert np.all(out[:, 2] == V[:, 2])


def test_none_is_identity_and_input_untouched():
    V = np.random.default_rng(0).random((20, 3))
    keep = V.copy()
    out = forced_perspective(V, viewpoint=[0, 0, 5], vanishing=None)
    np.testing.assert_array_equal(out, V)
    out2 = forced_perspective(V, viewpoint=[0, 0, 5], vanishing=[0, 0, -5])
    np.testing.assert_array_equal(V, keep)
    assert not np.allclose(out2, V)


def test_vanishing_at_view_plane_is_an_error():
    with pytest.raises(ParameterError, match="a_z < 0"):
        forced_perspective([[0, 0, 0.0]], viewpoint=[0, 0, 3], vanishing=[1, 1, 3])


def test_strength_places_plane_points():
    a = vanishing_point_for_strength([0.0, 0.0], 10.0, 0.25)
    out = forced_perspective([[4.0, 0, 0]], viewpoint=[0, 0, 10], vanishing=a)
    np.testing.assert_allclose(out[0, 0], 3.0)  # moved 25 % of the way toward x = 0
    with pytest.raises(ParameterError):
        vanishing_point_for_strength([0, 0], 10.0, 1.0)
