"""The evaluate stage's files: metrics.h5, metrics.csv, the Table-1 summaries and the plots.

Everything here is a function of a :class:`MetricsData` (the metrics rows as a DataFrame plus
the per-shape arrays), which comes either from fresh evaluations (:func:`from_evaluations`)
or from metrics.h5 files read back (:func:`read_metrics_h5`, merged over shards with
:func:`merge_metrics`), so ``physcomp evaluate`` and ``physcomp report`` write identical outputs
through :func:`write_outputs`.  Every file is written to a temporary name beside its final
one and moved into place with ``os.replace``.

metrics.h5 layout (``format = "physcomp-metrics"``, ``format_version = 2``)::

    /<shape_id>/                 attrs: method, provenance (JSON of pipelines.provenance:
                                 settings, input digests, versions, host; format 1 named it
                                 ``settings`` and held the settings and versions)
    /<shape_id>/target_image     (H, W, 3) uint8, the image both variants are compared with
    /<shape_id>/<variant>/       attrs: every metrics.csv column that has a value, plus
                                 vw_mean/max von Mises [kPa], com_m, iterations, rel_residual,
                                 max_displacement_m, wall_s and per-step times *_s [s]
        von_mises_pa (Z,) [Pa], fracture_rate (T,), fracture_thresholds_kpa (T,) [kPa],
        image (H, W, 3) uint8, mask (H, W) bool, static_vertices (N, 3) [m],
        support_polygon (K, 2) [m]       (datasets only for variants with status ok)

Datasets are written without HDF5 time stamps (``track_times=False``): only the provenance
and timing attributes differ between two identical runs.
"""

from __future__ import annotations

import json
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from physcomp import __version__
from physcomp.errors import ConfigError, InputError
from physcomp.mesh.io import atomic_output, write_text

#: The metrics.csv columns of SPEC section 5, in order.  Nothing that depends on the machine
#: or the time (wall times are in timings.csv, pipelines.timings), so two identical runs give
#: identical tables.
METRIC_COLUMNS = ("shape_id", "method", "variant", "status", "error", "n_components",
                  "mean_von_mises_kpa", "standable", "stand_margin_m", "stand_verdict",
                  "standable_dynamic", "dynamic_tilt_deg",
                  "image_l1", "image_l1_floor", "target_kind",
                  "mask_iou", "silhouette_l1", "view_azimuth_deg", "view_elevation_deg",
                  "view_distance", "view_source",
                  "fracture_auc",
                  "n_vertices", "n_tets", "mesher", "E", "E_reason", "nu", "rho", "converged",
                  "scene", "tilt_deg", "max_tilt_deg", "dynamic_max_tilt_deg", "slips",
                  "n_contacts", "vw_mean_von_mises_kpa", "target_gap_rms_m", "target_gap_max_m",
                  "optimize_status", "lever", "change_rms_m", "change_max_m",
                  "change_allowed_m", "removed_volume_fraction", "dropped_volume_fraction",
                  "carved_volume_fraction", "min_wall_m", "mass_before_kg", "mass_after_kg")

#: metrics.csv columns from the optimize stage's summary.json, on the ``ours`` rows only
#: (``change_max_m`` and ``removed_volume_fraction`` are the evaluate stage's own, measured
#: between the target and ours's static shape).
OPTIMIZE_COLUMNS = ("optimize_status", "lever", "change_rms_m", "change_allowed_m",
                    "carved_volume_fraction", "min_wall_m", "mass_before_kg", "mass_after_kg")

#: Metrics summarized as mean and std in summary.csv (standable becomes a percentage).
SUMMARY_METRICS = ("n_components", "dropped_volume_fraction", "mean_von_mises_kpa",
                   "vw_mean_von_mises_kpa", "stand_margin_m", "tilt_deg", "mask_iou",
                   "silhouette_l1", "fracture_auc", "change_max_m", "target_gap_rms_m")

#: Metrics of the raw output, reported once per method (SPEC 4.1: ours is one piece by
#: construction): ``n_components`` on the baseline row, on the ours row the volume fraction
#: of the raw output its tetrahedralization left out.
PER_METHOD = {"baseline": ("dropped_volume_fraction",), "ours": ("n_components",)}

