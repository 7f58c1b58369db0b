"""The batch manifest: one JSON record per input, in ``OUTPUT/manifest.jsonl``.

While a batch runs, records are appended as results arrive (one line each,
flushed and fsync'ed), so a crash or an interrupt leaves every finished input
recorded.  Later lines win: a resumed run appends the inputs it redid.  When a
run ends, the manifest is rewritten (atomically) with one record per input in
input order, so a resumed batch ends with the same manifest as an
uninterrupted one.

A record::

    {"input": "scans/cow.obj", "status": "ok" | "failed", "job": SIGNATURE,
     "input_stat": {"size": ..., "mtime_ns": ...},
     "steps": [{"run": "clean", "label": "clean", "output": "cow.clean.obj",
                "metrics": {... the command's --json report ...}}],
     "outputs": [{"path": "cow.clean.obj", "size": ..., "sha256": ...}],
     "thumbnail": "thumbs/cow.png" | null,
     "error": null | "clean: cow.obj: the file is empty", "error_type": ..., "failed_step": ...,
     "timings": {"total": s, "steps": [s, ...]}, "worker": {"pid": ...}}

Output paths are relative to the output folder; ``timings`` and ``worker``
are the only fields that differ between two runs of the same job.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["MANIFEST_NAME", "ManifestWriter", "read_manifest", "write_manifest",
           "record_is_complete"]

MANIFEST_NAME = "manifest.jsonl"


def read_manifest(path) -> dict[str, dict]:
    """Read the last record of each input, keyed by ``input``.

    Lines that are not complete JSON objects (a write cut by a crash) are
    ignored, as are records without an ``input``.

    Parameters
    ----------
    path : str or path-like
        The manifest file; a missing file reads as no record.

    Returns
    -------
    dict of str to dict
    """
    path = Path(path)
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("input"), str):
                records[rec["input"]] = rec
    return records


class ManifestWriter:
    """Appends records durably: one line, flush, fsync.

    Opens ``path`` for appending (creating its folder) and keeps it open until
    :meth:`close`; a last line cut by a crash is ended first so that the next
    record starts on its own line.  A context manager.

    Parameters
    ----------
    path : str or path-like
        The manifest file.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a", encoding="utf-8")
        # a record cut by a crash must not glue onto the next one
        if self._f.tell() > 0:
            with open(self.path, "rb") as r:
                r.seek(-1, os.SEEK_END)
                if r.read(1) != b"\n":
                    self._f.write("\n")

    def append(self, record: dict) -> None:
        """Write ``record`` as one JSON line (sorted keys), flushed and fsync'ed.

        Parameters
        ----------
        record : dict
            A JSON-serialisable record.
        """
        self._f.write(json.dumps(record, sort_keys=True) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        """Close the file (again: a no-op)."""
        if not self._f.closed:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_manifest(path, records: list[dict]) -> None:
    """Rewrite the manifest atomically with ``records`` (one line each).

    Parameters
    ----------
    path : str or path-like
        The manifest file, replaced through a temporary file beside it.
    records : list of dict
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part")
    with open(tmp, "w", encoding="utf-8") as f:
        for rec in records:
            f.write(json.dumps(rec, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def record_is_complete(record: dict, *, signature: str, input_stat: dict, out_root: Path,
                       expected_outputs: list[str], check_hash: bool = True) -> bool:
    """Tell whether ``record`` can stand for this input without running it again.

    The record must come from the same job (``signature``) and the same input
    file (size and mtime).  An ``ok`` record also needs each expected output
    present with the recorded size (and SHA-256 when ``check_hash``); a
    ``failed`` record stands as it is (it failed on this very input).

    Parameters
    ----------
    record : dict
        The manifest's last record of the input.
    signature : str
        :meth:`Job.signature` of the current job.
    input_stat : dict
        :meth:`Input.stat` of the input now.
    out_root : Path
        The output folder.
    expected_outputs : list of str
        Output paths, relative to ``out_root``, that the job writes for it.
    check_hash : bool, default True
        Also compare the outputs' SHA-256.

    Returns
    -------
    bool
    """
    from .worker import sha256_of

    if record.get("job") != signature or record.get("input_stat") != input_stat:
        return False
    if record.get("status") == "failed":
        return True
    if record.get("status") != "ok":
        return False
    outs = {o.get("path"): o for o in record.get("outputs", [])}
    if sorted(outs) != sorted(expected_outputs):
        return False
    for name, o in outs.items():
        p = out_root / name
        try:
            if p.stat().st_size != o.get("size"):
                return False
        except OSError:
            return False
        if check_hash and sha256_of(p) != o.get("sha256"):
            return False
    thumb = record.get("thumbnail")
    if thumb and not (out_root / thumb).is_file():
        return False
    return True
