"""What `drakecap process` says of its results: quality flags (what should not be trusted
as it is) and the clinical outcomes, per window and per repetition."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drakecap.activities.base import Activity
from drakecap.activities.measures import STANCE_FORCE
from drakecap.constants import GRAVITY
from drakecap.filters import true_runs
from drakecap.io.layout import ProcessFolder
from drakecap.io.opensim_files import read_storage
from drakecap.models.muscle_model import MUSCLE_GROUPS
from drakecap.triangulation import OUTLIER_PX

# Quality flags: a result past one of these should not be trusted as it is.
MAX_REPROJECTION_PX = 15.0
MIN_USABLE_SHARE = 0.8
MAX_MARKER_RMS_M = 0.03
MAX_RESIDUAL_N = 1.0
# Averaged over a gait cycle or a repetition, the feet carry the body weight.
MEAN_GRF_BODY_WEIGHTS = (0.8, 1.2)
MAX_FLIGHT_S = 0.1              # both feet unloaded longer than this, where no flight is expected: a fault
MIN_UNSEEN_S = 0.2              # a stretch of frames without the person this long is said
# In swing a leg's joints move only the leg below them. Walking's swing peaks (Winter's gait
# data, fast walking included): hip flexion about 0.5 Nm/kg, hip adduction 0.2-0.3, knee 0.3;
# the bounds leave about half as much again above those.
MAX_SWING_MOMENT_NM_PER_KG = {"hip_flexion": 0.8, "hip_adduction": 0.5, "knee_angle": 0.5}
# Walking's first and second KAM peaks lie about 1.5-4.5 %BW*ht, in healthy and
# osteoarthritic knees alike (the OpenCap studies' force-plate values among them).
KAM_RANGE_PCT_BW_HT = (0.0, 5.0)

# What each flag means for a reader of the report, who has not read the docs.
MEANINGS = {
    "large reprojection error": "the refined body does not lie on the person's 2D landmarks: the "
    "camera's intrinsics, the height given or the landmarks themselves are off",
    "person unusable in many of the frames they are in view": "too few frames show the whole body well "
    "(cut off, too small, occluded): the kinematics between them are interpolated",
    "person not seen in part of the clip": "no landmarks in these stretches: the joint angles there are "
    "held or interpolated, not measured (shaded on the report's plots)",
    "a view disagrees with the others": "this camera's keypoints sit, at the median, this far from where "
    "two other cameras put them (BlazePose scatters by a few pixels), most often by the steady offset "
    "shown: its calibration (extrinsics, the image size it was made for) or its synchronisation is off, "
    "and the 3D is no better than the cameras agree; with three cameras a fault in one shows in all",
    "detector turned the person round: left and right put back": "BlazePose named the limbs after the "
    "wrong side in these frames and the refinement swapped them back: check the overlay video",
    "no foot contact found: feet unseen or always moving": "no frame has a foot at rest on the floor, so "
    "the floor's height and the contact phases are guesses",
    "IK marker error large": "the scaled model cannot follow the virtual markers closely: body "
    "proportions or the refined motion are implausible",
    "dynamics solver did not converge": "the tracking simulation stopped before it found a motion that "
    "obeys the equations of motion: its forces are not results",
    "pelvis residual force large": "the simulation needed a non-physical force on the pelvis: the "
    "forces and moments do not balance the motion",
    "implausible ground reaction force": "over a gait cycle or repetition the feet must carry the body "
    "weight on average; this mean is outside that range",
    "simulated body in flight": "both feet are off the ground for longer than this activity allows "
    "(walking, squats, rising): the contact or the vertical motion is off",
    "joint moment in swing implausible": "a joint of a leg in swing moves only the leg below it, which "
    "takes small moments; large ones come from a noisy or implausible swing in the kinematics",
    "knee adduction moment outside the physiological range": "walking's KAM peaks lie about 1.5-4.5 "
    "%BW*ht; outside this range the frontal plane of the kinematics (knee centre, foot placement) "
    "is the likelier cause than the knee",
    "muscle force implausible": "a muscle group's peak force is beyond what published estimates reach in "
    "this activity; it follows implausible joint moments",
    "muscles need reserves": "the muscles alone cannot produce these joint moments: reserve torques "
    "made up more than the limit's share of the peak moment, and those muscles' forces are too low",
    "muscle solve did not converge": "the muscle redundancy problem stopped early: the muscle forces "
    "are not results",
    "dynamics failed": "the tracking simulation stopped with an error: no kinetics",
    "muscles failed": "the muscle solve stopped with an error: no muscle forces",
}


def flag(name: str, **values) -> dict:
    """A quality flag: its name, what was found (values, limits), and what it means."""
    return {"flag": name, **values, "meaning": MEANINGS[name]}


def repetition_outcomes(out: ProcessFolder, windows: list[list[float]], muscles: bool = False) -> list[dict]:
    """Each repetition's window and outcomes (and its muscles' with `muscles`), or what became
    of it, from its reports."""
    rows = []
    for k, window in enumerate(windows, 1):
        report = out.window(k).dynamics_report
        row = {"window_s": window}
        if not report.exists():
            row["error"] = "no result (see the log)"
        else:
            dyn = json.loads(report.read_text())
            row.update({"outcomes": dyn.get("outcomes", {})} if dyn["solver"]["converged"]
                       else {"error": f"did not converge in {dyn['solver']['iterations']} iterations"})
        if muscles and "outcomes" in row:
            row["muscles"] = muscle_outcomes(out.window(k))
        rows.append(row)
    return rows


def muscle_outcomes(out: ProcessFolder) -> dict:
    """The main groups' peak forces (body weights) and the reserves' share of the joint
    moments, from the muscles' report ({} where there is none)."""
    report = out.muscles_report
    if not report.is_file():
        return {}
    data = json.loads(report.read_text())
    return {"peak_forces_bw": data["peak_forces_bw"], "reserves_share": data["reserves_share"]}