#: Image metrics summarized per target kind (``<metric>_<kind>_mean/std`` and ``n_<kind>`` in
#: summary.csv), never over both: against a photo the loss includes appearance, against a
#: render of the target geometry (kind ``render``) only the change of shape.
KIND_METRICS = ("image_l1", "image_l1_floor")
TARGET_KINDS = ("photo", "render")

#: Percentages in summary.csv: name -> the rows it counts (standable by each verdict, the
#: rows where the support-polygon and rigid-body verdicts agree, and the rows that stand
#: beyond the margin's tolerance or lie within it: ``stand_verdict``).
PERCENTAGES = {"standable_pct": lambda ok: ok["standable"].astype(bool),
               "stands_pct": lambda ok: ok["stand_verdict"] == "stands",
               "marginal_pct": lambda ok: ok["stand_verdict"] == "marginal",
               "standable_dynamic_pct": lambda ok: ok["standable_dynamic"].astype(bool),
               "standable_both_pct": lambda ok: (ok["standable"].astype(bool)
                                                 & ok["standable_dynamic"].astype(bool)),
               "stand_agreement_pct": lambda ok: (ok["standable"].astype(bool)
                                                  == ok["standable_dynamic"].astype(bool))}

#: The optimize stage's statuses (physcomp.inverse: docs/physics.md, "Status and figures"),
#: counted per method in summary.csv (``n_<status>`` on the ours rows).
OPTIMIZE_STATUSES = ("converged", "off_goal", "thin", "stalled", "budget", "dropped",
                     "cannot_stand")

#: Table-1 columns of summary.md / summary.tex, the paper's layout kept compact (mask IoU,
#: fracture AUC, margins and the status counts are in summary.csv):
#: (Markdown header, LaTeX header, summary.csv column(s), number format).
TABLE_COLUMNS = (
    ("#CC ↓ / dropped vol.", r"\#CC $\downarrow$ / dropped vol.",
     ("n_components", "dropped_volume_fraction"), "{:.2f}"),
    ("Mean stress (kPa) ↓ tets / vol.-weighted",
     r"Mean stress (kPa) $\downarrow$ tets / vol.-weighted",
     ("mean_von_mises_kpa", "vw_mean_von_mises_kpa"), "{:.3f}"),
    ("Standable (%) ↑ polygon / rigid", r"Standable (\%) $\uparrow$ polygon / rigid",
     ("standable_pct", "standable_dynamic_pct"), "{:.1f}"),
    ("Agree (%)", r"Agree (\%)", ("stand_agreement_pct",), "{:.1f}"),
    ("Beyond tol. (%) stands / marginal", r"Beyond tol.\ (\%) stands / marginal",
     ("stands_pct", "marginal_pct"), "{:.1f}"),
    ("Img. loss ↓ photo / render", r"Img.\ loss $\downarrow$ photo / render",
     ("image_l1_photo", "image_l1_render"), "{:.4f}"),
    ("Photo floor", "Photo floor", ("image_l1_floor_photo",), "{:.4f}"),
    ("Shapes photo / render", "Shapes photo / render", ("n_photo", "n_render"), "{}"),
    ("Tilt (deg)", "Tilt (deg)", ("tilt_deg",), "{:.2f}"),
    ("Change max (mm) / allowed", "Change max (mm) / allowed",
     ("change_max_mm", "change_allowed_mm"), "{:.2f}"),
    ("E taken (Pa)", "$E$ taken (Pa)", ("E_taken",), "{}"),
    ("Optimize status", "Optimize status", ("optimize_status_counts",), "{}"),
)

VARIANT_ORDER = ("baseline", "ours")
H5_FORMAT = "physcomp-metrics"
H5_VERSION = 2


