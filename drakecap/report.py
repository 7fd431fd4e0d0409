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
import textwrap
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")                      # files only: no display here
import matplotlib.pyplot as plt  # noqa: E402

from drakecap.constants import GRAVITY  # noqa: E402
from drakecap.io.layout import REPORT_PAGE, ProcessFolder  # noqa: E402
from drakecap.io.opensim_files import TimeSeries, read_storage  # noqa: E402
from drakecap.io.outputs import write_text  # noqa: E402
from drakecap.models.muscle_model import MUSCLE_GROUPS, group_forces  # noqa: E402
from drakecap.quality import current_stages, unseen_spans  # noqa: E402

@dataclass(frozen=True)
class Panel:
    """One plot of a quantity for both legs: `column` names its .mot/.sto column with {s} for
    the side; `sign` turns it to the convention its `title` states."""

    title: str
    column: str
    sign: float = 1.0


# Angles as the model's coordinates have them (OpenSim's signs).
ANGLES = (Panel("hip flexion (+) / extension (-)", "hip_flexion_{s}"),
          Panel("knee flexion (+)", "knee_angle_{s}"),
          Panel("ankle dorsiflexion (+) / plantarflexion (-)", "ankle_angle_{s}"))
# Net internal moments, extensors positive as gait laboratories plot them (Winter): the
# model's coordinates flex the hip and knee and dorsiflex the ankle, so all three turn round.
MOMENTS = (Panel("hip extension (+) / flexion (-) moment", "hip_flexion_{s}_moment", -1.0),
           Panel("knee extension (+) / flexion (-) moment", "knee_angle_{s}_moment", -1.0),
           Panel("ankle plantarflexion (+) / dorsiflexion (-) moment", "ankle_angle_{s}_moment", -1.0))
VERTICAL_GRF = (Panel("vertical ground reaction force", "ground_force_{s}_vy"),)
PLOT_DPI = 100
PAGE_WIDTH_IN = 10.4             # the page's 1100 px less its margins, at PLOT_DPI: nothing cut at 1280 px


def write_report(out_dir, summary: dict) -> Path:
    out = ProcessFolder(out_dir)
    sections = [f"<h1>drakecap: {html.escape(Path(summary['inputs']['video']).name)}</h1>",
                _table("Inputs", {k: v for k, v in summary["inputs"].items() if v is not None}),
                _table("Activity", {summary["activity"]["name"]: summary["activity"]["evidence"]})]
    flags = summary.get("flags", [])
    sections.append("<h2>Quality flags</h2>" + (
        "<table><tr><th>flag</th><th>found</th><th>what it means</th></tr>" + "".join(
            f"<tr><th class='flag'>{html.escape(f['flag'])}</th><td>"
            f"{html.escape(_plain({k: v for k, v in f.items() if k not in ('flag', 'meaning')}))}</td>"
            f"<td class='note'>{html.escape(f.get('meaning', ''))}</td></tr>" for f in flags)
        + "</table>" if flags else "<p>none</p>"))
    if summary.get("cameras"):
        cameras = summary["cameras"]
        sections.append(_table(f"Cameras ({len(cameras['views'])}, refined together)", {
            **{f"view {k}: {view['camera']}": f"reprojection {view['reprojection_px']:.1f} px, offset "
               f"{offset:+.3f} s, {view['keypoints_dropped_as_outliers']} keypoints dropped as outliers"
               + (f", {view['against_the_others_px']:.1f} px from the other views (median)"
                  if view.get("against_the_others_px") is not None else "")
               for k, (view, offset) in enumerate(zip(cameras["views"], cameras["offsets_s"]), 1)},
            "synchronised": cameras["synchronised"],
            "a limb seen by fewer than two views (s)": _plain(cameras["limb_in_fewer_than_two_views_s"]) or "never"}))
    if summary.get("outcomes"):
        sections.append(_table("Outcomes", _rows(summary["outcomes"])))
    if summary.get("repetitions"):
        sections.append(_table("Repetitions (the first is plotted and replayed)", {
            f"{_plain(row['window_s'])} s": _plain(row.get("outcomes", row.get("error")))
            for row in summary["repetitions"]}))
    sections.append(_table("Stages (s)", {k: v.get("wall_time_s", v.get("skipped", v.get("error", "")))
                                          for k, v in summary["stages"].items()}))
    # Only this run's stages: a run stopped by --to leaves an earlier run's later ones in place.
    current = current_stages(summary)
    simulated = "dynamics" in current and out.grf.is_file()
    window = summary.get("dynamics_window_s") if simulated else None
    # Where the person was not seen, the kinematics are held or interpolated, not measured:
    # shaded and left out of every plot.
    unseen = unseen_spans(out.keypoints) if "keypoints" in current and out.keypoints.is_file() else []
    if "ik" in current and out.kinematics.is_file():
        # The whole clip's IK; .mot angles are in degrees, as OpenSim writes them.
        title = "Joint angles (deg), the whole clip" + (", the simulated window shaded" if window else "")
        sections.append(_figure(title, read_storage(out.kinematics), ANGLES, "deg", window=window, unseen=unseen))
    if simulated:
        weight = summary["inputs"]["mass_kg"] * GRAVITY
        sections.append(_figure("Vertical ground reaction force (% body weight), the simulated window",
                                read_storage(out.grf), VERTICAL_GRF, "% body weight", scale=100.0 / weight,
                                unseen=unseen))
    if "dynamics" in current and out.moments.is_file():
        # In %BW*ht, as the clinical outcomes are (Nm / (body weight x height) x 100).
        mass, height = summary["inputs"]["mass_kg"], summary["inputs"].get("height_m")
        unit, scale = ("%BW*ht", 100.0 / (mass * GRAVITY * height)) if height else ("Nm", 1.0)
        sections.append(_figure(f"Joint moments ({unit}), internal, extensors positive", read_storage(out.moments),
                                MOMENTS, unit, scale=scale, unseen=unseen))
    sections += _muscle_sections(out, summary)
    linked = []
    if "keypoints" in current and out.overlay.is_file():
        video = out.overlay.relative_to(out.root).as_posix()
        sections.append(f"<h2>Video</h2><video controls width='480' src='{video}'></video>")
        linked.append(video)
    if "ik" in current and out.replay.is_file():
        sections.append(f"<h2>3D replay</h2><iframe src='{out.replay.name}' width='100%' height='600'></iframe>")
        linked.append(out.replay.name)
    if linked:
        sections.append(f"<p class='note'>The video and the replay are this folder's own files "
                        f"({', '.join(linked)}): send the folder, not this page alone.</p>")
    return _write_page(out.report, "drakecap report", sections)