def muscle_flags(out: ProcessFolder, activity: Activity) -> list[dict]:
    """The muscles report's reserve flags, group forces past the activity's bound, and a flag
    for a solve that did not converge."""
    report = out.muscles_report
    if not report.is_file():
        return []
    data = json.loads(report.read_text())
    reserves = {f["coordinate"]: round(f["share"], 3) for f in data["flags"] if f["flag"] == "reserves"}
    flags = [flag("muscles need reserves", share_of_peak_moment=reserves, limit=data["reserve_flag"])] \
        if reserves else []
    bound = activity.max_muscle_group_bw
    strong = {group: round(peak, 2) for group, peak in data["peak_forces_bw"].items() if peak > bound}
    if strong:
        flags.append(flag("muscle force implausible", peak_bw=strong, limit_bw=bound))
    if not data["solver"].get("converged", True):
        flags.append(flag("muscle solve did not converge", qps=data["solver"]["qps"]))
    return flags


def unseen_spans(keypoints: Path, shortest_s: float = MIN_UNSEEN_S) -> list[list[float]]:
    """[start, end] s of the stretches of at least `shortest_s` where the keypoints file has
    no usable person (nobody in view, or not usable), on the video's clock."""
    from drakecap.io.keypoints_file import Keypoints

    kp = Keypoints.load(keypoints)
    step = float(np.median(np.diff(kp.times))) if len(kp.times) > 1 else 0.0
    spans = []
    for run in np.split(np.flatnonzero(~kp.usable), np.flatnonzero(np.diff(np.flatnonzero(~kp.usable)) > 1) + 1):
        if len(run) and kp.times[run[-1]] - kp.times[run[0]] + step >= shortest_s:
            spans.append([float(kp.times[run[0]]), float(kp.times[run[-1]] + step)])
    return spans


