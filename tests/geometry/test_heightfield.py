"""Tests of heightfield meshes and 16-bit PNG heightmaps."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from spectral_relief.meshops import topology
from spectral_relief.errors import MeshFileError, ParameterError
from spectral_relief.geometry.heightfield import heightfield_mesh, read_png16, write_png16


def _signed_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_surface_only():
    h = np.arange(12, dtype=float).reshape(3, 4)
    V, F = heightfield_mesh(h, pixel_size=0.5)
    assert V.shape == (12, 3) and F.shape == (2 * 2 * 3, 3)
    # Image row 0 is the top (largest y); heights are z.
    assert V[0].tolist() == [0.0, 1.0, 0.0] and V[11].tolist() == [1.5, 0.0, 11.0]
    assert topology.boundary_edge_count(F) == 2 * (2 + 3)
    # Counter-clockwise seen from +z: every face normal has n_z > 0.
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert np.all(n[:, 2] > 0)


@pytest.mark.parametrize("shape", [(2, 2), (5, 7), (40, 31)])
def test_solid_is_watertight_manifold_and_oriented(shape):
    rng = np.random.default_rng(sum(shape))
    h = rng.random(shape)
    ps, base = 0.25, 1.5
    V, F = heightfield_mesh(h, pixel_size=ps, base=base)
    assert topology.boundary_edge_count(F) == 0
    assert topology.non_manifold_edge_count(F) == 0
    assert topology.non_manifold_vertex_count(len(V), F) == 0
    assert topology.euler_characteristic(len(V), F) == 2
    # Each directed edge used once: consistent orientation.
    he = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    assert len(np.unique(he, axis=0)) == len(he)
    # Volume: the prism under each surface triangle, down to the plate's bottom.
    z0 = h.min() - base
    top = F[: 2 * (shape[0] - 1) * (shape[1] - 1)]
    prism = (0.5 * ps * ps * (V[top, 2].mean(axis=1) - z0)).sum()
    assert _signed_volume(V, F) == pytest.approx(prism, rel=1e-12)


def test_solid_agrees_with_pymeshlab():
    pymeshlab = pytest.importorskip("pymeshlab")
    h = np.random.default_rng(0).random((12, 9))
    V, F = heightfield_mesh(h, pixel_size=1.0, base=0.5)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    topo = ms.get_topological_measures()
    assert topo["boundary_edges"] == 0 and topo["is_mesh_two_manifold"] and topo["genus"] == 0
    assert ms.get_geometric_measures()["mesh_volume"] == pytest.approx(_signed_volume(V, F))


def test_bad_heightfields():
    with pytest.raises(ParameterError):
        heightfield_mesh(np.zeros(5))
    with pytest.raises(ParameterError):
        heightfield_mesh(np.full((3, 3), np.nan))
    with pytest.raises(ParameterError):
        heightfield_mesh(np.zeros((3, 3)), base=0.0)
    with pytest.raises(ParameterError):
        heightfield_mesh(np.zeros((3, 3)), pixel_size=-1)


def _png_ihdr(path):
    """Width, height, bit depth and colour type, read from the raw PNG bytes."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and zlib.crc32(data[12:16 + length]) == struct.unpack(
        ">I", data[16 + length:20 + length])[0]
    w, h, depth, colour = struct.unpack(">IIBB", data[16:26])
    return w, h, depth, colour


def test_png16_round_trip_with_scale(tmp_path):
    yy, xx = np.mgrid[:50, :70]
    h = 3.0 + 2.0 * np.sin(xx / 9.0) * np.cos(yy / 7.0)
    out = tmp_path / "relief.png"
    info = write_png16(out, h, pixel_size=0.2, units="mm")
    assert _png_ihdr(out) == (70, 50, 16, 0)  # 16-bit grayscale
    back, meta = read_png16(out)
    assert meta["bit_depth"] == 16 and meta["units"] == "mm"
    assert meta["pixel_size"] == 0.2 and meta["z_scale"] == info["z_scale"]
    assert info["z_scale"] == pytest.approx(4.0 / 65535, rel=1e-3)
    assert np.abs(back - h).max() <= 0.5 * info["z_scale"] * (1 + 1e-9)
    assert meta["gray"].min() == 0 and meta["gray"].max() == 65535
    from PIL import Image

    with Image.open(out) as im:
        assert im.info["dpi"][0] == pytest.approx(25.4 / 0.2, rel=1e-3)
    # Atomic write: no temporary file left behind.
    assert [p.name for p in out.parent.iterdir()] == ["relief.png"]


def test_png_without_metadata_and_errors(tmp_path):
    from PIL import Image

    p = tmp_path / "plain.png"
    Image.fromarray(np.array([[0, 128], [255, 64]], np.uint8)).save(p)
    h, meta = read_png16(p)
    assert meta["z_scale"] is None and meta["bit_depth"] == 8
    assert h.max() == 1.0 and h.min() == 0.0
    with pytest.raises(MeshFileError):
        read_png16(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_text("not a png")
    with pytest.raises(MeshFileError):
        read_png16(bad)
    with pytest.raises(ParameterError):
        write_png16(tmp_path / "x.png", np.zeros((3, 3)), pixel_size=0)


def test_png16_into_a_missing_folder_is_a_clear_error(tmp_path):
    from spectral_relief import MeshFileError

    with pytest.raises(MeshFileError, match="does not exist"):
        write_png16(tmp_path / "nope" / "r.png", np.zeros((4, 4)), pixel_size=1.0)
