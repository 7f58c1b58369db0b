"""The batch report: ``OUTPUT/report.html``, one row per input.

A single self-contained page (inline CSS and a few lines of JS, no network).
Each row leads with what a reader scans for: the picture (a before/after pair
for relief steps), input, status, time, output size, then the depth and
quality figures of the last step that has them (:data:`LEAD_METRICS`), and
the error if any; every other metric is folded into a details row under it
(names wrap, so nothing runs past the right edge).  Clicking a column header
sorts by it; ``report.html#sort=COLUMN`` (or ``#sort=-COLUMN``, descending)
opens it sorted.  Inputs without a thumbnail (no renderer, failed input,
thumbnails off) show a placeholder image, so every row has one.
"""

from __future__ import annotations

import base64
import html
import json
import os
import urllib.parse
from pathlib import Path

__all__ = ["write_report", "key_metrics"]

#: At most this many metric columns; the rest go to the details row.
MAX_METRIC_COLUMNS = 6

#: Metrics shown as columns when a step reports them: (key suffix, heading).
LEAD_METRICS = (
    ("output_depth_range", "depth"), ("depth_ratio", "depth ratio"),
    ("normal_deviation.mean_deg", "normal dev., deg"), ("differential_residual", "residual"),
    ("visible_kept_fraction", "visible kept"), ("depth_order_preserved", "depth order"),
)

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
table{width:100%;table-layout:auto}
th{white-space:normal;overflow-wrap:break-word;max-width:9em;vertical-align:bottom}
td.err{max-width:28em;color:#a00;overflow-wrap:anywhere}
td.pics{white-space:nowrap;width:1%}
img.thumb{width:160px;height:120px;object-fit:contain;display:inline-block;vertical-align:middle;
  background:#fafafa;border:1px solid #eee}
.pair figure{display:inline-block;margin:0 4px 0 0}.pair figcaption{font-size:11px;color:#666}
tr.details td{background:#fbfbfb;border-top:none;padding:0 6px 4px}
tr.details summary{cursor:pointer;color:#555;font-size:12px}
dl.metrics{display:grid;grid-template-columns:repeat(auto-fill,minmax(18em,1fr));gap:0 1.5em;
  margin:4px 0;font-size:12px}
dl.metrics div{display:flex;justify-content:space-between;gap:1em;border-bottom:1px dotted #ddd}
dl.metrics dt{overflow-wrap:anywhere;color:#444}dl.metrics dd{margin:0;font-variant-numeric:tabular-nums}
"""  # noqa: E501 - one CSS rule a line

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
  const rows=Array.from(body.rows).filter(r=>!r.classList.contains('details'));
  const val=r=>{const c=r.cells[idx];const v=c.dataset.v!==undefined?c.dataset.v:c.textContent;
    if(v==='')return null;const n=Number(v);return isNaN(n)?v.toLowerCase():n;};
  rows.sort((a,b)=>{const x=val(a),y=val(b);if(x===y)return 0;if(x===null)return 1;if(y===null)return -1;
    return (x<y?-1:1)*(desc?-1:1);});
  rows.forEach(r=>{const d=r.nextElementSibling;body.appendChild(r);
    if(d&&d.classList.contains('details'))body.appendChild(d);});
}
for(const th of table.tHead.rows[0].cells){th.addEventListener('click',()=>{
  sortBy(th.dataset.col,th.classList.contains('asc'));});}
const m=location.hash.match(/sort=(-?)([^&]+)/);
if(m)sortBy(decodeURIComponent(m[2]),m[1]==='-');
window.addEventListener('load',()=>{
  const imgs=Array.from(document.images);
  document.body.dataset.thumbnails=String(imgs.filter(i=>i.classList.contains('rendered')&&i.complete&&i.naturalWidth>0).length);
  document.body.dataset.rows=String(body.querySelectorAll('tr.row').length);
  document.body.dataset.images=String(imgs.length);
  document.body.dataset.overflow=String(document.documentElement.scrollWidth>window.innerWidth);
  document.body.dataset.imagesLoaded=String(imgs.filter(i=>i.complete&&i.naturalWidth>0).length);
});
})();
"""  # noqa: E501 - the script as served


def _flatten(d, prefix: str, out: dict) -> None:
    for k, v in d.items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            _flatten(v, name, out)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[name] = v


def key_metrics(record: dict) -> dict[str, float]:
    """Collect the numeric metrics of a record's steps.

    Parameters
    ----------
    record : dict
        A manifest record.

    Returns
    -------
    dict of str to float
        ``{"STEP.key": value}``, nested keys joined by dots.
    """
    out: dict[str, float] = {}
    for s in record.get("steps", []):
        _flatten(s.get("metrics", {}) or {}, s.get("label", s.get("run", "?")), out)
    return out


def _columns(records: list[dict]) -> list[str]:
    """Choose the metric columns, at most :data:`MAX_METRIC_COLUMNS`.

    The lead metrics of the last step reporting them, else the last step's
    top-level numbers.
    """
    seen: dict[str, int] = {}
    for r in records:
        for k in key_metrics(r):
            seen.setdefault(k, len(seen))
    lead = []
    for suffix, _ in LEAD_METRICS:
        hits = [k for k in seen if k.split(".", 1)[-1] == suffix]
        if hits:
            lead.append(max(hits, key=lambda k: (_step_pos(k, records), -seen[k])))
    if lead:
        return lead[:MAX_METRIC_COLUMNS]

    def rank(k: str) -> tuple:
        return (k.count("."), -_step_pos(k, records), seen[k])
    return sorted(seen, key=rank)[:min(4, MAX_METRIC_COLUMNS)]


def _heading(key: str) -> str:
    suffix = key.split(".", 1)[-1]
    for s, title in LEAD_METRICS:
        if suffix == s:
            return title
    return key


def _step_pos(key: str, records: list[dict]) -> int:
    label = key.split(".", 1)[0]
    for r in records:
        for i, s in enumerate(r.get("steps", [])):
            if s.get("label") == label:
                return i
    return 0


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)  # pragma: no cover


def _img(root: Path, rel, alt: str) -> str:
    if rel and (root / rel).is_file():
        src = urllib.parse.quote(Path(rel).as_posix())
        return f'<img class="thumb rendered" src="{html.escape(src)}" alt="{html.escape(alt)}">'
    return f'<img class="thumb" src="{_PLACEHOLDER}" alt="no thumbnail">'


def _pictures(root: Path, key: str, rec: dict | None) -> str:
    rec = rec or {}
    after = _img(root, rec.get("thumbnail"), f"thumbnail of {key}")
    if not rec.get("thumbnail_before"):
        return after
    before = _img(root, rec.get("thumbnail_before"), f"input {key}")
    return (f'<span class="pair"><figure>{before}<figcaption>before</figcaption></figure>'
            f'<figure>{after}<figcaption>after</figcaption></figure></span>')


def _num_cell(v, text: str | None = None) -> str:
    if v is None:
        return '<td class="num" data-v=""></td>'
    return f'<td class="num" data-v="{v}">{html.escape(text if text is not None else _fmt(v))}</td>'


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(path, job, inputs, records: dict) -> Path:
    """Write the HTML report for ``inputs`` (with their ``records`` by key) atomically.

    Parameters
    ----------
    path : str or path-like
        The HTML file; thumbnails are linked relative to its folder.
    job : Job
    inputs : list of Input
        One row each, in this order.
    records : dict of str to dict
        Manifest records by input key; an input without one is pending.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    root = path.parent
    rows = []
    recs = [records.get(i.key) for i in inputs]
    cols = _columns([r for r in recs if r and r.get("status") == "ok"])
    n_ok = sum(1 for r in recs if r and r.get("status") == "ok")
    n_failed = sum(1 for r in recs if r and r.get("status") == "failed")
    n_pending = sum(1 for r in recs if r is None)
    heads = ([("thumbnail", "picture"), ("input", "input"), ("status", "status"),
              ("seconds", "seconds"), ("output_bytes", "output size")]
             + [(c, _heading(c)) for c in cols] + [("error", "error")])
    for inp, rec in zip(inputs, recs):
        status = rec.get("status", "?") if rec else "pending"
        metrics = key_metrics(rec) if rec else {}
        secs = ((rec or {}).get("timings", {}) or {}).get("total")
        outs = (rec or {}).get("outputs") or []
        nbytes = sum(int(o.get("size", 0)) for o in outs) if outs else None
        cells = [f'<td class="pics">{_pictures(root, inp.key, rec)}</td>',
                 f"<td>{html.escape(inp.key)}</td>",
                 f"<td>{html.escape(status)}</td>",
                 _num_cell(secs, None if secs is None else f"{secs:.2f}"),
                 _num_cell(nbytes, None if nbytes is None else _size(nbytes))]
        cells += [_num_cell(metrics.get(c)) for c in cols]
        cells.append(f'<td class="err">{html.escape(rec.get("error") or "") if rec else ""}</td>')
        rows.append(f'<tr class="{html.escape(status)} row" data-key="{html.escape(inp.key)}">'
                    + "".join(cells) + "</tr>")
        rest = {k: v for k, v in metrics.items() if k not in cols}
        if rest:
            items = "".join(f"<div><dt>{html.escape(k)}</dt><dd>{html.escape(_fmt(v))}</dd></div>"
                            for k, v in rest.items())
            rows.append(f'<tr class="details" data-for="{html.escape(inp.key)}">'
                        f'<td colspan="{len(heads)}"><details><summary>all metrics ({len(rest)})'
                        f'</summary><dl class="metrics">{items}</dl></details></td></tr>')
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
"""  # noqa: E501 - the page as served
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    return path