def camera_views(out: ProcessFolder) -> dict | None:
    """Several cameras: each view's reprojection error (px, mean), the offsets (s) that put
    them on one clock and how they were found, and the spans (s) where a limb's keypoint had
    fewer than two views; None for one camera (or no refinement yet)."""
    if not out.refine_report.is_file():
        return None
    report = json.loads(out.refine_report.read_text())
    if "views" not in report:
        return None
    errors = report["final"].get("reprojection_px_by_view", [])
    return {"views": [{"camera": view["camera"], "reprojection_px": error["mean"],
                       "keypoints_dropped_as_outliers": view["outlier_keypoints"],
                       "against_the_others_px": (view.get("against_the_others") or {}).get("median_px")}
                      for view, error in zip(report["views"], errors)],
            "offsets_s": report["sync"]["offsets_s"], "synchronised": report["sync"]["how"],
            "limb_in_fewer_than_two_views_s": report["frames_with_a_limb_in_fewer_than_two_views"]}


def current_stages(summary: dict) -> set[str]:
    """The stages whose folders hold this run's results (run, or up to date): a stage after
    --to keeps what an earlier run left, which this run's flags and pages must not show."""
    return {name for name, record in summary.get("stages", {}).items() if "signature" in record}


def quality_flags(out: ProcessFolder, current: set[str], mass: float, activity: Activity) -> list[dict]:
    """The flags of the stages in `current` (see current_stages) that apply to `activity`."""
    flags = []
    if "refine" not in current:
        return flags
    refine = json.loads(out.refine_report.read_text())
    error = refine["final"]["reprojection_px"]["mean"]
    if error > MAX_REPROJECTION_PX:
        flags.append(flag("large reprojection error", value_px=error, limit_px=MAX_REPROJECTION_PX))
    # Over the frames the person is in view: someone who walks through part of the clip is
    # not lost for the rest of it.
    keypoints = out.keypoints_report
    in_view = json.loads(keypoints.read_text())["person"].get("frames_in_view") if keypoints.is_file() else None
    share = refine["usable_frames"] / max(in_view or refine["frames"], 1)
    if share < MIN_USABLE_SHARE:
        flags.append(flag("person unusable in many of the frames they are in view", usable_share=round(share, 3),
                          frames_in_view=in_view or refine["frames"], limit=MIN_USABLE_SHARE))
    if out.keypoints.is_file():
        spans = unseen_spans(out.keypoints)
        if spans:
            flags.append(flag("person not seen in part of the clip", spans_s=[[round(a, 2), round(b, 2)]
                                                                             for a, b in spans],
                              limit_s=MIN_UNSEEN_S))
    for view in refine.get("views", []):
        agreement = view.get("against_the_others")
        if agreement and agreement["median_px"] > OUTLIER_PX:
            flags.append(flag("a view disagrees with the others", camera=view["camera"],
                              median_px=agreement["median_px"], offset_px=agreement["offset_px"],
                              limit_px=OUTLIER_PX))
    # Put back by the refinement, which takes the labelling of most frames as right: worth a
    # look at the overlay, where the detector's own labels are drawn.
    swapped = refine.get("sides_swapped_frames", {})
    if any(swapped.values()):
        flags.append(flag("detector turned the person round: left and right put back", frames=swapped))
    contacts = np.loadtxt(out.contacts, delimiter=",", skiprows=1)
    if contacts[:, 5:].sum() == 0:
        flags.append(flag("no foot contact found: feet unseen or always moving"))
    if "ik" not in current:
        return flags
    ik = json.loads(out.ik_report.read_text())
    rms = ik["marker_rms_m"]["mean"]
    if rms > MAX_MARKER_RMS_M:
        flags.append(flag("IK marker error large", value_m=rms, limit_m=MAX_MARKER_RMS_M))
    if "dynamics" in current and out.dynamics_report.exists():
        flags += _dynamics_flags(out, json.loads(out.dynamics_report.read_text()), mass, activity)
    return flags


