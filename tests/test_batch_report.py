"""The batch report opened in headless Chromium: every row and image renders,
and the inline JS sorts.  Skips (with the reason) when Chromium is absent."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from conftest import grid, icosphere
from spectral_relief import Mesh, save
from spectral_relief.batch import load_job
from spectral_relief.batch.inputs import discover, output_names
from spectral_relief.batch.report import write_report
from spectral_relief.batch.runner import _task
from spectral_relief.batch.worker import process_input

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _dump_dom(url: str) -> str:
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "--dump-dom", url],
                             capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


@pytest.fixture
def report(tmp_path):
    """A report of 6 inputs (one failed), built from real worker records; two
    inputs have a PNG thumbnail, the others the placeholder."""
    from PIL import Image

    src = tmp_path / "in"
    src.mkdir()
    for i in range(5):
        V, F = icosphere(i % 3) if i % 2 == 0 else grid(4 + i, 5)
        save(Mesh(V + np.array([0.0, 0.0, i]), F), src / f"m{i}.obj")
    (src / "broken.obj").write_text("v 0 0\n")
    job_path = tmp_path / "job.toml"
    job_path.write_text('[input]\npaths = ["in/"]\n[output]\nfolder = "out"\n'
                        '[[step]]\nrun = "clean"\n[[step]]\nrun = "info"\n')
    job = load_job(job_path)
    inputs = discover(job)
    records = {i.key: process_input(_task(job, i, output_names(job, i))) for i in inputs}
    for k in ("in/m1.obj", "in/m3.obj"):
        thumb = f"thumbs/{Path(k).name}.png"
        (job.output_folder / "thumbs").mkdir(exist_ok=True)
        Image.new("RGB", (160, 120), (40, 90, 160)).save(job.output_folder / thumb)
        records[k]["thumbnail"] = thumb
    path = write_report(job.output_folder / "report.html", job, inputs, records)
    return path, records


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian packages "
                    "chromium chromium-driver; tools/setup installs them in test mode)")
def test_report_renders_all_rows_and_images(report):
    path, records = report
    dom = _dump_dom(path.as_uri())
    body = re.search(r"<body([^>]*)>", dom).group(1)
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body))
    n = len(records)
    assert attrs["rows"] == str(n)
    assert attrs["images"] == str(n)
    assert attrs["images-loaded"] == str(n)  # thumbnails and placeholders all decoded
    assert dom.count('src="thumbs/') == 2
    assert 'class="failed"' in dom and "broken.obj" in dom


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian packages "
                    "chromium chromium-driver; tools/setup installs them in test mode)")
def test_report_sorts_by_a_metric(report):
    path, records = report
    dom = _dump_dom(path.as_uri() + "#sort=-info.faces")
    keys = re.findall(r'<tr class="[a-z]+" data-key="([^"]+)"', dom)
    faces = {k: r["steps"][1]["metrics"]["faces"] for k, r in records.items() if r["status"] == "ok"}
    expected = sorted(faces, key=lambda k: -faces[k])
    # descending by faces, and the failed input (no value) last
    assert [k for k in keys if k in faces] == expected
    assert keys[-1] == "in/broken.obj"
    assert len(keys) == len(records)
