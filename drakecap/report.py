"""OUT/report.html: what a processed folder holds, for people to look at (and a batch's
OUT/batch_report.html: the cohort's).

Plots of the joint angles, the ground reaction forces and the joint moments over time,
the clinical outcomes and quality flags in tables, the overlay video, and the Meshcat
replay (viz.html) embedded. One HTML file beside its folder: the plots are inline
PNGs, the video and the replay are the folder's own files (the page says so).
"""

from __future__ import annotations

import base64
import html
import io
from collections import Counter
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")                      # files only: no display here
import matplotlib.pyplot as plt  # noqa: E402

from drakecap.constants import GRAVITY  # noqa: E402
from drakecap.io.opensim_files import TimeSeries, read_storage  # noqa: E402
from drakecap.io.outputs import write_text  # noqa: E402
from drakecap.models.muscle_model import MUSCLE_GROUPS, group_forces  # noqa: E402

ANGLES = ("hip_flexion", "knee_angle", "ankle_angle")
MOMENTS = ("hip_flexion_{s}_moment", "knee_angle_{s}_moment", "ankle_angle_{s}_moment")


def write_report(out_dir, summary: dict) -> Path:
    out = Path(out_dir)
    sections = [f"<h1>drakecap: {html.escape(Path(summary['inputs']['video']).name)}</h1>",
                _table("Inputs", {k: v for k, v in summary["inputs"].items() if v is not None}),
                _table("Activity", {summary["activity"]["name"]: summary["activity"]["evidence"]})]
    flags = summary.get("flags", [])
    sections.append("<h2>Quality flags</h2>" + (
        "<table>" + "".join(f"<tr><th class='flag'>{html.escape(f['flag'])}</th><td>"
                            f"{html.escape(_plain({k: v for k, v in f.items() if k != 'flag'}))}</td></tr>"
                            for f in flags) + "</table>" if flags else "<p>none</p>"))
    if summary.get("outcomes"):
        sections.append(_table("Outcomes", _rows(summary["outcomes"])))
    if summary.get("repetitions"):
        sections.append(_table("Repetitions (the first is plotted and replayed)", {
            f"{_plain(row['window_s'])} s": _plain(row.get("outcomes", row.get("error")))
            for row in summary["repetitions"]}))
    sections.append(_table("Stages (s)", {k: v.get("wall_time_s", v.get("skipped", v.get("error", "")))
                                          for k, v in summary["stages"].items()}))
    window = summary.get("dynamics_window_s") if (out / "dynamics" / "grf.mot").is_file() else None
    kinematics = out / "ik" / "kinematics.mot"
    if kinematics.is_file():
        # The whole clip's IK, the simulated window shaded; .mot angles are in degrees, as
        # OpenSim writes them: read as they are.
        title = "Joint angles (deg), the whole clip" + (", the simulated window shaded" if window else "")
        sections.append(_figure(title, read_storage(kinematics), ANGLES, window=window))
    grf = out / "dynamics" / "grf.mot"
    if grf.is_file():
        series = read_storage(grf)
        weight = summary["inputs"]["mass_kg"] * GRAVITY
        sections.append(_figure("Vertical ground reaction force (% body weight)", series,
                                ("ground_force_{s}_vy",), scale=100.0 / weight))
    moments = out / "dynamics" / "joint_moments.sto"
    if moments.is_file():
        sections.append(_figure("Joint moments (Nm)", read_storage(moments), MOMENTS))
    sections += _muscle_sections(out / "muscles", summary)
    linked = []
    if (out / "keypoints" / "overlay.webm").is_file():
        sections.append("<h2>Video</h2><video controls width='480' src='keypoints/overlay.webm'></video>")
        linked.append("keypoints/overlay.webm")
    if (out / "viz.html").is_file():
        sections.append("<h2>3D replay</h2><iframe src='viz.html' width='100%' height='600'></iframe>")
        linked.append("viz.html")
    if linked:
        sections.append(f"<p class='note'>The video and the replay are this folder's own files "
                        f"({', '.join(linked)}): send the folder, not this page alone.</p>")
    return _write_page(out / "report.html", "drakecap report", sections)