@dataclass(eq=False)
class MetricsData:
    """Metrics rows and per-shape arrays: what every output file is made from."""

    frame: pd.DataFrame
    """One row per (shape, variant), columns METRIC_COLUMNS (None where empty)."""
    arrays: dict = field(default_factory=dict)
    """(shape_id, variant) -> {name: array} (see the module docstring)."""
    extra: dict = field(default_factory=dict)
    """(shape_id, variant) -> further scalars (vw-mean/max stress, timings, ...)."""
    targets: dict = field(default_factory=dict)
    """shape_id -> target image (H, W, 3) in [0, 1]."""
    provenance: dict = field(default_factory=dict)
    """shape_id -> the provenance of its numbers (pipelines.provenance: settings, inputs,
    versions, host)."""


def metrics_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows as a DataFrame with exactly METRIC_COLUMNS, Python values kept (object dtype)."""
    return pd.DataFrame([{c: row.get(c) for c in METRIC_COLUMNS} for row in rows],
                        columns=list(METRIC_COLUMNS), dtype=object)


def from_evaluations(evaluations) -> MetricsData:
    """MetricsData of pipelines.evaluate.ShapeEvaluation objects."""
    rows, data = [], MetricsData(frame=metrics_frame([]))
    for shape in evaluations:
        data.provenance[shape.shape_id] = shape.provenance
        if shape.target_image is not None:
            data.targets[shape.shape_id] = shape.target_image
        for v in shape.variants:
            rows.append(v.row)
            key = (shape.shape_id, v.row["variant"])
            data.arrays[key] = v.arrays
            data.extra[key] = v.extra
    data.frame = metrics_frame(rows)
    return data


def merge_metrics(parts: list[MetricsData]) -> MetricsData:
    """One MetricsData of several (shards); a shape id present twice is an error."""
    seen: set[str] = set()
    out = MetricsData(frame=metrics_frame([]))
    frames = []
    for part in parts:
        ids = set(part.frame["shape_id"])
        dup = seen & ids
        if dup:
            raise ConfigError(f"shape ids evaluated twice: {', '.join(sorted(dup))}")
        seen |= ids
        frames.append(part.frame)
        for name in ("arrays", "extra", "targets", "provenance"):
            getattr(out, name).update(getattr(part, name))
    if frames:
        out.frame = pd.concat(frames, ignore_index=True)
    return out


# --- metrics.h5 ---------------------------------------------------------------------------------

def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def _attr_value(value):
    """An HDF5 attribute value back as a plain Python value."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_metrics_h5(path: str | Path, data: MetricsData) -> None:
    """Write ``data`` to an HDF5 file (layout in the module docstring)."""
    # heavy (h5py): loaded when HDF5 is read or written
    import h5py

    with atomic_output(path) as tmp, h5py.File(tmp, "w", track_order=True) as f:
        f.attrs.update(format=H5_FORMAT, format_version=H5_VERSION, physcomp_version=__version__)
        for row in data.frame.to_dict("records"):
            sid, variant = row["shape_id"], row["variant"]
            shape = f[sid] if sid in f else f.create_group(sid, track_order=True)
            shape.attrs["method"] = row["method"]
            shape.attrs["provenance"] = json.dumps(data.provenance.get(sid, {}), sort_keys=True)
            if sid in data.targets and "target_image" not in shape:
                shape.create_dataset("target_image", data=_to_uint8(data.targets[sid]),
                                     compression="gzip", track_times=False)
            group = shape.create_group(variant)
            scalars = {k: v for k, v in {**row, **data.extra.get((sid, variant), {})}.items()
                       if v is not None}
            for key, value in scalars.items():
                group.attrs[key] = value
            for name, array in data.arrays.get((sid, variant), {}).items():
                array = _to_uint8(array) if name == "image" else np.asarray(array)
                group.create_dataset(name, data=array, track_times=False,
                                     compression="gzip" if array.size > 64 else None)