def _dynamics_flags(out: ProcessFolder, dyn: dict, mass: float, activity: Activity) -> list[dict]:
    flags = []
    if not dyn["solver"]["converged"]:
        flags.append(flag("dynamics solver did not converge", iterations=dyn["solver"]["iterations"]))
    residual = dyn["pelvis_residual_max"]["force_N"]
    if residual > MAX_RESIDUAL_N:
        flags.append(flag("pelvis residual force large", value_N=residual, limit_N=MAX_RESIDUAL_N))
    kam = {f"{side} {peak.split('_')[0]}": round(value, 2)
           for side, peaks in dyn.get("outcomes", {}).get("knee_adduction_moment_pct_bw_ht", {}).items()
           for peak, value in (peaks or {}).items()
           if peak.endswith("_peak") and value is not None
           and not KAM_RANGE_PCT_BW_HT[0] <= value <= KAM_RANGE_PCT_BW_HT[1]}
    if kam:
        flags.append(flag("knee adduction moment outside the physiological range", peaks_pct_bw_ht=kam,
                          expected=list(KAM_RANGE_PCT_BW_HT)))
    if not out.grf.exists():
        return flags
    series = read_storage(out.grf)
    weight = mass * GRAVITY
    mean = float(np.mean(series.column("ground_force_r_vy") + series.column("ground_force_l_vy"))) / weight
    low, high = MEAN_GRF_BODY_WEIGHTS
    if activity.steady_load and not low <= mean <= high:
        flags.append(flag("implausible ground reaction force", mean_vertical_body_weights=round(mean, 3),
                          expected=[low, high]))
    airborne = _longest_run((series.column("ground_force_r_vy") < STANCE_FORCE)
                            & (series.column("ground_force_l_vy") < STANCE_FORCE), series.time)
    if airborne > MAX_FLIGHT_S and not activity.flight_expected:
        flags.append(flag("simulated body in flight", longest_s=round(airborne, 3), limit_s=MAX_FLIGHT_S))
    if out.moments.exists():
        swing = swing_moments(series, read_storage(out.moments), mass)
        large = {joint: value for joint, value in swing.items()
                 if value > MAX_SWING_MOMENT_NM_PER_KG[joint[:-2]]}
        if large:
            flags.append(flag("joint moment in swing implausible", peak_nm_per_kg=large,
                              limit_nm_per_kg={joint: MAX_SWING_MOMENT_NM_PER_KG[joint[:-2]] for joint in large}))
    return flags


def swing_moments(grf, moments, mass: float) -> dict:
    """The largest |moment| (Nm/kg) of each MAX_SWING_MOMENT_NM_PER_KG coordinate of each leg
    while that foot is off the floor ({} where no foot swings), from grf.mot and
    joint_moments.sto."""
    peaks = {}
    for side in ("r", "l"):
        off = np.interp(moments.time, grf.time, grf.column(f"ground_force_{side}_vy")) < STANCE_FORCE
        if _longest_run(off, moments.time) < MAX_FLIGHT_S:
            continue
        for joint in MAX_SWING_MOMENT_NM_PER_KG:
            column = f"{joint}_{side}_moment"
            if column in moments.labels:
                peaks[f"{joint}_{side}"] = round(float(np.abs(moments.column(column)[off]).max()) / mass, 2)
    return peaks


def _longest_run(mask: np.ndarray, time_s: np.ndarray) -> float:
    """Duration (s) of the longest stretch of True in `mask`."""
    return max((float(time_s[e - 1] - time_s[s]) for s, e in true_runs(mask)), default=0.0)


def outcomes(out: ProcessFolder, dynamics: bool) -> dict:
    if not (dynamics and out.dynamics_report.exists()):
        return {}
    return json.loads(out.dynamics_report.read_text()).get("outcomes", {})