def _muscle_sections(folder: Path, summary: dict) -> list[str]:
    """The muscles' table (peak group forces, reserves), the groups' forces over time and a
    heat map of every muscle's activation."""
    forces, activations = folder / "muscle_forces.sto", folder / "activations.sto"
    if not (forces.is_file() and activations.is_file() and summary.get("muscles")):
        return []
    muscles = summary["muscles"]
    sections = [_table("Muscles (the first window)", {
        **{f"{_label(name)} peak (BW)": value for name, value in muscles["peak_forces_bw"].items()},
        "reserves (share of the joint moments)": muscles["reserves_share"]})]
    series = read_storage(forces)
    groups = group_forces(series.labels, series.values)
    weight = summary["inputs"]["mass_kg"] * GRAVITY
    sections.append(_figure("Muscle group forces (body weights)",
                            TimeSeries(series.time, list(groups), np.column_stack(list(groups.values()))),
                            list(MUSCLE_GROUPS), scale=1.0 / weight))
    series = read_storage(activations)
    figure, axis = plt.subplots(figsize=(10, 0.12 * len(series.labels) + 1.2))
    image = axis.imshow(series.values.T, aspect="auto", cmap="magma", vmin=0.0, vmax=1.0, interpolation="nearest",
                        extent=(series.time[0], series.time[-1], len(series.labels) - 0.5, -0.5))
    axis.set_yticks(range(len(series.labels)), series.labels, fontsize=6)
    axis.set_xlabel("time (s)")
    figure.colorbar(image, ax=axis, label="activation", fraction=0.03)
    figure.tight_layout()
    sections.append("<h2>Muscle activations</h2>" + _png(figure))
    return sections


def write_batch_report(out_dir, rows: list[dict]) -> Path:
    """OUT/batch_report.html: the cohort table (a row per video, linked to its report), and
    each outcome's distribution over the videos that have it (a strip plot, one point per video)."""
    out = Path(out_dir)
    columns = list(dict.fromkeys(key for row in rows for key in row))
    counts = Counter(row["status"] for row in rows)
    sections = [f"<h1>drakecap batch: {len(rows)} videos</h1>",
                "<p>" + html.escape(", ".join(f"{n} {status}" for status, n in counts.items())) + "</p>"]
    numeric = [c for c in columns if c not in ("wall_time_s", "attempts") and any(
        isinstance(row.get(c), float) for row in rows)]
    if numeric:
        sections.append(_strips("Outcomes over the cohort (one point per video)", rows, numeric))
    head = "".join(f"<th>{html.escape(_label(c))}</th>" for c in columns)
    body = ""
    for row in rows:
        cells = []
        for column in columns:
            value = row.get(column)
            text = html.escape(_plain(value) if value is not None else "")
            if column == "id" and (out / str(value) / "report.html").is_file():
                text = f"<a href='{html.escape(str(value))}/report.html'>{text}</a>"
            cls = " class='flag'" if column == "status" and value not in ("done", "up to date") else ""
            cells.append(f"<td{cls}>{text}</td>")
        body += "<tr>" + "".join(cells) + "</tr>"
    sections.append(f"<h2>Videos</h2><div style='overflow-x:auto'><table><tr>{head}</tr>{body}</table></div>")
    return _write_page(out / "batch_report.html", "drakecap batch report", sections)


def _strips(title: str, rows: list[dict], columns: list[str]) -> str:
    """A strip plot per column: its values over the rows, jittered sideways, the median marked."""
    per_row = 4
    lines = (len(columns) + per_row - 1) // per_row
    figure, axes = plt.subplots(lines, per_row, figsize=(3.2 * per_row, 2.6 * lines), squeeze=False)
    jitter = np.random.default_rng(0)
    for axis, column in zip(axes.flat, columns):
        values = np.array([row[column] for row in rows if isinstance(row.get(column), float)])
        axis.scatter(jitter.uniform(-0.15, 0.15, len(values)), values, s=14, alpha=0.7)
        axis.hlines(np.median(values), -0.3, 0.3, color="k")
        axis.set_xlim(-0.5, 0.5)
        axis.set_xticks([])
        axis.set_title(_label(column), fontsize=8)
    for axis in list(axes.flat)[len(columns):]:
        axis.set_visible(False)
    figure.tight_layout()
    return f"<h2>{html.escape(title)}</h2>" + _png(figure)