def read_metrics_h5(path: str | Path) -> MetricsData:
    """Read a metrics.h5 file back (images as float in [0, 1])."""
    # heavy (h5py): loaded when HDF5 is read or written
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(path, f"cannot read HDF5 file ({exc})") from None
    rows, data = [], MetricsData(frame=metrics_frame([]))
    with f:
        if f.attrs.get("format") != H5_FORMAT:
            raise InputError(path, f"not a physcomp metrics file (format attribute != {H5_FORMAT})")
        for sid, shape in f.items():
            data.provenance[sid] = json.loads(shape.attrs.get("provenance")
                                              or shape.attrs.get("settings", "{}"))
            if "target_image" in shape:
                data.targets[sid] = shape["target_image"][()] / 255.0
            for variant, group in shape.items():
                if not isinstance(group, h5py.Group):
                    continue
                attrs = {k: _attr_value(v) for k, v in group.attrs.items()}
                rows.append({c: attrs.get(c) for c in METRIC_COLUMNS})
                data.extra[(sid, variant)] = {k: v for k, v in attrs.items()
                                              if k not in METRIC_COLUMNS}
                data.arrays[(sid, variant)] = {
                    name: ds[()] / 255.0 if name == "image" else ds[()] for name, ds in group.items()}
    data.frame = metrics_frame(rows)
    return data


# --- CSV and the Table-1 summaries ----------------------------------------------------------------

def _write_csv(path: Path, frame: pd.DataFrame) -> None:
    write_text(path, frame.to_csv(index=False, na_rep=""))


def summary_table(frame: pd.DataFrame) -> pd.DataFrame:
    """summary.csv: one row per (method, variant): counts, mean and std of each metric.

    Statistics are paired: over the shapes of the method whose variants are all ``ok``
    (``n_paired``; ``n_unpaired`` ok rows left out because the other variant failed), so
    that baseline and ours are compared on the same shapes; std is the population std
    (ddof = 0, so one shape gives 0); ``standable_pct`` is the percentage of those rows that
    stand.  #CC is reported once per method (:data:`PER_METHOD`).  Methods keep their
    first-appearance order, baseline before ours.  Groups with no paired row have empty
    metrics; ``n_ok`` / ``n_collapsed`` / ``n_failed`` count the rows per status.
    """
    out = []
    methods = list(dict.fromkeys(frame["method"]))
    for method in methods:
        paired = _paired(frame[frame["method"] == method])
        for variant in VARIANT_ORDER:
            group = frame[(frame["method"] == method) & (frame["variant"] == variant)]
            if group.empty:
                continue
            ok = group[group["status"] == "ok"]
            both = ok[ok["shape_id"].isin(paired)]
            collapsed = int((group["status"] == "collapsed").sum())
            row = {"method": method, "variant": variant, "n_ok": len(ok),
                   "n_collapsed": collapsed, "n_failed": len(group) - len(ok) - collapsed,
                   "n_paired": len(both),
                   "n_unpaired": len(ok) - len(both)}
            for metric in SUMMARY_METRICS:
                values = _values(both, metric)
                unused = metric in PER_METHOD.get(variant, ())
                row[f"{metric}_mean"] = float(values.mean()) if len(values) and not unused else None
                row[f"{metric}_std"] = float(values.std()) if len(values) and not unused else None
            row.update(_per_kind(both))
            for name, counted in PERCENTAGES.items():
                row[name] = 100.0 * float(counted(both).mean()) if len(both) else None
            row.update(_millimetres(both))
            row.update(_taken(group, variant))
            out.append(row)
    columns = (["method", "variant", "n_ok", "n_collapsed", "n_failed", "n_paired", "n_unpaired"]
               + [f"{m}_{s}" for m in SUMMARY_METRICS for s in ("mean", "std")]
               + [f"{m}_{k}_{s}" for m in KIND_METRICS for k in TARGET_KINDS
                  for s in ("mean", "std")] + [f"n_{k}" for k in TARGET_KINDS] + list(PERCENTAGES)
               + ["change_max_mm", "change_allowed_mm"]
               + ["E_taken", "optimize_status_counts"] + [f"n_{s}" for s in OPTIMIZE_STATUSES])
    return pd.DataFrame(out, columns=columns, dtype=object)


def _paired(rows: pd.DataFrame) -> set:
    """The shape ids of one method's rows whose every variant is ok."""
    ok = rows.groupby("shape_id")["status"].apply(lambda s: bool((s == "ok").all()))
    return set(ok[ok].index)


