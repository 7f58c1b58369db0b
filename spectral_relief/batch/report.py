"""The batch report: ``OUTPUT/report.html``, one row per input.

A single self-contained page (inline CSS and a few lines of JS, no network):
thumbnail, input, status, error, the key numeric metrics of the steps and the
time taken.  Clicking a column header sorts by it; ``report.html#sort=COLUMN``
(or ``#sort=-COLUMN``, descending) opens it sorted.  Inputs without a
thumbnail (no renderer, failed input, thumbnails off) show a placeholder
image, so every row has one.
"""

from __future__ import annotations

import base64
import html
import json
import os
import urllib.parse
from pathlib import Path

__all__ = ["write_report", "key_metrics"]

MAX_METRIC_COLUMNS = 8

_PLACEHOLDER = "data:image/svg+xml;base64," + base64.b64encode(
    b'<svg xmlns="http://www.w3.org/2000/svg" width="160" height="120" viewBox="0 0 160 120">'
    b'<rect width="160" height="120" fill="#e4e4e4"/><text x="80" y="64" font-family="sans-serif" '
    b'font-size="13" text-anchor="middle" fill="#888">no thumbnail</text></svg>').decode()

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:middle}
th{background:#f0f0f0;cursor:pointer;user-select:none;position:sticky;top:0}
th.asc::after{content:" \\25B2"}th.desc::after{content:" \\25BC"}
td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.failed td{background:#fdecec}tr.pending td{background:#fff8e0}
td.err{max-width:36em;color:#a00}img.thumb{width:160px;height:120px;object-fit:contain;display:block}
"""

# Sorting: numbers numerically (cells carry data-v), text otherwise; empty last.
_JS = """
(function(){
const table=document.getElementById('results');
const body=table.tBodies[0];
function sortBy(col,desc){
  const ths=table.tHead.rows[0].cells;
  let idx=-1;for(let i=0;i<ths.length;i++){ths[i].classList.remove('asc','desc');
    if(ths[i].dataset.col===col)idx=i;}
  if(idx<0)return;
  ths[idx].classList.add(desc?'desc':'asc');
  const rows=Array.from(body.rows);
  const val=r=>{const c=r.cells[idx];const v=c.dataset.v!==undefined?c.dataset.v:c.textContent;
    if(v==='')return null;const n=Number(v);return isNaN(n)?v.toLowerCase():n;};
  rows.sort((a,b)=>{const x=val(a),y=val(b);if(x===y)return 0;if(x===null)return 1;if(y===null)return -1;
    return (x<y?-1:1)*(desc?-1:1);});
  rows.forEach(r=>body.appendChild(r));
}
for(const th of table.tHead.rows[0].cells){th.addEventListener('click',()=>{
  sortBy(th.dataset.col,th.classList.contains('asc'));});}
const m=location.hash.match(/sort=(-?)([^&]+)/);
if(m)sortBy(decodeURIComponent(m[2]),m[1]==='-');
window.addEventListener('load',()=>{
  const imgs=Array.from(document.images);
  document.body.dataset.rows=String(body.rows.length);
  document.body.dataset.images=String(imgs.length);
  document.body.dataset.imagesLoaded=String(imgs.filter(i=>i.complete&&i.naturalWidth>0).length);
});
})();
"""


def _flatten(d, prefix: str, out: dict) -> None:
    for k, v in d.items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            _flatten(v, name, out)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[name] = v


def key_metrics(record: dict) -> dict[str, float]:
    """Numeric metrics of a record's steps as ``{"STEP.key": value}`` (nested keys joined by dots)."""
    out: dict[str, float] = {}
    for s in record.get("steps", []):
        _flatten(s.get("metrics", {}) or {}, s.get("label", s.get("run", "?")), out)
    return out


def _columns(records: list[dict]) -> list[str]:
    """The metric columns: the last step's top-level numbers first, then the others."""
    seen: dict[str, int] = {}
    for r in records:
        for k in key_metrics(r):
            seen.setdefault(k, len(seen))
    def rank(k: str) -> tuple:
        depth = k.count(".")
        return (depth, -_step_pos(k, records), seen[k])
    return sorted(seen, key=rank)[:MAX_METRIC_COLUMNS]


def _step_pos(key: str, records: list[dict]) -> int:
    label = key.split(".", 1)[0]
    for r in records:
        for i, s in enumerate(r.get("steps", [])):
            if s.get("label") == label:
                return i
    return 0


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(path, job, inputs, records: dict) -> Path:
    """Write the HTML report for ``inputs`` (with their ``records`` by key) atomically.

    Returns the path written.
    """
    path = Path(path)
    root = path.parent
    rows = []
    recs = [records.get(i.key) for i in inputs]
    cols = _columns([r for r in recs if r and r.get("status") == "ok"])
    n_ok = sum(1 for r in recs if r and r.get("status") == "ok")
    n_failed = sum(1 for r in recs if r and r.get("status") == "failed")
    n_pending = sum(1 for r in recs if r is None)
    for inp, rec in zip(inputs, recs):
        status = rec.get("status", "?") if rec else "pending"
        thumb = rec.get("thumbnail") if rec else None
        if thumb and (root / thumb).is_file():
            src = urllib.parse.quote(Path(thumb).as_posix())
            alt = f"thumbnail of {inp.key}"
        else:
            src, alt = _PLACEHOLDER, "no thumbnail"
        metrics = key_metrics(rec) if rec else {}
        cells = [f'<td><img class="thumb" src="{html.escape(src)}" alt="{html.escape(alt)}"></td>',
                 f"<td>{html.escape(inp.key)}</td>",
                 f"<td>{html.escape(status)}</td>",
                 f'<td class="err">{html.escape(rec.get("error") or "") if rec else ""}</td>']
        for c in cols:
            v = metrics.get(c)
            cells.append(f'<td class="num" data-v="{"" if v is None else v}">'
                         f'{"" if v is None else html.escape(_fmt(v))}</td>')
        secs = (rec or {}).get("timings", {}) or {}
        secs = secs.get("total")
        cells.append(f'<td class="num" data-v="{"" if secs is None else secs}">'
                     f'{"" if secs is None else f"{secs:.2f}"}</td>')
        rows.append(f'<tr class="{html.escape(status)}" data-key="{html.escape(inp.key)}">'
                    + "".join(cells) + "</tr>")
    heads = [("thumbnail", "thumbnail"), ("input", "input"), ("status", "status"),
             ("error", "error")] + [(c, c) for c in cols] + [("seconds", "seconds")]
    head = "".join(f'<th data-col="{html.escape(k)}">{html.escape(t)}</th>' for k, t in heads)
    steps = " &rarr; ".join(html.escape(" ".join([s.run, *s.args])) for s in job.steps)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>spectral-relief batch: {html.escape(job.path.name)}</title>
<style>{_CSS}</style></head>
<body>
<h1>Batch report: {html.escape(job.path.name)}</h1>
<p id="summary">{len(inputs)} inputs: <b>{n_ok}</b> ok, <b>{n_failed}</b> failed{f", <b>{n_pending}</b> pending" if n_pending else ""}.
Pipeline: <code>{steps}</code>. Manifest: <a href="manifest.jsonl">manifest.jsonl</a>.</p>
<table id="results"><thead><tr>{head}</tr></thead>
<tbody>
{chr(10).join(rows)}
</tbody></table>
<script id="data" type="application/json">{html.escape(json.dumps({"ok": n_ok, "failed": n_failed, "pending": n_pending}))}</script>
<script>{_JS}</script>
</body></html>
"""
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    return path