def _muscle_sections(out: ProcessFolder, summary: dict) -> list[str]:
    """The muscles' table (peak group forces, reserves), the groups' forces over time and a
    heat map of every muscle's activation."""
    forces, activations = out.muscle_forces, out.activations
    if not (forces.is_file() and activations.is_file() and summary.get("muscles")):
        return []
    muscles = summary["muscles"]
    peaks = muscles["peak_forces_bw"]
    rows = "".join(f"<tr><th>{html.escape(group.replace('_', ' '))}</th>"
                   + "".join(f"<td>{_plain(peaks.get(f'{group}_{side}'))}</td>" for side in "rl") + "</tr>"
                   for group in MUSCLE_GROUPS)
    sections = ["<h2>Muscles (the first window)</h2><table><tr><th>peak force (body weights)</th>"
                f"<th>right</th><th>left</th></tr>{rows}<tr><th>reserves (share of the joint moments)</th>"
                f"<td colspan='2'>{_plain(muscles['reserves_share'])}</td></tr></table>"]
    series = read_storage(forces)
    groups = group_forces(series.labels, series.values)
    weight = summary["inputs"]["mass_kg"] * GRAVITY
    sections.append(_figure("Muscle group forces (body weights), the simulated window",
                            TimeSeries(series.time, list(groups), np.column_stack(list(groups.values()))),
                            tuple(Panel(group.replace("_", " "), f"{group}_{{s}}") for group in MUSCLE_GROUPS),
                            "body weights", scale=1.0 / weight))
    # Each side a panel, the muscles named once: 40 rows a panel stay readable.
    series = read_storage(activations)
    names = sorted({label[:-2] for label in series.labels if label[-2:] in ("_r", "_l")})
    sides = {side: [series.labels.index(f"{name}_{side}") for name in names] for side in "rl"}
    figure, axes = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 0.16 * len(names) + 1.4), sharey=True,
                                layout="constrained")
    for axis, (side, columns) in zip(axes, sides.items()):
        image = axis.imshow(series.values[:, columns].T, aspect="auto", cmap="magma", vmin=0.0, vmax=1.0,
                            interpolation="nearest",
                            extent=(series.time[0], series.time[-1], len(columns) - 0.5, -0.5))
        axis.set_title({"r": "right leg", "l": "left leg"}[side], fontsize=10)
        axis.set_xlabel("time (s)")
    axes[0].set_yticks(range(len(names)), names, fontsize=7)
    figure.colorbar(image, ax=list(axes), label="activation (0-1)", fraction=0.03)
    sections.append("<h2>Muscle activations</h2>" + _png(figure))
    return sections


def write_batch_report(out_dir, rows: list[dict]) -> Path:
    """OUT/batch_report.html: the cohort table (a row per video, linked to its report), and
    each outcome's distribution over the videos that have it (a strip plot, one point per video)."""
    out = Path(out_dir)
    # A column no video has a value for (kinetics in a kinematics-only study) is left out.
    columns = [column for column in dict.fromkeys(key for row in rows for key in row)
               if any(row.get(column) not in (None, "") for row in rows)]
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
            if column == "id" and (out / str(value) / REPORT_PAGE).is_file():
                text = f"<a href='{html.escape(str(value))}/{REPORT_PAGE}'>{text}</a>"
            cls = " class='flag'" if column == "status" and value not in ("done", "up to date") else ""
            cells.append(f"<td{cls}>{text}</td>")
        body += "<tr>" + "".join(cells) + "</tr>"
    sections.append(f"<h2>Videos</h2><div class='wide'><table><tr>{head}</tr>{body}</table></div>")
    return _write_page(out / "batch_report.html", "drakecap batch report", sections)