def _values(rows: pd.DataFrame, metric: str) -> np.ndarray:
    """The metric's finite values over the rows (empty cells left out)."""
    values = pd.to_numeric(rows[metric], errors="coerce").astype(float).to_numpy()
    return values[np.isfinite(values)]


def _millimetres(rows: pd.DataFrame) -> dict:
    """The largest change over the rows and the smallest allowed, in mm (Table 1)."""
    change, allowed = _values(rows, "change_max_m"), _values(rows, "change_allowed_m")
    return {"change_max_mm": 1e3 * float(change.max()) if len(change) else None,
            "change_allowed_mm": 1e3 * float(allowed.min()) if len(allowed) else None}


def _per_kind(paired: pd.DataFrame) -> dict:
    """Mean and std of each of KIND_METRICS over the paired rows of each target kind, and the
    count of those rows (``n_<kind>``)."""
    row = {}
    for kind in TARGET_KINDS:
        rows = paired[paired["target_kind"] == kind]
        row[f"n_{kind}"] = len(rows)
        for metric in KIND_METRICS:
            values = _values(rows, metric)
            row[f"{metric}_{kind}_mean"] = float(values.mean()) if len(values) else None
            row[f"{metric}_{kind}_std"] = float(values.std()) if len(values) else None
    return row


def _counts(values) -> str:
    """'a (2), b (1)' of the non-empty values, in order of first appearance."""
    values = [v for v in values if v is not None and v != ""]
    return ", ".join(f"{v} ({values.count(v)})" for v in dict.fromkeys(values))


def _taken(group: pd.DataFrame, variant: str) -> dict:
    """The E the group's shapes took (every row that records one, failed ones too) and, for
    ours, the count of each optimize status (every row whose optimize stage succeeded)."""
    out = {"E_taken": _counts([f"{float(e):.0e}" for e in group["E"] if e is not None])}
    statuses = list(group["optimize_status"])
    out["optimize_status_counts"] = _counts(statuses) if variant == "ours" else ""
    for status in OPTIMIZE_STATUSES:
        out[f"n_{status}"] = statuses.count(status) if variant == "ours" else None
    return out


def _cell(row: dict, columns: tuple[str, ...], fmt: str, pm: str) -> str:
    """One table cell: a mean ± std, a percentage, or several joined by ' / '."""
    if len(columns) > 1:
        return " / ".join(_cell(row, (c,), fmt, pm) or "-" for c in columns)
    (metric,) = columns
    if metric in row:           # a percentage or a text column
        value = row[metric]
        return "" if value is None else fmt.format(value)
    mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
    return "" if mean is None else f"{fmt.format(mean)}{pm}{fmt.format(std)}"


#: Header of Table 1 in Markdown and HTML (:func:`table1`).
TABLE1_HEADER = ("Method", "Variant", *(h for h, _, _, _ in TABLE_COLUMNS),
                 "Shapes ok/collapsed/failed (paired)")


def table1(summary: pd.DataFrame) -> list[list[str]]:
    """The cells of Table 1, one list per summary row in TABLE1_HEADER's order (mean ± std;
    the method named on its first row only)."""
    out, previous = [], None
    for row in summary.to_dict("records"):
        out.append([row["method"] if row["method"] != previous else "", row["variant"],
                    *(_cell(row, c, fmt, " ± ") for _, _, c, fmt in TABLE_COLUMNS),
                    f"{row['n_ok']}/{row['n_collapsed']}/{row['n_failed']} ({row['n_paired']})"])
        previous = row["method"]
    return out


def summary_markdown(summary: pd.DataFrame) -> str:
    """The paper's Table 1 as a Markdown table (mean ± std; methods as rows, variants paired)."""
    lines = ["| " + " | ".join(TABLE1_HEADER) + " |", "|" + "---|" * len(TABLE1_HEADER)]
    lines += ["| " + " | ".join(cells) + " |" for cells in table1(summary)]
    return "\n".join(lines) + "\n"


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#",
        "$": r"\$", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}


def _tex_escape(text: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in str(text))


