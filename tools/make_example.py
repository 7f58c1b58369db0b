#!/usr/bin/env python3
"""Make the bundled example scene ``data/scene.ply``.

A small table-top scene seen from above (+z looks down on it): a gently
rolling ground sheet with a sphere, a torus and a rounded box standing on
it at different heights, each a separate connected component.  About 10k
vertices, so the demo and the end-to-end tests run in seconds.  The scene is
generated here with numpy only, so the project owns every byte of it.

Usage: python tools/make_example.py [OUT.ply]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def ground(nx=90, ny=60, sx=9.0, sy=6.0):
    xs, ys = np.meshgrid(np.linspace(-sx / 2, sx / 2, nx), np.linspace(-sy / 2, sy / 2, ny), indexing="ij")
    zs = 0.15 * np.sin(1.3 * xs) * np.cos(0.9 * ys) + 0.05 * np.sin(4 * xs + 2 * ys)
    V = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], 1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def uv_sphere(center, r, nu=48, nv=24):
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, np.pi, nv + 1)[1:-1]
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ring = np.stack([np.cos(uu) * np.sin(vv), np.sin(uu) * np.sin(vv), np.cos(vv)], -1).reshape(-1, 3)
    V = np.vstack([ring, [[0, 0, 1]], [[0, 0, -1]]]) * r + center
    top, bot = nu * (nv - 1), nu * (nv - 1) + 1
    idx = np.arange(nu * (nv - 1)).reshape(nu, nv - 1)
    i0, i1 = idx, np.roll(idx, -1, axis=0)
    F = [np.stack([i0[:, :-1].ravel(), i1[:, :-1].ravel(), i1[:, 1:].ravel()], 1),
         np.stack([i0[:, :-1].ravel(), i1[:, 1:].ravel(), i0[:, 1:].ravel()], 1),
         np.stack([np.full(nu, top), i1[:, 0], i0[:, 0]], 1),
         np.stack([np.full(nu, bot), i0[:, -1], i1[:, -1]], 1)]
    return V, np.concatenate(F)


def torus(center, R, r, nu=64, nv=24, tilt=0.5):
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    P = np.stack([(R + r * np.cos(vv)) * np.cos(uu), (R + r * np.cos(vv)) * np.sin(uu), r * np.sin(vv)], -1)
    c, s = np.cos(tilt), np.sin(tilt)
    P = P @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T
    V = P.reshape(-1, 3) + center
    idx = np.arange(nu * nv).reshape(nu, nv)
    i00, i10 = idx, np.roll(idx, -1, 0)
    i01, i11 = np.roll(idx, -1, 1), np.roll(np.roll(idx, -1, 0), -1, 1)
    F = np.concatenate([np.stack([i00.ravel(), i10.ravel(), i11.ravel()], 1),
                        np.stack([i00.ravel(), i11.ravel(), i01.ravel()], 1)])
    return V, F


def rounded_box(center, half, n=14, power=6.0):
    """A superellipsoid-like box: a cube's surface grid pushed onto |x|^p+|y|^p+|z|^p=1."""
    t = np.linspace(-1, 1, n)
    faces, verts, off = [], [], 0
    for axis in range(3):
        for sign in (-1, 1):
            a, b = np.meshgrid(t, t, indexing="ij")
            P = np.zeros((n, n, 3))
            o = [i for i in range(3) if i != axis]
            P[..., axis] = sign
            P[..., o[0]], P[..., o[1]] = (a, b) if sign > 0 else (b, a)
            if axis == 1:
                P[..., o[0]], P[..., o[1]] = P[..., o[1]].copy(), P[..., o[0]].copy()
            verts.append(P.reshape(-1, 3))
            idx = np.arange(n * n).reshape(n, n) + off
            q = [idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
            faces += [np.stack([q[0], q[1], q[2]], 1), np.stack([q[0], q[2], q[3]], 1)]
            off += n * n
    V = np.vstack(verts)
    F = np.concatenate(faces)
    # Weld the cube's seams (exact duplicates), then round the box.
    uniq, inv = np.unique(np.round(V, 12), axis=0, return_inverse=True)
    F = inv.reshape(-1)[F]
    V = uniq
    norm = (np.abs(V) ** power).sum(1) ** (1 / power)
    V = V / norm[:, None] * np.asarray(half) + center
    # Orient outward: flip faces whose normal points toward the center.
    n_ = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = (n_ * (V[F].mean(1) - center)).sum(1) < 0
    F[flip] = F[flip][:, ::-1]
    keep = np.linalg.norm(n_, axis=1) > 1e-12
    return V, F[keep]


def scene():
    parts = [ground(),
             uv_sphere(np.array([-2.4, 0.6, 1.1]), 1.0),
             torus(np.array([0.6, -0.9, 0.75]), 1.1, 0.35),
             rounded_box(np.array([2.7, 1.2, 0.9]), (0.8, 0.9, 0.8))]
    Vs, Fs, off = [], [], 0
    for V, F in parts:
        Vs.append(V)
        Fs.append(F + off)
        off += V.shape[0]
    return np.vstack(Vs), np.concatenate(Fs)


def main() -> int:
    from spectral_relief import Mesh, save

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "data" / "scene.ply"
    V, F = scene()
    save(Mesh(V, F), out, binary=True)
    print(f"wrote {out}: {V.shape[0]} vertices, {F.shape[0]} faces")
    return 0


if __name__ == "__main__":
    sys.exit(main())
