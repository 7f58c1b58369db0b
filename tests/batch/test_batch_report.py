"""The batch report opened in headless Chromium: every row and image renders,
a default job's report has a rendered thumbnail on every row (a before/after
pair for relief steps), metric names stay inside the page, and the inline JS
sorts.  Skips (with the reason) when Chromium is absent."""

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
from spectral_relief.batch.thumbs import process_with_before
from spectral_relief.batch.worker import process_input

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _dump_dom(url: str, size=(1280, 900)) -> str:
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                              f"--window-size={size[0]},{size[1]}", "--dump-dom", url],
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
                        '[[step]]\nrun = "clean"\n[[step]]\nrun = "info"\n'
                        '[report]\nthumbnails = false\n')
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
    assert 'class="failed row"' in dom and "broken.obj" in dom


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian packages "
                    "chromium chromium-driver; tools/setup installs them in test mode)")
def test_report_sorts_by_a_metric(report):
    path, records = report
    dom = _dump_dom(path.as_uri() + "#sort=-info.faces")
    keys = re.findall(r'<tr class="[a-z]+ row" data-key="([^"]+)"', dom)
    faces = {k: r["steps"][1]["metrics"]["faces"] for k, r in records.items() if r["status"] == "ok"}
    expected = sorted(faces, key=lambda k: -faces[k])
    # descending by faces, and the failed input (no value) last
    assert [k for k in keys if k in faces] == expected
    assert keys[-1] == "in/broken.obj"
    assert len(keys) == len(records)


def _screenshot(url: str, png: Path, size=(1280, 900)) -> None:
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                              f"--window-size={size[0]},{size[1]}", "--hide-scrollbars",
                              f"--screenshot={png}", url], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and png.is_file(), res.stderr[-2000:]


@pytest.fixture
def default_report(tmp_path):
    """A job with no [report] table (thumbnails by default) and a relief step: 3
    meshes and one broken input, processed by the batch's own worker function."""
    src = tmp_path / "in"
    src.mkdir()
    for i in range(3):
        V, F = grid(12 + 2 * i, 10)
        x, y = V[:, 0], V[:, 1]
        V[:, 2] = 0.3 * np.exp(-((x - 0.5) ** 2 + (y - 0.4) ** 2) / 0.05) * (1 + i)
        save(Mesh(V, F), src / f"relief{i}.obj")
    (src / "broken.obj").write_text("v 0 0\n")
    job_path = tmp_path / "job.toml"
    job_path.write_text('[input]\npaths = ["in/"]\n[output]\nfolder = "out"\n'
                        '[[step]]\nrun = "clean"\n'
                        '[[step]]\nrun = "relief"\nk = 8\ndepth = 0.05\n')
    job = load_job(job_path)
    assert job.thumbnails
    inputs = discover(job)
    records = {i.key: process_with_before(_task(job, i, output_names(job, i))) for i in inputs}
    return write_report(job.output_folder / "report.html", job, inputs, records), records


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian packages "
                    "chromium chromium-driver; tools/setup installs them in test mode)")
def test_default_report_shows_a_thumbnail_on_every_row(default_report, tmp_path):
    from PIL import Image

    path, records = default_report
    ok = [k for k, r in records.items() if r["status"] == "ok"]
    assert len(ok) == 3 and all(records[k].get("thumbnail") for k in ok)
    assert all(records[k].get("thumbnail_before") for k in ok)
    dom = _dump_dom(path.as_uri())
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', re.search(r"<body([^>]*)>", dom).group(1)))
    assert attrs["rows"] == str(len(records))
    # a before/after pair of rendered thumbnails per relief row, all decoded
    assert attrs["thumbnails"] == str(2 * len(ok))
    assert attrs["images-loaded"] == attrs["images"]
    # the lead columns: time, output size, depth and quality figures
    head = re.search(r"<thead>(.*?)</thead>", dom, re.S).group(1)
    for title in ("seconds", "output size", "depth", "normal dev., deg", "residual"):
        assert f">{title}</th>" in head
    assert dom.count('class="details"') == len(ok)
    shot = tmp_path / "report.png"
    _screenshot(path.as_uri(), shot)
    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB"))
    # nothing runs past the right edge: the page does not scroll sideways, so the
    # screenshot's last columns are background
    assert (img[:, -6:] > 245).all()
    assert attrs["overflow"] == "false"
    assert "all metrics" in dom
