#!/usr/bin/env python3
"""Render the pictures in docs/images/ that the README and the issue notes show.

Usage: python tools/gallery.py [OUT_DIR]

Needs ../shared/meshes (the bunny and the horse).  Rendering is ray cast on
the CPU (no GPU stack); the relief pictures use 16 ambient-occlusion samples
per pixel.  Every picture is made from the current code, so re-running this
after a change shows what the change did.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
MESHES = ROOT.parent / "shared" / "meshes"


def main() -> int:
    import spectral_relief as sr
    from spectral_relief.basrelief import BasReliefParams, bas_relief
    from spectral_relief.meshops.repairing import repair
    from spectral_relief.geometry.heightfield import heightfield_mesh
    from spectral_relief.relief import ReliefParams, high_relief, relief_frame
    from spectral_relief.render import eigenvector_sheet, render_mesh, render_sheet, save_png
    from spectral_relief.spectral.compute import compute_basis

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images"
    out.mkdir(parents=True, exist_ok=True)
    size = (640, 480)

    # The demo scene, before and after.
    V, F = sr.load(ROOT / "data" / "scene.ply")
    res = high_relief(V, F, params=ReliefParams(k=64, depth=0.5))
    ao = dict(ao_samples=16)
    before = render_mesh(V @ res.rotation.T, F, view="z", light="raking:30", size=size, **ao)
    after = render_mesh(*res.surface, view="z", light="raking:30", size=size, **ao)
    save_png(render_sheet([before, after], ["data/scene.ply", "high relief, depth 0.5"], columns=2),
             out / "scene-relief.png")

    # The bunny's high relief (10 % of its depth) under a raking light.
    bunny, _ = repair(sr.load(MESHES / "stanford-bunny.obj"))
    Vb, Fb = bunny
    zb = (Vb @ relief_frame("front").T)[:, 2]
    rb = high_relief(Vb, Fb, params=ReliefParams(k=64, depth=0.1 * float(np.ptp(zb))))
    inp = render_mesh(Vb @ rb.rotation.T, Fb, view="z", light="raking:20", size=size, **ao)
    rel = render_mesh(*rb.surface, view="z", light="raking:20", size=size, **ao)
    # a view vector points from the object toward the eye (spectral_relief.geometry.camera)
    obl = render_mesh(*rb.surface, view=(0.6, -0.3, 1.0), light="raking:20", size=size, **ao)
    save_png(render_sheet([inp, rel, obl], ["input (bunny)", "high relief, raking 20 deg",
                                            "relief, oblique view"], columns=3),
             out / "bunny-high-relief.png")

    # The bunny's bas relief.
    br = bas_relief(Vb, Fb, params=BasReliefParams(resolution=512, height=5.0, width=100.0))
    Vh, Fh = heightfield_mesh(br.height, pixel_size=br.pixel_size)
    save_png(render_mesh(Vh, Fh, view="z", light="raking:25", size=size, **ao),
             out / "bunny-bas-relief.png")

    # Three shared scans with the defaults of both commands (view auto,
    # 120 mm, 8 mm deep): input, high relief, bas relief.
    panels, labels = [], []
    small = (400, 300)
    for name in ("stanford-bunny.obj", "homer.obj", "cheburashka.obj"):
        Vs, Fs = repair(sr.load(MESHES / name))[0]
        hr = high_relief(Vs, Fs, params=ReliefParams(width=120.0, depth=8.0))
        bs = bas_relief(Vs, Fs, params=BasReliefParams(width=120.0, height=8.0))
        Vq, Fq = heightfield_mesh(bs.height, pixel_size=bs.pixel_size)
        panels += [render_mesh(Vs @ hr.rotation.T, Fs, view="z", light="raking:25", size=small, **ao),
                   render_mesh(*hr.surface, view="z", light="raking:25", size=small, **ao),
                   render_mesh(Vq, Fq, view="z", light="raking:25", size=small, **ao)]
        stem = name.split(".")[0]
        labels += [f"{stem} (view {hr.metrics['view']})", "high relief", "bas relief"]
    save_png(render_sheet(panels, labels, columns=3), out / "scans-relief.png")

    # The horse's eigenvectors (the seed's Figure 6).
    Vh, Fh = sr.load(MESHES / "horse.ply")
    basis = compute_basis(Vh, Fh, 12)
    save_png(eigenvector_sheet(Vh, Fh, basis.eigenvectors, [1, 2, 3, 4, 5, 6, 8, 11],
                               eigenvalues=basis.eigenvalues, view="right", up=(0, 0, 1),
                               size=(280, 240), columns=4,
                               title="horse: cotangent Laplacian eigenvectors"),
             out / "horse-eigenvectors.png")
    for p in sorted(out.glob("*.png")):
        print(f"wrote {p} ({p.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
