"""``OUT/report.html``: a run at a glance, one self-contained page to open in a browser.

Made by ``physcomp report`` (and so by ``physcomp run``) from what the report already has:
the metrics rows (:class:`pipelines.tables.MetricsData`), Table 1 (:func:`pipelines.tables.
table1`), the pictures and the fracture-curve plot written beside it, and report.json's
description of the folders.  The page holds:

- Table 1, with a note on the two kinds of image target (a photo: the loss includes
  appearance, and ``image_l1_floor`` is what a shape that lands exactly on its target scores;
  a render of the target geometry: floor 0 by construction);
- the fracture curves (fracture_curves.png);
- the failed rows and their errors;
- all rows in one table that sorts by any column (a click on its header);
- per method, per shape the target, baseline and ours pictures side by side, each with its
  numbers and verdicts (stands / marginal / topples, rigid tilt, change), and links to the
  entry's files.

Self-contained: inline CSS, images by relative path, one small inline script (the sorting),
nothing loaded from the network.  Every text is escaped (html.escape).  The layout wraps to
one column on a phone-sized window.
"""

from __future__ import annotations

import html
import math
import os
from pathlib import Path

import pandas as pd

from physcomp.mesh.io import write_text
from pipelines.tables import TABLE1_HEADER, MetricsData, picture_name, summary_table, table1

#: Files of the report folder linked at the top of the page, where written.
RUN_FILES = ("metrics.csv", "summary.csv", "summary.md", "summary.tex", "metrics.h5",
             "fracture_curves.csv", "timings.csv", "report.json")
#: Files of an entry's folder linked from its card, where present (stage/file).
ENTRY_FILES = ("tetrahedralize/mesh.vtu", "tetrahedralize/mesh.json", "material/material.json",
               "optimize/rest.vtu", "optimize/static.vtu", "optimize/rest.stl",
               "optimize/summary.json", "optimize/history.csv", "evaluate/metrics.h5")
