"""OUT/report.html: what a processed folder holds, for people to look at.

Plots of the joint angles, the ground reaction forces and the joint moments over time,
the clinical outcomes and quality flags in tables, the overlay video, and the Meshcat
replay (viz.html) embedded. One HTML file beside its folder: the plots are inline
PNGs, the video and the replay are the folder's own files.
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")                      # files only: no display here
import matplotlib.pyplot as plt  # noqa: E402

from drakecap.io.opensim_files import read_storage  # noqa: E402

ANGLES = ("hip_flexion", "knee_angle", "ankle_angle")
MOMENTS = ("hip_flexion_{s}_moment", "knee_angle_{s}_moment", "ankle_angle_{s}_moment")


def write_report(out_dir, summary: dict) -> Path:
    out = Path(out_dir)
    sections = [f"<h1>drakecap: {html.escape(Path(summary['inputs']['video']).name)}</h1>",
                _table("Inputs", {k: v for k, v in summary["inputs"].items() if v is not None}),
                _table("Activity", {summary["activity"]["name"]: summary["activity"]["evidence"]})]
    flags = summary.get("flags", [])
    sections.append("<h2>Quality flags</h2>" + (
        "<ul>" + "".join(f"<li class='flag'>{html.escape(json.dumps(f))}</li>" for f in flags) + "</ul>"
        if flags else "<p>none</p>"))
    if summary.get("outcomes"):
        sections.append(_table("Outcomes", {k: json.dumps(v) for k, v in summary["outcomes"].items()}))
    if summary.get("repetitions"):
        sections.append(_table("Repetitions (the first is plotted and replayed)", {
            "{:g}-{:g} s".format(*row["window_s"]): json.dumps(row.get("outcomes", row.get("error")))
            for row in summary["repetitions"]}))
    sections.append(_table("Stages (s)", {k: v.get("wall_time_s", v.get("skipped", v.get("error", "")))
                                          for k, v in summary["stages"].items()}))
    kinematics = out / "dynamics" / "kinematics_sim.mot"
    if not kinematics.is_file():
        kinematics = out / "ik" / "kinematics.mot"
    if kinematics.is_file():
        # .mot kinematics are in degrees, as OpenSim writes them; read as they are.
        sections.append(_figure("Joint angles (deg)", read_storage(kinematics), ANGLES))
    grf = out / "dynamics" / "grf.mot"
    if grf.is_file():
        series = read_storage(grf)
        weight = summary["inputs"]["mass_kg"] * 9.81
        sections.append(_figure("Vertical ground reaction force (% body weight)", series,
                                ("ground_force_{s}_vy",), scale=100.0 / weight))
    moments = out / "dynamics" / "joint_moments.sto"
    if moments.is_file():
        sections.append(_figure("Joint moments (Nm)", read_storage(moments), MOMENTS))
    if (out / "keypoints" / "overlay.webm").is_file():
        sections.append("<h2>Video</h2><video controls width='480' src='keypoints/overlay.webm'></video>")
    if (out / "viz.html").is_file():
        sections.append("<h2>3D replay</h2><iframe src='viz.html' width='100%' height='600'></iframe>")
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>drakecap report</title><style>"
            "body{font-family:sans-serif;max-width:1100px;margin:auto}td,th{padding:2px 8px;text-align:left}"
            ".flag{color:#b00}</style></head><body>" + "\n".join(sections) + "</body></html>\n")
    path = out / "report.html"
    partial = path.with_suffix(".part")
    partial.write_text(page)
    partial.replace(path)
    return path


def _table(title: str, rows: dict) -> str:
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
                   for k, v in rows.items())
    return f"<h2>{html.escape(title)}</h2><table>{body}</table>"


def _figure(title: str, series, names, scale: float = 1.0) -> str:
    """One panel per quantity, right and left legs together; a quantity absent is left out."""
    panels = []
    for name in names:
        columns = {side: (name.format(s=side) if "{s}" in name else f"{name}_{side}") for side in "rl"}
        if any(c in series.labels for c in columns.values()):
            panels.append((name.replace("_{s}", "").replace("_", " "), columns))
    if not panels:
        return ""
    figure, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3), squeeze=False)
    for axis, (label, columns) in zip(axes[0], panels):
        for side, column in columns.items():
            if column in series.labels:
                values = series.column(column) * scale
                axis.plot(series.time, values, label={"r": "right", "l": "left"}[side],
                          color={"r": "tab:orange", "l": "tab:blue"}[side])
        axis.set_title(label)
        axis.set_xlabel("time (s)")
        axis.legend()
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90)
    plt.close(figure)
    data = base64.b64encode(buffer.getvalue()).decode()
    return f"<h2>{html.escape(title)}</h2><img src='data:image/png;base64,{data}'>"