def summary_latex(summary: pd.DataFrame) -> str:
    """The paper's Table 1 as a LaTeX (booktabs) tabular."""
    heads = [tex for _, tex, _, _ in TABLE_COLUMNS]
    lines = [r"\begin{tabular}{ll" + "c" * len(heads) + "}", r"\toprule",
             " & ".join(["Method", "Variant", *heads]) + r" \\", r"\midrule"]
    previous = None
    for row in summary.to_dict("records"):
        if previous is not None and row["method"] != previous:
            lines.append(r"\midrule")
        cells = [_tex_escape(row["method"]) if row["method"] != previous else "",
                 _tex_escape(row["variant"]),
                 *(_tex_escape(_cell(row, c, fmt, " ± ")).replace(" ± ", r" $\pm$ ")
                   for _, _, c, fmt in TABLE_COLUMNS)]
        previous = row["method"]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


# --- fracture curves (Figure 3) and pictures ----------------------------------------------------

def fracture_curves_frame(data: MetricsData) -> pd.DataFrame:
    """fracture_curves.csv: per method, variant and threshold, the mean fracture rate over
    the ok shapes (long format: method, variant, threshold_kpa, fracture_rate, n_shapes)."""
    out = []
    ok = data.frame[data.frame["status"] == "ok"]
    for (method, variant), group in ok.groupby(["method", "variant"], sort=False):
        arrays = [data.arrays[(sid, variant)] for sid in group["shape_id"]]
        thresholds = arrays[0]["fracture_thresholds_kpa"]
        if any(not np.array_equal(a["fracture_thresholds_kpa"], thresholds) for a in arrays):
            raise ConfigError(f"{method}/{variant}: shapes were evaluated on different fracture "
                              "thresholds (evaluate.fracture_*): report them separately")
        mean = np.mean([a["fracture_rate"] for a in arrays], axis=0)
        out += [{"method": method, "variant": variant, "threshold_kpa": float(t),
                 "fracture_rate": float(r), "n_shapes": len(arrays)} for t, r in zip(thresholds, mean)]
    return pd.DataFrame(out, columns=["method", "variant", "threshold_kpa", "fracture_rate",
                                      "n_shapes"])