# The joint ranges a cohort table shows: IK coordinates, per leg.
COHORT_RANGES = ("hip_flexion", "knee_angle", "ankle_angle")
# A jump's outcomes in a cohort table (where a folder has them), per leg where they are.
JUMP_COLUMNS = ("jump_height_flight_m", "jump_height_com_m", "contact_time_s", "flight_time_s",
                "reactive_strength_index_m_per_s", "landing_peak_vertical_grf_bw", "landing_loading_rate_bw_per_s",
                "landing_force_asymmetry_pct", "knee_flexion_initial_contact_deg", "knee_flexion_peak_deg",
                "knee_valgus_peak_deg", "knee_abduction_moment_peak_Nm")
UNIT_SUFFIXES = ("_bw_per_s", "_m_per_s", "_bw", "_deg", "_Nm", "_pct", "_m", "_s")


def _sided(name: str, side: str) -> str:
    """A per-leg column's name: the side before the unit ('knee_valgus_peak_r_deg')."""
    unit = next(s for s in UNIT_SUFFIXES if name.endswith(s))
    return f"{name[:-len(unit)]}_{side}{unit}"


def cohort_row(out: ProcessFolder) -> dict:
    """One processed folder's outcomes as flat, named columns (units in the names) for a
    cohort table; what the folder lacks is None. From summary.json (activity, flags, the
    activity's outcomes, the muscle groups' peak forces), dynamics/ (peaks of vertical GRF and
    knee extension moment) and ik/ (joint ranges over the clip)."""
    summary = json.loads(out.summary.read_text()) if out.summary.is_file() else {}
    row = {"activity": summary.get("activity", {}).get("name"),
           "flags": "; ".join(f["flag"] for f in summary.get("flags", [])) or None}
    found = summary.get("outcomes", {})
    for side in ("r", "l"):
        kam = found.get("knee_adduction_moment_pct_bw_ht", {}).get(side) or {}
        row[f"kam_first_peak_{side}_pct_bw_ht"] = kam.get("first_peak")
        row[f"kam_second_peak_{side}_pct_bw_ht"] = kam.get("second_peak")
    for side in ("r", "l"):
        row[f"knee_extension_moment_rise_mean_{side}_nm"] = (
            found.get("knee_extension_moment_mean_Nm") or {}).get(side)
    for name in JUMP_COLUMNS:
        value = found.get(name)
        if isinstance(value, dict):
            for side in ("r", "l"):
                row[_sided(name, side)] = value.get(side)
        elif name in found:
            row[name] = value
    mass = summary.get("inputs", {}).get("mass_kg")
    # Only where this run's summary has the dynamics' stamp: a run stopped before them (--to)
    # leaves an earlier run's files in place.
    current = bool(mass) and "signature" in summary.get("stages", {}).get("dynamics", {})
    grf = read_storage(out.grf) if current and out.grf.is_file() else None
    moments = read_storage(out.moments) if current and out.moments.is_file() else None
    for side in ("r", "l"):
        row[f"vertical_grf_peak_{side}_bw"] = (
            float(grf.column(f"ground_force_{side}_vy").max()) / (mass * GRAVITY) if grf is not None else None)
    for side in ("r", "l"):
        # The knee's extension moment is the negative of the knee_angle (flexion) coordinate's.
        row[f"knee_extension_moment_peak_{side}_nm_per_kg"] = (
            float(-moments.column(f"knee_angle_{side}_moment").min()) / mass if moments is not None else None)
    # The muscles' outcomes are in a summary only where this run's muscles stage ran or was current.
    muscles = summary.get("muscles") or {}
    for group in MUSCLE_GROUPS:
        for side in ("r", "l"):
            row[f"{group}_peak_{side}_bw"] = muscles.get("peak_forces_bw", {}).get(f"{group}_{side}")
    row["muscle_reserves_share"] = muscles.get("reserves_share")
    angles = read_storage(out.kinematics) if out.kinematics.is_file() else None
    for name in COHORT_RANGES:
        for side in ("r", "l"):
            column = f"{name}_{side}"
            row[f"{column}_range_deg"] = (float(np.ptp(angles.column(column)))
                                          if angles is not None and column in angles.labels else None)
    return row