def _write_page(path: Path, title: str, sections: list[str]) -> Path:
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>"
            "body{font-family:sans-serif;max-width:1100px;margin:auto}td,th{padding:2px 8px;text-align:left}"
            ".flag{color:#b00}.note{color:#555}</style></head><body>" + "\n".join(sections) + "</body></html>\n")
    return write_text(path, page)


def _png(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90)
    plt.close(figure)
    return f"<img src='data:image/png;base64,{base64.b64encode(buffer.getvalue()).decode()}'>"


UNITS = {"knee_adduction_moment_pct_bw_ht": "knee adduction moment (%BW*ht)",
         "knee_extension_moment_mean_Nm": "mean knee extension moment over the rise (Nm)",
         "rising_phase_s": "rising phase (s)"}


SUFFIXES = {"_pct_bw_ht": " (%BW*ht)", "_nm_per_kg": " (Nm/kg)", "_bw": " (BW)", "_nm": " (Nm)", "_deg": " (deg)",
            "_s": " (s)", "_m": " (m)", "_kg": " (kg)", "_px": " (px)", "_N": " (N)", "_Nm": " (Nm)"}


def _label(key: str) -> str:
    """summary.json's key as a heading: 'stance_s' -> 'stance (s)'."""
    for suffix, unit in SUFFIXES.items():
        if key.endswith(suffix):
            return key[:-len(suffix)].replace("_", " ") + unit
    return key.replace("_", " ")


def _plain(value) -> str:
    """A value for a table: numbers to 3 significant digits, nested values as 'key: value'."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, (list, tuple)):
        if len(value) == 2 and all(isinstance(v, (int, float)) for v in value):
            return f"{_plain(value[0])}-{_plain(value[1])}"
        return ", ".join(_plain(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{_label(k)}: {_plain(v)}" for k, v in value.items())
    return str(value)


def _rows(outcomes: dict) -> dict:
    """Outcomes as table rows, one per quantity and leg, named with their units."""
    rows = {}
    for name, value in outcomes.items():
        label = UNITS.get(name, _label(name))
        if isinstance(value, dict) and all(side in ("r", "l") for side in value):
            for side, per_leg in value.items():
                rows[f"{label}, {'right' if side == 'r' else 'left'}"] = _plain(per_leg)
        else:
            rows[label] = _plain(value)
    return rows


def _table(title: str, rows: dict) -> str:
    body = "".join(f"<tr><th>{html.escape(_label(str(k)))}</th><td>{html.escape(_plain(v))}</td></tr>"
                   for k, v in rows.items())
    return f"<h2>{html.escape(title)}</h2><table>{body}</table>"


def _figure(title: str, series, names, scale: float = 1.0, window=None) -> str:
    """One panel per quantity (four to a row), right and left legs together; a quantity absent
    is left out; `window` (start, end) s shaded."""
    panels = []
    for name in names:
        columns = {side: (name.format(s=side) if "{s}" in name else f"{name}_{side}") for side in "rl"}
        if any(c in series.labels for c in columns.values()):
            panels.append((name.replace("_{s}", "").replace("_", " "), columns))
    if not panels:
        return ""
    per_row = min(len(panels), 4)
    lines = (len(panels) + per_row - 1) // per_row
    figure, axes = plt.subplots(lines, per_row, figsize=(4 * per_row, 3 * lines), squeeze=False)
    for axis in list(axes.flat)[len(panels):]:
        axis.set_visible(False)
    for axis, (label, columns) in zip(axes.flat, panels):
        for side, column in columns.items():
            if column in series.labels:
                values = series.column(column) * scale
                axis.plot(series.time, values, label={"r": "right", "l": "left"}[side],
                          color={"r": "tab:orange", "l": "tab:blue"}[side])
        if window:
            axis.axvspan(*window, color="0.9", zorder=0)
        axis.set_title(label)
        axis.set_xlabel("time (s)")
        axis.legend()
    figure.tight_layout()
    return f"<h2>{html.escape(title)}</h2>" + _png(figure)