def _strips(title: str, rows: list[dict], columns: list[str]) -> str:
    """A strip plot per column: its values over the rows, jittered sideways, the median marked."""
    per_row = 4
    lines = (len(columns) + per_row - 1) // per_row
    figure, axes = plt.subplots(lines, per_row, figsize=(PAGE_WIDTH_IN, 2.6 * lines), squeeze=False)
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
            "body{font-family:sans-serif;max-width:1100px;margin:auto;padding:0 12px}"
            "td,th{padding:2px 8px;text-align:left;vertical-align:top}img{max-width:100%;height:auto}"
            ".flag{color:#b00}.note{color:#555}.wide{overflow-x:auto;font-size:85%}"
            ".wide th{max-width:8em;vertical-align:bottom}"
            "@media print{.wide{overflow:visible;font-size:60%}video,iframe{display:none}}"
            "</style></head><body>" + "\n".join(sections) + "</body></html>\n")
    return write_text(path, page)


def _png(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=PLOT_DPI)
    plt.close(figure)
    return f"<img src='data:image/png;base64,{base64.b64encode(buffer.getvalue()).decode()}'>"


UNITS = {"knee_adduction_moment_pct_bw_ht": "knee adduction moment (%BW*ht)",
         "knee_extension_moment_mean_Nm": "mean knee extension moment over the rise (Nm)",
         "rising_phase_s": "rising phase (s)"}


SUFFIXES = {"_pct_bw_ht": " (%BW*ht)", "_bw_per_s": " (BW/s)", "_m_per_s": " (m/s)", "_pct": " (%)", "_nm_per_kg": " (Nm/kg)", "_bw": " (BW)", "_nm": " (Nm)", "_deg": " (deg)",
            "_s": " (s)", "_m": " (m)", "_kg": " (kg)", "_px": " (px)", "_N": " (N)", "_Nm": " (Nm)"}


def _label(key: str) -> str:
    """summary.json's key as a heading: 'stance_s' -> 'stance (s)'."""
    for suffix, unit in SUFFIXES.items():
        if key.endswith(suffix):
            return key[:-len(suffix)].replace("_", " ") + unit
    return key.replace("_", " ")


def _plain(value) -> str:
    """A value for a table: numbers to 3 significant digits, nested values as 'key: value'."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "-"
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


def _figure(title: str, series, panels: tuple[Panel, ...], unit: str, scale: float = 1.0, window=None,
            unseen=()) -> str:
    """`title` and the plots of `panels` (see `plot`), "" where the series has none of them."""
    figure = plot(series, panels, unit, scale, window, unseen)
    return "" if figure is None else f"<h2>{html.escape(title)}</h2>" + _png(figure)


def plot(series, panels: tuple[Panel, ...], unit: str, scale: float = 1.0, window=None, unseen=()):
    """One plot per panel (three to a row), right and left legs together, each titled in words
    with its unit; a panel whose columns the series lacks is left out (None: all). `window`
    (start, end) s shaded grey; `unseen`: [start, end] s spans without the person, hatched
    and not drawn."""
    shown = [panel for panel in panels if any(panel.column.format(s=side) in series.labels for side in "rl")]
    if not shown:
        return None
    per_row = min(len(shown), 3)
    lines = (len(shown) + per_row - 1) // per_row
    figure, axes = plt.subplots(lines, per_row, figsize=(PAGE_WIDTH_IN * (0.4 + 0.3 * (per_row - 1)),
                                                         3.0 * lines + 0.4), squeeze=False, layout="constrained")
    for axis in list(axes.flat)[len(shown):]:
        axis.set_visible(False)
    hidden = np.zeros(len(series.time), bool)
    for start, end in unseen:
        hidden |= (series.time >= start) & (series.time <= end)
    for axis, panel in zip(axes.flat, shown):
        for side in "rl":
            column = panel.column.format(s=side)
            if column in series.labels:
                values = np.where(hidden, np.nan, series.column(column) * scale * panel.sign)
                axis.plot(series.time, values, label={"r": "right", "l": "left"}[side],
                          color={"r": "tab:orange", "l": "tab:blue"}[side])
        if window:
            axis.axvspan(*window, color="0.9", zorder=0, label="simulated")
        for k, (start, end) in enumerate(unseen):
            if end > series.time[0] and start < series.time[-1]:
                axis.axvspan(max(start, series.time[0]), min(end, series.time[-1]), facecolor="none",
                             hatch="//", edgecolor="0.6", lw=0, zorder=0, label="person not seen" if k == 0 else None)
        axis.set_xlim(series.time[0], series.time[-1])
        axis.set_title(textwrap.fill(panel.title, 36), fontsize=10)
        axis.set_xlabel("time (s)")
        axis.set_ylabel(unit)
    # One legend for the figure, above the plots, where it hides no curve.
    handles, labels = axes.flat[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside upper center", ncols=len(labels), fontsize=8, frameon=False)
    return figure