def plot_fracture_curves(curves: pd.DataFrame, path: str | Path,
                         methods: list[str] | None = None) -> None:
    """fracture_curves.png: one panel per method, baseline and ours (the paper's Figure 3).

    methods: the panels in order (default: those in ``curves``); a method without an ok
    shape gets an empty panel saying so.
    """
    # heavy (matplotlib): loaded for plots only
    import matplotlib

    matplotlib.use("Agg")
    # heavy (matplotlib): loaded for plots only
    import matplotlib.pyplot as plt

    methods = methods or list(dict.fromkeys(curves["method"])) or ["(no ok shapes)"]
    ncols = min(len(methods), 3)
    nrows = -(-len(methods) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 3.0 * nrows), squeeze=False,
                             sharey=True)
    styles = {"baseline": dict(color="tab:gray", ls="--"), "ours": dict(color="tab:blue", ls="-")}
    span = ((curves["threshold_kpa"].min(), curves["threshold_kpa"].max()) if len(curves)
            else (0.0, 1.0))
    for ax in axes.ravel()[len(methods):]:
        ax.axis("off")
    for ax, method in zip(axes.ravel(), methods):
        for variant in VARIANT_ORDER:
            c = curves[(curves["method"] == method) & (curves["variant"] == variant)]
            if len(c):
                ax.plot(c["threshold_kpa"], c["fracture_rate"], label=variant, **styles[variant])
        if not ax.lines:
            ax.text(0.5, 0.5, "no evaluated shape", ha="center", va="center",
                    transform=ax.transAxes)
        ax.set_title(method)
        ax.set_xlabel("stress threshold (kPa)")
        ax.set_xlim(*span)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("fracture rate")
    for ax in axes.ravel():
        if ax.lines:
            ax.legend()
            break
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_side_by_side(path: str | Path, shape_id: str, target: np.ndarray | None,
                      variants: dict) -> None:
    """A PNG of the target image and each variant's static image, titled with its image L1.

    variants: variant -> (image (H, W, 3) or None, title suffix or, without an image, the
    error to show in its place).
    """
    # heavy (matplotlib): loaded for plots only
    import matplotlib

    matplotlib.use("Agg")
    # heavy (matplotlib): loaded for plots only
    import matplotlib.pyplot as plt

    panels = [("target", target, "not available")] + [
        (f"{v} static" + (text if img is not None else " (failed)"), img, text)
        for v, (img, text) in variants.items()]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.5), squeeze=False)
    for ax, (title, image, text) in zip(axes[0], panels):
        if image is not None:
            ax.imshow(np.clip(image, 0, 1), interpolation="nearest")
        else:
            ax.text(0.5, 0.5, textwrap.fill(text or "not available", 34), ha="center",
                    va="center", fontsize=7, transform=ax.transAxes)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(shape_id, fontsize=10)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def write_outputs(out_dir: str | Path, data: MetricsData, *, h5: bool = True) -> dict:
    """Write every evaluate output into out_dir; returns {name: path} of what was written.

    metrics.h5 (when ``h5``), metrics.csv, summary.csv/.md/.tex, fracture_curves.csv/.png,
    images/<shape_id>.png (target | baseline static | ours static) and the same pictures one
    by one (:func:`write_pictures`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    if h5:
        write_metrics_h5(out / "metrics.h5", data)
        written["metrics.h5"] = out / "metrics.h5"
    _write_csv(out / "metrics.csv", data.frame)
    summary = summary_table(data.frame)
    _write_csv(out / "summary.csv", summary)
    write_text(out / "summary.md", summary_markdown(summary))
    write_text(out / "summary.tex", summary_latex(summary))
    curves = fracture_curves_frame(data)
    _write_csv(out / "fracture_curves.csv", curves)
    plot_fracture_curves(curves, out / "fracture_curves.png",
                         methods=list(dict.fromkeys(data.frame["method"])))
    written.update({n: out / n for n in ("metrics.csv", "summary.csv", "summary.md", "summary.tex",
                                         "fracture_curves.csv", "fracture_curves.png")})
    for sid in dict.fromkeys(data.frame["shape_id"]):
        rows = data.frame[data.frame["shape_id"] == sid].set_index("variant")
        panels = {}
        for variant in rows.index:
            row = rows.loc[variant]
            image = data.arrays.get((sid, variant), {}).get("image")
            ok = row["status"] == "ok"
            iou = "" if row.get("mask_iou") is None else f", IoU {row['mask_iou']:.3f}"
            panels[variant] = (image if ok else None,
                               f" (L1 {row['image_l1']:.4f}{iou})" if ok else row["error"])
        plot_side_by_side(out / "images" / f"{sid}.png", sid, data.targets.get(sid), panels)
        written[f"images/{sid}.png"] = out / "images" / f"{sid}.png"
        written.update(write_pictures(out, sid, data))
    return written


def picture_name(shape_id: str, picture: str) -> str:
    """The relative path of one picture of a shape (``target`` or a variant) in the outputs."""
    return f"images/{shape_id}/{picture}.png"


def write_pictures(out: Path, shape_id: str, data: MetricsData) -> dict:
    """images/<shape_id>/target.png and <variant>.png (the ok variants' static images), each
    the image the metrics were computed on (uint8 PNG); returns {name: path}."""
    # heavy (Pillow): imported where a picture is written
    from PIL import Image

    pictures = {"target": data.targets.get(shape_id)}
    rows = data.frame[(data.frame["shape_id"] == shape_id) & (data.frame["status"] == "ok")]
    for variant in rows["variant"]:
        pictures[variant] = data.arrays.get((shape_id, variant), {}).get("image")
    written = {}
    for picture, image in pictures.items():
        if image is None:
            continue
        name = picture_name(shape_id, picture)
        with atomic_output(out / name) as tmp:
            Image.fromarray(_to_uint8(image)).save(tmp, format="PNG")
        written[name] = out / name
    return written
