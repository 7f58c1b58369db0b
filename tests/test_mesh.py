import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from spectral_relief import Mesh, MeshError, SpectralReliefError


def test_mesh_copies_and_freezes():
    V = np.eye(3)
    F = np.array([[0, 1, 2]])
    m = Mesh(V, F)
    V[0, 0] = 5.0
    assert m.vertices[0, 0] == 1.0
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 2.0
    Vo, Fo = m
    assert Vo is m.V and Fo is m.F


@pytest.mark.parametrize("V,F,msg", [
    (np.zeros((3, 2)), [[0, 1, 2]], "shape (n, 3)"),
    (np.zeros((3, 3)), [[0, 1]], "shape (m, 3)"),
    (np.zeros((3, 3)), [[0, 1, 3]], "reference vertex 3 but the mesh has 3 vertices"),
    (np.zeros((3, 3)), [[0, -1, 2]], "reference vertex -1"),
    (np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0.0]]), [[0, 1, 2]], "NaN or infinite"),
    (np.array([[0, 0, 0], [1, np.inf, 0], [0, 1, 0.0]]), [[0, 1, 2]], "first: vertex 1"),
    (np.zeros((3, 3)), [[0, 1, 1.5]], "integers"),
    ([["a", "b", "c"]] * 3, [[0, 1, 2]], "not numeric"),
])
def test_mesh_rejects_bad_arrays(V, F, msg):
    with pytest.raises(MeshError) as info:
        Mesh(V, F)
    assert msg in str(info.value)
    assert isinstance(info.value, SpectralReliefError)


def test_content_hash_changes_with_content():
    m = Mesh(np.eye(3), [[0, 1, 2]])
    assert m.content_hash() == Mesh(np.eye(3), [[0, 1, 2]]).content_hash()
    assert m.content_hash() != Mesh(2 * np.eye(3), [[0, 1, 2]]).content_hash()
    assert m.content_hash() != Mesh(np.eye(3), [[0, 2, 1]]).content_hash()


@settings(max_examples=200, deadline=None)
@given(V=hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, max_side=6)),
       F=hnp.arrays(np.int64, hnp.array_shapes(min_dims=1, max_dims=3, max_side=6),
                    elements=st.integers(-10, 10)))
def test_random_arrays_give_a_mesh_or_a_mesh_error(V, F):
    try:
        m = Mesh(V, F)
    except MeshError as exc:
        assert str(exc)
        return
    assert np.isfinite(m.V).all()
    assert m.F.size == 0 or (m.F.min() >= 0 and m.F.max() < m.n_vertices)
