"""The limit on the envelope's steep flanks (relief.steep)."""

import numpy as np
import pytest

from spectral_relief.basrelief.gradients import compressed_gradients
from spectral_relief.basrelief.poisson import divergence_rhs, poisson_solve
from spectral_relief.relief.envelope import compress_envelope
from spectral_relief.relief.steep import GAMMA, KAPPA, SHARE_FLOOR, limit_steep_slopes, steep_share


def reference_share(H, mask, extent, stride):
    """The definition, one pair at a time."""
    v = H[mask]
    thr = stride * KAPPA * (np.percentile(v, 99) - np.percentile(v, 1)) / extent
    jumps = pairs = 0
    rows, cols = H.shape
    for i in range(rows):
        for j in range(cols):
            for di, dj in ((0, stride), (stride, 0)):
                if i + di >= rows or j + dj >= cols:
                    continue
                path = [(i + di * k // stride, j + dj * k // stride) for k in range(stride + 1)]
                if all(mask[p] for p in path):
                    pairs += 1
                    jumps += abs(H[i + di, j + dj] - H[i, j]) > thr
    return jumps / pairs


@pytest.mark.parametrize("stride", [1, 2])
def test_steep_share_follows_its_definition(stride):
    rng = np.random.default_rng(1)
    y, x = np.mgrid[0:60, 0:90]
    H = 0.02 * x + 0.3 * np.sin(y / 3.0) + np.where(x > 45, 1.5, 0.0) + 0.05 * rng.random(x.shape)
    mask = np.hypot(x - 45, y - 30) < 29
    mask[30, 45:47] = False     # a hole: pairs across it do not count
    extent = float(np.ptp(np.flatnonzero(mask.any(axis=0))) + 1)
    got = steep_share(H, mask, extent, stride=stride)
    assert got == pytest.approx(reference_share(H, mask, extent, stride), abs=1e-15)
    assert 0 < got < 0.2


def mesa(top=1.0, n=160):
    """A front map: ground at 0, and 100 pixels above it a mesa whose sides
    (slope 3, steep but below the silhouette threshold) carry nearly all of
    its height, under a low dome."""
    y, x = np.mgrid[0:n, 0:n] - n / 2 + 0.5
    r = np.hypot(x, y)
    side = np.clip(3 * (45 - r), 0, 24)
    dome = np.where(r < 37, top * (1 - (r / 37) ** 2), 0.0)
    h = np.where(r < 60, 100 + side + dome, 0.0)
    return h, r < 75


def compressed(h, mask):
    gx, gy, *_ = compressed_gradients(h, mask, pixel_size=1.0, alpha=2.0, silhouette=5.0)
    H0, _ = poisson_solve(mask, divergence_rhs(gx, gy), method="multigrid", tol=1e-10)
    return gx, gy, H0


def test_excess_steep_flanks_are_capped_to_the_bound():
    h, mask = mesa()
    gx, gy, H0 = compressed(h, mask)
    extent = float(np.ptp(np.flatnonzero(mask.any(axis=0))) + 1)
    s_in = steep_share(h, mask, extent)
    # The ground-to-mesa jump is cut: the compressed mesa is steep, relative to
    # its own depth, where the input, relative to its, is not.
    assert steep_share(H0, mask, extent) > 1.2 * GAMMA * s_in
    lx, ly, H, info = limit_steep_slopes(h, mask, gx, gy, H0)
    cap = info["slope_cap"]
    assert cap is not None and info["steep_input"] == s_in
    assert info["steep_relief"] == steep_share(H, mask, extent) <= GAMMA * s_in
    # Slopes shrink to the cap at most, keeping their signs; where every slope
    # around both pixels of an edge is below half the cap, nothing changes.
    assert np.all(np.abs(lx) <= np.abs(gx)) and np.all(np.abs(ly) <= np.abs(gy))
    assert np.all(np.sign(lx) == np.sign(gx)) and np.all(np.sign(ly) == np.sign(gy))
    assert max(np.abs(lx).max(), np.abs(ly).max()) <= cap * (1 + 1e-12)
    assert np.abs(lx).max() < np.abs(gx).max()
    steep = np.zeros(mask.shape, bool)
    for g, a, b in ((gx, np.s_[:, 1:], np.s_[:, :-1]), (gy, np.s_[1:, :], np.s_[:-1, :])):
        steep[a] |= np.abs(g) >= 0.5 * cap
        steep[b] |= np.abs(g) >= 0.5 * cap
    calm_x = ~steep[:, 1:] & ~steep[:, :-1]
    calm_y = ~steep[1:, :] & ~steep[:-1, :]
    assert calm_x.sum() > 0.5 * calm_x.size
    np.testing.assert_array_equal(lx[calm_x], gx[calm_x])
    np.testing.assert_array_equal(ly[calm_y], gy[calm_y])
    # H is the limited field's reintegration
    H2, _ = poisson_solve(mask, divergence_rhs(lx, ly), method="multigrid", tol=1e-10)
    np.testing.assert_allclose(H, H2, atol=1e-6 * np.ptp(H))


def test_a_relief_as_steep_as_its_input_is_left_alone():
    h, mask = mesa()
    gx, gy, H0 = compressed(h, mask)
    # the input itself, scaled, as the "compressed" map: the same shares
    out = limit_steep_slopes(h, mask, gx, gy, 0.1 * h)
    assert out[0] is gx and out[1] is gy and out[3]["slope_cap"] is None
    assert out[3]["steep_relief"] == pytest.approx(out[3]["steep_input"])


def test_flanks_that_carry_all_the_depth_are_not_flattened_for_nothing():
    """A mesa with a flat top: capping its sides lowers its height with them,
    the share cannot drop, and the slopes are left as they are."""
    h, mask = mesa(top=0.0)
    gx, gy, H0 = compressed(h, mask)
    extent = float(np.ptp(np.flatnonzero(mask.any(axis=0))) + 1)
    assert steep_share(H0, mask, extent) > GAMMA * steep_share(h, mask, extent)
    lx, ly, H, info = limit_steep_slopes(h, mask, gx, gy, H0)
    assert info["slope_cap"] is None and lx is gx and H is H0


def test_compress_envelope_reports_the_limit():
    h, mask = mesa()
    Hc, info = compress_envelope(h, mask, 1.0, alpha=2.0, silhouette=5.0, gap=0.0, target=8.0)
    assert info["slope_cap"] is not None
    assert info["steep_relief"] <= GAMMA * info["steep_input"]
    assert Hc[mask].max() == pytest.approx(8.0)


def test_an_input_without_steep_steps_is_bounded_by_the_floor():
    """The input is a plane (no steep step at all); the "compressed" map has a
    cliff: the bound is GAMMA * SHARE_FLOOR (a fuzzed STL divided by zero)."""
    n = 64
    mask = np.zeros((n, n), bool)
    mask[4:-4, 4:-4] = True
    y, x = np.mgrid[0:n, 0:n]
    h = np.where(mask, 0.1 * x, 0.0)
    H0 = np.where(mask, 0.02 * x + np.where(x > 30, 5.0, 0.0), 0.0)
    gx, gy = np.diff(H0, axis=1), np.diff(H0, axis=0)
    gx[~(mask[:, 1:] & mask[:, :-1])] = 0.0
    gy[~(mask[1:, :] & mask[:-1, :])] = 0.0
    extent = float(n - 8)
    assert steep_share(h, mask, extent) == 0.0 < steep_share(H0, mask, extent)
    lx, ly, H, info = limit_steep_slopes(h, mask, gx, gy, H0)
    assert info["steep_input"] == 0.0
    # The cliff carries most of the depth: a cap lowers the depth with it and
    # cannot reach the floor, so the map is left as it is.
    assert info["slope_cap"] is None and lx is gx and H is H0
    assert info["steep_relief"] > GAMMA * SHARE_FLOOR
