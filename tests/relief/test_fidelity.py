"""The fidelity figures: SSIM against its closed form, a relief against itself,
and agreement with the project's independent check, reliefcheck."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, grid, shared_mesh

from spectral_relief.relief.fidelity import solid_fidelity, ssim


def test_ssim_of_constant_images_is_its_closed_form():
    # No variance: SSIM is the luminance term (2 a b + C1) / (a^2 + b^2 + C1).
    mask = np.ones((32, 32), bool)
    a, b = 0.3, 0.7
    expected = (2 * a * b + 0.01 ** 2) / (a * a + b * b + 0.01 ** 2)
    assert ssim(np.full((32, 32), a), np.full((32, 32), b), mask) == pytest.approx(expected)
    noise = np.random.default_rng(1).random((32, 32))
    assert ssim(noise, noise, mask) == pytest.approx(1.0)
    assert ssim(noise, 1.0 - noise, mask) < 0.0  # anti-correlated structure


def bump_on_plate(height: float, n: int = 61):
    """A bump standing on a square plate at z = 0, meeting it at z = 0 (one sheet)."""
    V, F = grid(n, n, size=2.0)
    V[:, :2] -= 1.0
    r2 = (V[:, :2] ** 2).sum(axis=1)
    V[:, 2] = height * np.maximum(np.exp(-r2 / 0.18) - np.exp(-0.64 / 0.18), 0.0)
    return V, F


def test_a_scaled_copy_looks_the_same_and_a_flattened_one_does_not():
    V, F = bump_on_plate(0.6)
    keep = (V[F, 2] > 0).any(axis=1)  # the input: the bump alone, to its outline
    used, Fin = np.unique(F[keep], return_inverse=True)
    Vin, Fin = V[used], Fin.reshape(-1, 3)
    same = solid_fidelity(Vin, Fin, 30.0 * V, F)  # the relief: the bump, scaled, on its plate
    flat = solid_fidelity(Vin, Fin, 30.0 * V * [1, 1, 0.2], F)
    # Only the outline differs: the relief's figure is what stands more than
    # 1e-3 of its depth off the plate, a ring about 2 pixels wide less.
    assert same["appearance"] > 0.9
    copy = solid_fidelity(Vin, Fin, 30.0 * Vin, Fin, plate=-1.0)  # no plate at all
    assert copy["appearance"] > 0.995
    assert same["roughness_gain"] == pytest.approx(1.0, abs=0.05)
    assert same["steps_gain"] <= 1.0  # the input has no steps, nor has its copy
    assert same["outline_iou"] > 0.97  # the ring below the tolerance
    assert flat["appearance"] < same["appearance"] - 0.05
    assert same["needles"] == 0


def test_nothing_above_the_plate_is_reported_not_guessed():
    V, F = grid(10, 10)
    fig = solid_fidelity(V + [0, 0, 1.0], F, V, F)
    assert np.isnan(fig["appearance"]) and fig["outline_iou"] == 0.0


@pytest.mark.meshes
@pytest.mark.parametrize("name", ["homer.obj", "cow.obj"])
def test_the_definitions_agree_with_reliefcheck(tmp_path, name):
    """On reliefcheck's own figure box and unregistered, its figures, from the file.

    The one departure, registration, is measured in docs/quality.md.
    """
    mesh = shared_mesh(name)
    check = REPO.parent / "shared" / "tools"
    if not (check / "reliefcheck.py").is_file():
        pytest.skip(f"{check} has no reliefcheck.py")
    out = tmp_path / "relief.stl"
    cmd = [sys.executable, "-m", "spectral_relief.cli.main", "relief", str(mesh), "-o", str(out),
           "--width", "120", "--depth", "8", "--base", "2", "--view", "front", "--json"]
    reported = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True,
                                         cwd=REPO).stdout)["fidelity"]
    theirs = json.loads(subprocess.run(
        [sys.executable, str(check / "reliefcheck.py"), str(mesh), str(out), "--view", "front",
         "--json"], check=True, capture_output=True, text=True).stdout)["high"]
    sys.path.insert(0, str(check))
    try:
        import reliefcheck as rc
    finally:
        sys.path.remove(str(check))
    V, F = rc.load(mesh)
    P = rc.to_view_frame(V, rc.eye_direction("front"))
    S, SF = rc.load(out)
    h, _, m = rc.cast(S, SF, (*S.min(0)[:2], *S.max(0)[:2]))
    plate = rc.background(h, m)
    ours = solid_fidelity(P, F, S, SF, plate=plate[0], box=rc.figure_box(S, SF, plate),
                          register=False)
    assert ours["appearance"] == pytest.approx(theirs["appearance_ssim"], abs=0.005)
    assert ours["roughness_gain"] == pytest.approx(theirs["roughness_gain"], rel=0.03)
    assert ours["steps_gain"] == pytest.approx(theirs["steps_gain"], rel=0.05, abs=0.01)
    assert ours["needles"] == theirs["needles"]
    assert ours["outline_iou"] == pytest.approx(theirs["outline_iou"], abs=0.01)
    # What the JSON reports: the same grid figures; registered appearance, never lower.
    assert reported["roughness_gain"] == pytest.approx(theirs["roughness_gain"], rel=0.05)
    assert reported["appearance"] >= reported["appearance_unregistered"]
