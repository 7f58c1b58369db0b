"""``spectral-relief batch``: run a job file's pipeline over many meshes on Dask."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("batch")
@click.argument("job", type=click.Path(dir_okay=False, path_type=str))
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Use a running Dask scheduler (tcp://host:8786) instead of a local cluster.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local cluster (default: job file, else the cores).")
@click.option("--restart", is_flag=True,
              help="Ignore the manifest of an earlier run and process every input again.")
@click.option("--retry-failed", is_flag=True,
              help="On resume, run the inputs that failed before again.")
@click.option("--check", is_flag=True,
              help="Validate the job file and list the inputs, without running anything.")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar on stderr (default: when stderr is a terminal).")
@json_option
def command(job, scheduler, workers, restart, retry_failed, check, progress, as_json):
    """Run the steps of the TOML file JOB on each of its input meshes.

    Each input is one task on Dask (a local cluster of single-threaded worker
    processes unless --scheduler or [cluster] scheduler names one).  Results go
    to the output folder with manifest.jsonl (one record per input, written as
    results arrive) and report.html.  Running the same job again resumes: inputs
    whose outputs are complete are skipped.  Exit code 1 when any input failed,
    130 when interrupted.
    """
    from ..batch import load_job, run_batch
    from ..batch.inputs import discover, output_names
    from ..errors import SpectralReliefError

    j = load_job(job)
    if check:
        inputs = discover(j)
        emit({"job": str(j.path), "inputs": len(inputs), "output_folder": str(j.output_folder),
              "steps": [" ".join([s.run, *s.args]) for s in j.steps],
              "outputs": {i.key: [n for n in output_names(j, i) if n] for i in inputs}},
             as_json=as_json)
        return
    summary = run_batch(j, scheduler=scheduler, workers=workers, resume=not restart,
                        retry_failed=retry_failed, progress=progress)
    d = summary.as_dict()
    if as_json:
        emit(d, as_json=True)
    else:
        click.echo(f"batch: {summary.total} inputs: {summary.ok} ok, {summary.failed} failed"
                   + (f", {summary.pending} pending" if summary.pending else "")
                   + f" ({summary.skipped} from an earlier run, {summary.ran} run now "
                   f"in {summary.seconds:.1f} s)", err=True)
        for f in summary.failures[:20]:
            click.echo(f"  failed: {f['input']}: {f['error']}", err=True)
        if len(summary.failures) > 20:
            click.echo(f"  ... and {len(summary.failures) - 20} more (see {summary.manifest})",
                       err=True)
        click.echo(f"manifest: {summary.manifest}", err=True)
        if summary.report:
            click.echo(f"report:   {summary.report}", err=True)
    if summary.interrupted:
        raise KeyboardInterrupt
    if summary.failed:
        raise SpectralReliefError(f"{summary.failed} of {summary.total} inputs failed "
                                  f"(see {summary.manifest})")
