"""Tests of spectral_relief.batch: job files, inputs, the worker, the manifest,
and whole batches on a real Dask LocalCluster (shared within this module)."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import grid, icosphere, shared_mesh_paths
from spectral_relief import Mesh, ParameterError, save
from spectral_relief.batch import load_job, parse_job, parse_size, read_manifest, run_batch
from spectral_relief.batch.inputs import discover, output_names
from spectral_relief.batch.manifest import ManifestWriter, record_is_complete
from spectral_relief.batch.worker import is_partial, process_input

REPO = Path(__file__).resolve().parents[2]

JOB = """\
[input]
paths = ["in/"]
recursive = true

[output]
folder = "{out}"
{output_opts}

[[step]]
run = "clean"
{clean_opts}

[[step]]
run = "info"
{cluster}
"""


def _write_job(folder: Path, out: str = "out", clean_opts: str = "", cluster: str = "",
               name: str = "job.toml", output_opts: str = 'format = "ply"') -> Path:
    # PLY outputs: MeshLab's OBJ writer puts the (random) temporary file name in
    # a comment, so OBJ bytes differ between two runs
    p = folder / name
    p.write_text(JOB.format(out=out, clean_opts=clean_opts, cluster=cluster,
                            output_opts=output_opts))
    return p


def _records_without_timings(manifest: Path) -> list[dict]:
    out = []
    for line in manifest.read_text().splitlines():
        r = json.loads(line)
        r.pop("timings", None)
        r.pop("worker", None)
        out.append(r)
    return out


# ---------------------------------------------------------------------------
# Job files


def test_parse_job_builds_cli_arguments(tmp_path):
    job = parse_job(textwrap.dedent("""\
        [input]
        paths = "meshes/"
        [output]
        folder = "out"
        format = "PLY"
        [[step]]
        run = "clean"
        decimate = 500
        method = "clustering"
        ascii = true
        close-holes = 8
        [[step]]
        run = "info"
        [cluster]
        workers = 3
        memory = "1.5GiB"
        tasks_per_worker = 10
        """), path=tmp_path / "j.toml")
    clean, info = job.steps
    assert clean.args == ("--decimate", "500", "--method", "clustering", "--ascii",
                          "--close-holes", "8")
    assert clean.writes_output and clean.output_is_mesh and clean.line == 6
    assert info.args == () and not info.writes_output
    assert job.format == "ply" and job.workers == 3 and job.memory == int(1.5 * 2**30)
    assert job.output_folder == (tmp_path / "out").resolve()
    # what decides the outputs is in the signature; the cluster is not
    other = parse_job(job.lines["_text"].replace("workers = 3", "workers = 1"), path=tmp_path / "j.toml")
    assert other.signature() == job.signature()
    changed = parse_job(job.lines["_text"].replace("500", "600"), path=tmp_path / "j.toml")
    assert changed.signature() != job.signature()


@pytest.mark.parametrize("edit, line, words", [
    (("decimate = 500", "decimat = 500"), 8, ["unknown option 'decimat'", "did you mean 'decimate'"]),
    (("method = \"clustering\"", "method = \"best\""), 9, ["'best' is not one of"]),
    (("decimate = 500", "decimate = -3"), 8, ["decimate = -3"]),
    (("ascii = true", "ascii = 1"), 10, ["is a flag"]),
    (("run = \"info\"", "run = \"inf0\""), 12, ["no command 'inf0'", "did you mean 'info'"]),
    (("run = \"info\"", "run = \"batch\""), 12, ["no command 'batch'"]),
    (("ascii = true", "output = \"x.ply\""), 10, ["set by the batch"]),
    (("recursive = true", "recursive = true\nrecursiv = 1"), 4, ["unknown key 'recursiv'"]),
    (("[cluster]", "[clustre]"), 13, ["unknown table 'clustre'", "did you mean 'cluster'"]),
    (("workers = 2", "workers = 0"), 14, ["'workers' must be >= 1"]),
    (("memory = \"2GiB\"", "memory = \"lots\""), 15, ["not a size"]),
    (("folder = \"out\"", "folder = \"out\"\npattern = \"{step}.{ext}\""), 6,
     ["needs {stem} or {name}"]),
    (("folder = \"out\"", "folder = \"out\"\npattern = \"{stem}.{colour}\""), 6,
     ["unknown placeholder {colour}"]),
    (("decimate = 500", "decimate = 500 500"), 8, ["invalid TOML"]),
])
def test_job_errors_name_the_line(tmp_path, edit, line, words):
    text = textwrap.dedent("""\
        [input]
        paths = ["in/"]
        recursive = true
        [output]
        folder = "out"
        [[step]]
        run = "clean"
        decimate = 500
        method = "clustering"
        ascii = true
        [[step]]
        run = "info"
        [cluster]
        workers = 2
        memory = "2GiB"
        """)
    assert text.count(edit[0]) == 1
    text = text.replace(*edit)
    with pytest.raises(ParameterError) as info:
        parse_job(text, path=tmp_path / "job.toml")
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'job.toml'}:{line}:"), msg
    for w in words:
        assert w in msg, msg


def test_missing_run_points_at_its_step_header(tmp_path):
    text = '[input]\npaths = ["a"]\n[output]\nfolder = "o"\n[[step]]\nrun = "info"\n\n[[step]]\nratio = 0.5\n'
    with pytest.raises(ParameterError, match=r"job.toml:8: \[\[step\]\] 2: missing 'run'"):
        parse_job(text, path=tmp_path / "job.toml")


def test_parse_size():
    assert parse_size("4GiB") == 4 * 2**30
    assert parse_size("500MB") == 500 * 10**6
    assert parse_size("2.5 kib") == 2560
    assert parse_size(1024) == 1024
    for bad in ("4 parsecs", "", -1, True, "0GB"):
        with pytest.raises(ParameterError):
            parse_size(bad)


def test_list_and_multiple_options(monkeypatch, tmp_path):
    """Lists: repeated for multiple=True options, one comma-joined word otherwise,
    nargs>1 as consecutive values; --x/--no-x flags both ways."""
    import click

    from spectral_relief.cli import registry

    @click.command("fake")
    @click.argument("mesh")
    @click.option("-o", "--output")
    @click.option("--view", multiple=True)
    @click.option("--ks")
    @click.option("--size", nargs=2, type=int)
    @click.option("--shade/--no-shade", default=True)
    @click.option("--json", "as_json", is_flag=True)
    def fake(**kw):
        pass

    real_load = registry.load_command
    monkeypatch.setitem(registry.STEP_COMMANDS, "fake", "tests.fake")
    monkeypatch.setattr(registry, "load_command",
                        lambda module: fake if module == "tests.fake" else real_load(module))
    job = parse_job('[input]\npaths = ["a"]\n[output]\nfolder = "o"\n[[step]]\nrun = "fake"\n'
                    'view = ["front", "top"]\nks = [8, 16]\nsize = [64, 48]\nshade = false\n'
                    'no-shade = false\n', path=tmp_path / "j.toml")
    assert job.steps[0].args == ("--view", "front", "--view", "top", "--ks", "8,16",
                                 "--size", "64", "48", "--no-shade", "--shade")
    with pytest.raises(ParameterError, match=r"j.toml:7: .*'size' takes 2 values"):
        parse_job('[input]\npaths = ["a"]\n[output]\nfolder = "o"\n[[step]]\nrun = "fake"\n'
                  'size = [64]\n', path=tmp_path / "j.toml")


# ---------------------------------------------------------------------------
# Inputs and naming


def _tree(root: Path) -> None:
    (root / "in" / "sub").mkdir(parents=True)
    V, F = icosphere(1)
    save(Mesh(V, F), root / "in" / "a.obj")
    save(Mesh(V, F), root / "in" / "sub" / "b.ply")
    (root / "in" / "notes.txt").write_text("not a mesh")


def test_discover_folders_globs_and_names(tmp_path):
    _tree(tmp_path)
    job = load_job(_write_job(tmp_path, out="in/out", output_opts=""))
    inputs = discover(job)
    assert [i.key for i in inputs] == ["in/a.obj", "in/sub/b.ply"]
    assert [output_names(job, i) for i in inputs] == [["a.clean.obj", None],
                                                       ["sub/b.clean.ply", None]]
    # outputs under an input folder are never read back as inputs
    (tmp_path / "in" / "out").mkdir()
    save(Mesh(*icosphere(0)), tmp_path / "in" / "out" / "a.clean.obj")
    assert len(discover(job)) == 2
    flat = dataclasses.replace(load_job(_write_job(tmp_path, name="flat.toml", output_opts="")),
                               recursive=False)
    assert [i.key for i in discover(flat)] == ["in/a.obj"]


def test_discover_errors(tmp_path):
    _tree(tmp_path)
    (tmp_path / "job.toml").write_text(
        '[input]\npaths = ["in/", "missing/"]\n[output]\nfolder = "out"\n[[step]]\nrun = "info"\n')
    with pytest.raises(ParameterError, match=r"job.toml:2: \[input\]: 'missing/' does not exist"):
        discover(load_job(tmp_path / "job.toml"))
    (tmp_path / "job.toml").write_text(
        '[input]\npaths = ["in/*.stl"]\n[output]\nfolder = "out"\n[[step]]\nrun = "info"\n')
    with pytest.raises(ParameterError, match="matches no file"):
        discover(load_job(tmp_path / "job.toml"))
    # a.obj and a.ply in one folder would both write a.clean.ply
    save(Mesh(*icosphere(0)), tmp_path / "in" / "a.ply")
    (tmp_path / "job.toml").write_text(
        '[input]\npaths = ["in/"]\n[output]\nfolder = "out"\nformat = "ply"\n[[step]]\nrun = "clean"\n')
    with pytest.raises(ParameterError, match=r"in/a.obj and in/a.ply would both write a.clean.ply"):
        discover(load_job(tmp_path / "job.toml"))


# ---------------------------------------------------------------------------
# The worker function, called directly (no Dask)


def test_process_input_chain_and_failure(tmp_path):
    _tree(tmp_path)
    (tmp_path / "in" / "empty.obj").write_bytes(b"")
    job = load_job(_write_job(tmp_path, clean_opts="ratio = 0.5\nmethod = \"clustering\"",
                              output_opts=""))
    from spectral_relief.batch.runner import _task

    by_key = {i.key: i for i in discover(job)}
    rec = process_input(_task(job, by_key["in/a.obj"], output_names(job, by_key["in/a.obj"])))
    assert rec["status"] == "ok", rec
    out = job.output_folder / "a.clean.obj"
    assert rec["outputs"][0]["path"] == "a.clean.obj"
    assert rec["outputs"][0]["size"] == out.stat().st_size
    clean, info = rec["steps"]
    # the chain: info ran on clean's output, and reports name the final files
    assert clean["metrics"]["output"] == "a.clean.obj" and clean["metrics"]["input"] == "in/a.obj"
    assert info["metrics"]["file"] == "a.clean.obj"
    assert info["metrics"]["faces"] == clean["metrics"]["faces"] < 80
    bad = process_input(_task(job, by_key["in/empty.obj"], output_names(job, by_key["in/empty.obj"])))
    assert bad["status"] == "failed" and bad["failed_step"] == 1
    assert bad["error"] == "clean: in/empty.obj: the file is empty"
    assert bad["error_type"] == "MeshFileError"
    assert not (job.output_folder / "empty.clean.obj").exists()
    assert not [p for p in job.output_folder.rglob("*") if is_partial(p)]


def test_manifest_reader_and_completeness(tmp_path):
    m = tmp_path / "manifest.jsonl"
    with ManifestWriter(m) as w:
        w.append({"input": "a", "status": "failed"})
        w.append({"input": "b", "status": "ok"})
        w.append({"input": "a", "status": "ok"})
    with open(m, "a") as f:
        f.write('{"input": "c", "sta')  # a record cut by a crash
    recs = read_manifest(m)
    assert sorted(recs) == ["a", "b"] and recs["a"]["status"] == "ok"
    with ManifestWriter(m) as w:  # appending after a cut line starts a new line
        w.append({"input": "d", "status": "ok"})
    assert sorted(read_manifest(m)) == ["a", "b", "d"]

    out = tmp_path / "x.ply"
    out.write_bytes(b"0123456789")
    from spectral_relief.batch.worker import sha256_of

    rec = {"job": "J", "input_stat": {"size": 1}, "status": "ok",
           "outputs": [{"path": "x.ply", "size": 10, "sha256": sha256_of(out)}]}
    kw = dict(signature="J", input_stat={"size": 1}, out_root=tmp_path, expected_outputs=["x.ply"])
    assert record_is_complete(rec, **kw)
    assert not record_is_complete(rec, **{**kw, "signature": "K"})
    assert not record_is_complete(rec, **{**kw, "input_stat": {"size": 2}})
    assert not record_is_complete(rec, **{**kw, "expected_outputs": ["y.ply"]})
    out.write_bytes(b"0123456780")  # same size, other content
    assert not record_is_complete(rec, **kw)
    out.unlink()
    assert not record_is_complete(rec, **kw)


# ---------------------------------------------------------------------------
# Whole batches on a real LocalCluster


N_INPUTS = 20


@pytest.fixture(scope="module")
def batch_dir(tmp_path_factory):
    """20 inputs: copies of ../shared/meshes when present, generated meshes for
    the rest, one corrupt and one empty file."""
    root = tmp_path_factory.mktemp("batch")
    src = root / "in"
    src.mkdir()
    # the small ones only: these tests are about the batch, not about big meshes
    shared = [p for p in shared_mesh_paths() if p.stat().st_size < 250_000][:6]
    for p in shared:
        shutil.copy(p, src / p.name)
    n_gen = N_INPUTS - 2 - len(shared)
    for i in range(n_gen):
        if i % 3 == 2:
            V, F = grid(8 + 4 * i, 8 + 2 * i)
        else:
            V, F = icosphere(3 + i % 2, radius=1.0 + i)
        save(Mesh(V + np.array([i, 0.0, 0.0]), F), src / f"gen{i:02d}.{'ply' if i % 2 else 'obj'}")
    (src / "corrupt.obj").write_text("v 0 0 0\nv 1 0\nf 1 2 3\n")
    (src / "empty.ply").write_bytes(b"")
    return root


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client

    from spectral_relief.batch.cluster import local_cluster

    c = local_cluster(2, memory=2 * 2**30, retries=2)
    client = Client(c)
    yield c, client
    client.close()
    c.close()


def _check_full_run(job, summary, *, expect_ran):
    assert summary.total == N_INPUTS and summary.ok == N_INPUTS - 2 and summary.failed == 2
    assert summary.ran == expect_ran and summary.pending == 0
    recs = read_manifest(job.output_folder / "manifest.jsonl")
    assert len(recs) == N_INPUTS
    assert len((job.output_folder / "manifest.jsonl").read_text().splitlines()) == N_INPUTS
    failed = {k: r for k, r in recs.items() if r["status"] == "failed"}
    assert sorted(failed) == ["in/corrupt.obj", "in/empty.ply"]
    assert "the file is empty" in failed["in/empty.ply"]["error"]
    assert "corrupt.obj" in failed["in/corrupt.obj"]["error"]
    for r in recs.values():
        if r["status"] == "ok":
            assert r["steps"][1]["metrics"]["faces"] > 0
            assert (job.output_folder / r["outputs"][0]["path"]).is_file()
    assert not [p for p in job.output_folder.rglob("*") if is_partial(p)]
    return recs


def test_batch_20_meshes_with_failures(batch_dir, cluster, capsys):
    """Through the CLI: 18 ok, 2 failed with messages, exit code 1 with the count,
    a report listing all 20; a second run resumes and does no work."""
    from spectral_relief.cli.main import main

    c, client = cluster
    job_path = _write_job(batch_dir, out="out_full", name="full.toml")
    rc = main(["batch", str(job_path), "--scheduler", c.scheduler_address, "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "2 of 20 inputs failed" in err and "in/empty.ply" in err
    job = load_job(job_path)
    _check_full_run(job, run_batch(job, scheduler=c.scheduler_address, progress=False),
                    expect_ran=0)
    page = (job.output_folder / "report.html").read_text()
    assert page.count(' row" data-key=') == N_INPUTS
    assert page.count('<tr class="failed row"') == 2
    assert "the file is empty" in page


def test_killed_worker_loses_no_result(batch_dir, cluster):
    """A worker killed with SIGKILL mid-batch: the nanny starts a new one, the
    task is retried, every input ends with one record; a resume does nothing."""
    c, client = cluster
    job = load_job(_write_job(batch_dir, out="out_kill", name="kill.toml"))
    killed = []

    def kill_other_worker(rec):
        if killed:
            return
        pids = client.run(os.getpid)
        victim = next(p for p in pids.values() if p != (rec.get("worker") or {}).get("pid"))
        os.kill(victim, signal.SIGKILL)
        killed.append(victim)

    summary = run_batch(job, scheduler=c.scheduler_address, progress=False,
                        on_record=kill_other_worker)
    assert killed
    recs = _check_full_run(job, summary, expect_ran=N_INPUTS)
    client.wait_for_workers(2, timeout=120)
    assert killed[0] not in client.run(os.getpid).values()
    again = run_batch(job, scheduler=c.scheduler_address, progress=False)
    assert again.ran == 0 and again.skipped == N_INPUTS


def test_worker_recycling(batch_dir, cluster):
    """tasks_per_worker = 3: workers are replaced as they go, no input is lost or
    run twice, and the cluster keeps its two workers.  A lost-worker timeout of
    10 ms makes certain what load made likely in CI: SpecCluster's timer, which
    closes the nanny of a worker gone that long, firing while the nanny restarts it."""
    import dask

    c, client = cluster
    job = load_job(_write_job(batch_dir, out="out_recycle", name="recycle.toml",
                              cluster="[cluster]\ntasks_per_worker = 3\n"))
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "10ms"}):
        summary = run_batch(job, scheduler=c.scheduler_address, progress=False)
    recs = _check_full_run(job, summary, expect_ran=N_INPUTS)
    pids = [r["worker"]["pid"] for r in recs.values()]
    assert len(set(pids)) >= 4
    assert max(pids.count(p) for p in set(pids)) <= 3
    client.wait_for_workers(2, timeout=120)  # generous: workers start slowly on a busy machine


def test_sigint_then_resume_matches_uninterrupted(batch_dir, cluster):
    """Ctrl-C (SIGINT to the process group) during a CLI batch on its own local
    cluster: exit 130, a consistent manifest, no partial files; resuming gives
    the manifest of an uninterrupted run (timings aside)."""
    c, client = cluster
    ref_job = load_job(_write_job(batch_dir, out="out_ref", name="ref.toml"))
    run_batch(ref_job, scheduler=c.scheduler_address, progress=False)

    job_path = _write_job(batch_dir, out="out_int", name="int.toml",
                          cluster="[cluster]\nworkers = 2\n")
    manifest = batch_dir / "out_int" / "manifest.jsonl"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "spectral_relief.cli.main", "batch", str(job_path),
                             "--no-progress"], cwd=batch_dir, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if manifest.is_file() and len(manifest.read_text().splitlines()) >= 3:
                break
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    recs = read_manifest(manifest)
    assert 3 <= len(recs) < N_INPUTS
    lines = manifest.read_text().splitlines()
    assert len(lines) == len(recs)  # every line a complete record
    out_root = batch_dir / "out_int"
    assert not [p for p in out_root.rglob("*") if is_partial(p)]
    # every mesh file present is vouched for by a record
    recorded = {o["path"] for r in recs.values() for o in r["outputs"]}
    present = {p.relative_to(out_root).as_posix() for p in out_root.rglob("*")
               if p.is_file() and p.suffix in (".obj", ".ply", ".stl", ".off")}
    assert present == recorded

    job = load_job(job_path)
    summary = run_batch(job, scheduler=c.scheduler_address, progress=False)
    assert summary.ran == N_INPUTS - len(recs) and summary.skipped == len(recs)
    assert _records_without_timings(manifest) == \
        _records_without_timings(ref_job.output_folder / "manifest.jsonl")


def test_thumbnails_or_a_recorded_reason(tmp_path):
    """[report] thumbnails = true: a PNG of the thumbnail size from render.py, or,
    where rendering is unavailable, no image and the reason in the record."""
    from PIL import Image

    from spectral_relief.batch.runner import _task

    _tree(tmp_path)
    p = _write_job(tmp_path, output_opts="")
    p.write_text(p.read_text() + "\n[report]\nthumbnails = true\nthumbnail_size = [96, 64]\n")
    job = load_job(p)
    inp = discover(job)[0]
    rec = process_input(_task(job, inp, output_names(job, inp)))
    assert rec["status"] == "ok"
    if rec["thumbnail"] is None:
        assert rec["thumbnail_error"]
        pytest.skip(f"no renderer here: {rec['thumbnail_error']}")
    assert rec["thumbnail"] == "thumbs/a.obj.png"
    with Image.open(job.output_folder / rec["thumbnail"]) as im:
        assert im.size == (96, 64)
        assert len(np.unique(np.asarray(im.convert("L")))) > 4  # shaded, not a blank image


def test_lost_worker_becomes_a_failed_record(tmp_path):
    """After the retries, Dask's KilledWorker is this input's failure, with a message."""
    from distributed import KilledWorker

    from spectral_relief.batch.runner import _lost_record, _task

    _tree(tmp_path)
    job = load_job(_write_job(tmp_path))
    inp = discover(job)[0]
    task = _task(job, inp, output_names(job, inp))
    rec = _lost_record(task, KilledWorker("k", "tcp://w", 3), retries=2)
    assert rec["status"] == "failed" and rec["error_type"] == "WorkerLost"
    assert "died 3 times" in rec["error"] and rec["input"] == "in/a.obj"
    assert rec["job"] == job.signature() and rec["outputs"] == []


def test_check_lists_inputs_without_running(tmp_path, capsys):
    from spectral_relief.cli.main import main

    _tree(tmp_path)
    assert main(["batch", str(_write_job(tmp_path)), "--check", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["inputs"] == 2
    assert out["outputs"] == {"in/a.obj": ["a.clean.ply"], "in/sub/b.ply": ["sub/b.clean.ply"]}
    assert not (tmp_path / "out").exists()


def _assert_same_state(after: dict, before: dict) -> None:
    changed = {k: (before["environ"].get(k), after["environ"].get(k))
               for k in before["environ"].keys() | after["environ"].keys()
               if before["environ"].get(k) != after["environ"].get(k)}
    assert changed == {}  # variable: (before, after)
    # pools loaded during the batch had no size before it
    assert {key: n for key, n in after["threads"].items() if key in before["threads"]} == before["threads"]
    assert after["cwd"] == before["cwd"]


def test_a_batch_leaves_the_process_as_it_found_it(tmp_path):
    """distributed's nannies set OMP_NUM_THREADS=1 ... in the parent process to
    spawn their workers; a batch (its own local cluster, or one a caller starts
    with local_cluster) must put the caller's environment back (issue 25)."""
    from distributed import Client

    from conftest import process_state
    from spectral_relief.batch.cluster import WORKER_ENV, local_cluster

    os.environ.pop("OMP_NUM_THREADS", None)
    os.environ["OPENBLAS_NUM_THREADS"] = "2"  # a set value must come back as it was
    before = process_state()
    _tree(tmp_path)
    job = load_job(_write_job(tmp_path, output_opts=""))
    summary = run_batch(job, workers=1, progress=False)
    assert summary.ok == 2
    _assert_same_state(process_state(), before)
    c = local_cluster(1, memory=2**30)
    client = Client(c)
    assert os.environ.get("OMP_NUM_THREADS") == WORKER_ENV["OMP_NUM_THREADS"]  # the nanny's doing
    client.close()
    c.close()
    _assert_same_state(process_state(), before)