#: Columns of the sortable table of all rows: (metrics.csv column, header, number format).
ROW_COLUMNS = (("shape_id", "shape", None), ("method", "method", None),
               ("variant", "variant", None), ("status", "status", None),
               ("target_kind", "target", None), ("image_l1", "image L1", "{:.4f}"),
               ("image_l1_floor", "floor", "{:.4f}"), ("mask_iou", "IoU", "{:.3f}"),
               ("silhouette_l1", "sil. L1", "{:.4f}"),
               ("mean_von_mises_kpa", "stress kPa", "{:.3f}"),
               ("stand_verdict", "verdict", None), ("stand_margin_m", "margin m", "{:.2e}"),
               ("standable_dynamic", "rigid", None), ("dynamic_tilt_deg", "tilt °", "{:.1f}"),
               ("change_rms_m", "change m", "{:.2e}"), ("fracture_auc", "frac. AUC", "{:.3f}"),
               ("E", "E Pa", "{:.0e}"))

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0 auto;
max-width:1200px;padding:12px;color:#222;line-height:1.4}
h1{font-size:1.5em;margin:.2em 0}h2{font-size:1.25em;margin-top:1.6em;border-bottom:1px solid #ccc}
h3{font-size:1.05em;margin:.2em 0}
.scroll{overflow-x:auto}table{border-collapse:collapse;font-size:.85em}
th,td{border:1px solid #ddd;padding:3px 6px;text-align:left;white-space:nowrap}
th{background:#f3f3f3;white-space:normal;vertical-align:bottom}
table.table1 td{white-space:normal;min-width:3em}th.sort{cursor:pointer}th.sort:after{content:" \\2195";color:#999}
.note{color:#555;font-size:.9em}.files a{margin-right:.8em}
.card{border:1px solid #ccc;border-radius:6px;padding:8px;margin:10px 0}
.pics{display:flex;flex-wrap:wrap;gap:8px}
figure{margin:0;flex:1 1 180px;max-width:256px;min-width:0}figure img{width:100%;height:auto;
border:1px solid #eee;image-rendering:pixelated}
figcaption{font-size:.8em}.failed{color:#a00}.error{background:#fee;padding:6px;font-size:.8em;
white-space:normal}
img.plot{max-width:100%;height:auto}
@media (max-width:600px){body{padding:6px}.pics{gap:4px}figure{flex:1 1 30%;max-width:none}
figcaption{font-size:.68em;word-break:break-word}}
"""

_SORT_SCRIPT = """
document.querySelectorAll('table.sortable').forEach(function(table){
 table.querySelectorAll('th').forEach(function(th, col){
  th.classList.add('sort');
  th.addEventListener('click', function(){
   var body = table.tBodies[0], rows = Array.from(body.rows);
   var dir = th.dataset.dir === 'asc' ? -1 : 1; th.dataset.dir = dir > 0 ? 'asc' : 'desc';
   rows.sort(function(a, b){
    var x = a.cells[col].dataset.v || a.cells[col].textContent;
    var y = b.cells[col].dataset.v || b.cells[col].textContent;
    var nx = parseFloat(x), ny = parseFloat(y);
    if (!isNaN(nx) && !isNaN(ny)) return dir * (nx - ny);
    return dir * x.localeCompare(y);
   });
   rows.forEach(function(r){ body.appendChild(r); });
  });
 });
});
"""


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value)) or value == ""


def _fmt(value, fmt: str | None) -> str:
    """A cell's text: empty for a missing value, booleans as yes/no, numbers formatted."""
    if _missing(value):
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if fmt is None:
        return str(value)
    try:
        return fmt.format(float(value))
    except (TypeError, ValueError):
        return str(value)


def _td(text: str, key=None) -> str:
    """A table cell; ``key``: its sort key (data-v), where it differs from its text."""
    return f"<td>{_e(text)}</td>" if key is None else f'<td data-v="{_e(key)}">{_e(text)}</td>'


def _table(header, rows, cls: str = "", keys=None) -> str:
    """An HTML table (escaped) of CSS class ``cls`` (``sortable``: by a click on a header);
    ``keys``: per row the sort keys of its cells (or None)."""
    cls = f' class="{cls}"' if cls else ""
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = ["<tr>" + "".join(_td(c, k) for c, k in zip(cells, keys[i] if keys else
                                                         [None] * len(cells))) + "</tr>"
            for i, cells in enumerate(rows)]
    return (f'<div class="scroll"><table{cls}><thead><tr>{head}</tr></thead><tbody>'
            + "".join(body) + "</tbody></table></div>")


def _link(href: str, text: str) -> str:
    return f'<a href="{_e(href)}">{_e(text)}</a>'


def _caption(row: dict) -> str:
    """The numbers and verdicts of one variant's picture."""
    if row["status"] != "ok":
        return f'<span class="failed">failed</span><div class="error">{_e(row["error"])}</div>'
    verdict = row.get("stand_verdict") or ("stands" if row.get("standable") else "topples")
    parts = [f"L1 {_fmt(row.get('image_l1'), '{:.4f}')}",
             f"IoU {_fmt(row.get('mask_iou'), '{:.3f}')}",
             f"sil. L1 {_fmt(row.get('silhouette_l1'), '{:.4f}')}",
             f"{verdict} (margin {_fmt(row.get('stand_margin_m'), '{:.2e}')} m)",
             "rigid: " + ("stands" if row.get("standable_dynamic") else "topples")
             + (f", tilt {_fmt(row.get('dynamic_tilt_deg'), '{:.1f}')}°"
                if not _missing(row.get("dynamic_tilt_deg")) else ""),
             f"stress {_fmt(row.get('mean_von_mises_kpa'), '{:.3f}')} kPa"]
    if not _missing(row.get("change_rms_m")):
        parts.append(f"change {_fmt(row.get('change_rms_m'), '{:.2e}')} m RMS")
    if not _missing(row.get("optimize_status")):
        parts.append(f"optimize: {row['optimize_status']}")
    return "<br>".join(_e(p) for p in parts)


def _figure(out: Path, src: str, title: str, caption: str) -> str:
    image = (f'<img src="{_e(src)}" alt="{_e(title)}" loading="lazy">'
             if (out / src).is_file() else '<div class="error">no picture</div>')
    return f"<figure>{image}<figcaption><b>{_e(title)}</b><br>{caption}</figcaption></figure>"


def _entry_links(out: Path, shape_id: str, folders: list[str]) -> str:
    """Links to the entry's folder and its notable files (relative to the page)."""
    for folder in folders:
        entry = Path(folder) / "entries" / shape_id
        if entry.is_dir():
            rel = os.path.relpath(entry, out)
            links = [_link(rel + "/", "entry folder")]
            links += [_link(f"{rel}/{name}", name) for name in ENTRY_FILES
                      if (entry / name).is_file()]
            return '<div class="files note">' + " ".join(links) + "</div>"
    return '<div class="files note">(entry folder not found)</div>'


def _card(out: Path, shape_id: str, rows: pd.DataFrame, folders: list[str]) -> str:
    """One shape: its pictures side by side with their numbers, and links to its files."""
    first = rows.iloc[0].to_dict()
    kind = first.get("target_kind") or "?"
    floor = _fmt(first.get("image_l1_floor"), "{:.4f}")
    target = (f"target ({kind}" + (f", floor {floor}" if floor else "") + ")"
              + (f", view {_fmt(first.get('view_azimuth_deg'), '{:.0f}')}°/"
                 f"{_fmt(first.get('view_elevation_deg'), '{:.0f}')}°"
                 if not _missing(first.get("view_azimuth_deg")) else ""))
    figures = [_figure(out, picture_name(shape_id, "target"), target, "")]
    for row in rows.to_dict("records"):
        figures.append(_figure(out, picture_name(shape_id, row["variant"]),
                               f"{row['variant']} static", _caption(row)))
    return (f'<div class="card" id="{_e(shape_id)}"><h3>{_e(shape_id)}</h3>'
            f'<div class="pics">{"".join(figures)}</div>'
            + _entry_links(out, shape_id, folders) + "</div>")


def _rows_table(frame: pd.DataFrame) -> str:
    rows, keys = [], []
    for row in frame.to_dict("records"):
        rows.append([_fmt(row.get(c), f) for c, _, f in ROW_COLUMNS])
        keys.append([None if _missing(row.get(c)) or f is None else row.get(c)
                     for c, _, f in ROW_COLUMNS])
    return _table([h for _, h, _ in ROW_COLUMNS], rows, "sortable", keys)


def _failures(frame: pd.DataFrame) -> str:
    failed = frame[frame["status"] != "ok"]
    if failed.empty:
        return "<p>No failed rows.</p>"
    return _table(["shape", "method", "variant", "error"],
                  [[r["shape_id"], r["method"], r["variant"], r["error"]]
                   for r in failed.to_dict("records")])


def page_html(out: Path, data: MetricsData, info: dict) -> str:
    """The page's HTML of the report written into ``out`` (module docstring)."""
    frame, folders = data.frame, info.get("folders", [])
    files = " ".join(_link(n, n) for n in RUN_FILES if (out / n).is_file())
    n_failed = int((frame["status"] != "ok").sum())
    parts = [f"<h1>physcomp run report</h1><p class='note'>{_e(out.name)}: "
             f"{frame['shape_id'].nunique()} shapes, {len(frame)} rows, {n_failed} failed. "
             f"Folders: {_e(', '.join(folders))}</p><p class='files'>{files}</p>",
             "<h2>Table 1</h2>", _table(TABLE1_HEADER, table1(summary_table(frame)), "table1"),
             "<p class='note'>Image loss per target kind, never averaged over both: against a "
             "<b>photo</b> (the manifest's picture) it includes appearance, and the photo floor "
             "is the loss of the undeformed target geometry's render, what a shape landing "
             "exactly on its target scores; against a <b>render</b> of the target geometry the "
             "floor is 0 by construction.</p>",
             "<h2>Fracture curves</h2>",
             ('<img class="plot" src="fracture_curves.png" alt="fracture curves">'
              if (out / "fracture_curves.png").is_file() else "<p>no plot</p>"),
             "<h2>Failed rows</h2>", _failures(frame),
             "<h2>All rows</h2><p class='note'>Click a header to sort.</p>", _rows_table(frame)]
    for method in dict.fromkeys(frame["method"]):
        group = frame[frame["method"] == method]
        parts.append(f"<h2>Method {_e(method)}</h2>")
        parts += [_card(out, sid, group[group["shape_id"] == sid], folders)
                  for sid in dict.fromkeys(group["shape_id"])]
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>physcomp report: {_e(out.name)}</title><style>{_CSS}</style></head>"
            "<body>" + "\n".join(parts) + f"<script>{_SORT_SCRIPT}</script></body></html>\n")


def write_report_page(out: str | Path, data: MetricsData, info: dict) -> Path:
    """Write ``out``/report.html (after the tables and pictures it shows); returns its path."""
    out = Path(out)
    write_text(out / "report.html", page_html(out, data, info))
    return out / "report.html"
