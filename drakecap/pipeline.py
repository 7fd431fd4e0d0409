"""`drakecap process`: video -> keypoints -> refined body -> scaled model and IK -> dynamics.

Each stage writes its own folder under OUT/ (keypoints/, refine/, ik/, dynamics/), atomically,
and then a stamp (OUT/<stage>/stage.json) with what it was computed from; a re-run skips a
stage whose inputs, settings and drakecap version are unchanged, so a run resumes after a
failure or Ctrl-C from the first stage that did not finish. OUT/summary.json gathers the
inputs, versions, settings, timings, the activity and its evidence, the clinical outcomes and
the quality flags; OUT/viz.html is the Meshcat replay and OUT/report.html shows it all.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from drakecap import __version__
from drakecap.config import ACTIVITIES, STAGES
from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.io.opensim_files import read_storage
from drakecap.io.outputs import check_output_folder, write_json
from drakecap.solvers.scaling import check_subject

STAMP = "stage.json"
# Quality flags: a result past one of these should not be trusted as it is.
MAX_REPROJECTION_PX = 15.0
MIN_USABLE_SHARE = 0.8
MAX_MARKER_RMS_M = 0.03
MAX_RESIDUAL_N = 1.0
# Averaged over a gait cycle or a repetition, the feet carry the body weight.
MEAN_GRF_BODY_WEIGHTS = (0.8, 1.2)
FOOT_LOADED_N = 20.0            # N of vertical force: a foot on the floor
MAX_FLIGHT_S = 0.1              # both feet unloaded longer than this, in these activities: a fault
MAX_DYNAMICS_S = 3.0            # longest window simulated (s): a repetition fits
MIN_REPETITION_S = 0.5          # a squat or a rise takes longer than this
MAX_GAIT_CYCLE_S = 1.5          # a longer "cycle" means missed heel strikes: simulate this much
MIN_GAIT_CYCLE_S = 0.7          # heel strikes of one foot closer than this are one strike


def run_process(video, out_dir, *, height: float, mass: float, activity: str | None = None,
                calibration=None, device: str | None = None, person=None, dynamics: bool = True,
                first: str | None = None, last: str | None = None, force: bool = False,
                window: tuple[float, float] | None = None, progress: bool = True, log=print,
                threads: int | None = None) -> dict:
    """Runs the stages from `first` to `last` (default: all); returns the summary. `window`
    (s from the video's first frame) is what the dynamics simulates, else it is chosen."""
    from drakecap.keypoints import run_keypoints
    from drakecap.kinematics import run_ik
    from drakecap.refine import run_refine
    from drakecap.report import write_report
    from drakecap.simulation import run_dynamics
    from drakecap.viz import export_html

    if activity is not None and activity not in ACTIVITIES:
        raise DrakecapError(f"unknown activity {activity!r} (choose from {', '.join(ACTIVITIES)})")
    video, out = Path(video), Path(out_dir)
    if not video.is_file():
        raise DrakecapError(f"{video}: no such file")
    check_subject(mass, height)
    check_output_folder(out)
    if window is not None and not 0 <= window[0] < window[1]:
        raise DrakecapError(f"window {window[0]:g}-{window[1]:g} s: it must start at 0 s or later and end after it starts")
    stages = _selected(first, last, dynamics)
    stopped_before_dynamics = dynamics and "dynamics" not in stages
    dynamics = "dynamics" in stages
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        summary = {"inputs": {"video": str(video.resolve()), "height_m": height, "mass_kg": mass,
                              "calibration": str(calibration) if calibration else None, "device": device,
                              "activity": activity},
                   "versions": _versions(), "stages": {}, "flags": []}

        def stage(name, inputs: dict, run):
            folder = out / name
            signature = _signature(inputs)
            stamp = folder / STAMP
            if name not in stages:
                if STAGES.index(name) > STAGES.index(stages[-1]):
                    summary["stages"][name] = {"skipped": "after --to"}
                    return
                if not stamp.exists():
                    raise DrakecapError(f"stage {name} has not run in {out}: start from it (--from {name})")
                summary["stages"][name] = {**json.loads(stamp.read_text()), "skipped": "outside --from/--to"}
                return
            # --from asks for those stages again; otherwise an unchanged stage is skipped.
            if not (force or first) and stamp.exists() and json.loads(stamp.read_text())["signature"] == signature:
                summary["stages"][name] = {**json.loads(stamp.read_text()), "skipped": "inputs unchanged"}
                log(f"{name}: up to date, skipped")
                return
            stamp.unlink(missing_ok=True)
            # What an earlier run left is out of date: gone before the stage runs, so that a
            # failure leaves nothing stale to be taken for this run's results.
            if folder.exists():
                shutil.rmtree(folder)
            start = time.perf_counter()
            run(folder)
            record = {"signature": signature, "inputs": inputs, "wall_time_s": round(time.perf_counter() - start, 2)}
            write_json(stamp, record)
            summary["stages"][name] = record
            log(f"{name}: done in {record['wall_time_s']:.1f} s")

        stage("keypoints", {"video": _file_hash(video), "calibration": _file_hash(calibration),
                            "device": device, "person": person},
              lambda folder: run_keypoints(video, folder, calibration=calibration, device=device,
                                           person=person, overlay=True, progress=progress,
                                           threads=threads))
        keypoints = out / "keypoints"
        chosen, evidence = _activity(keypoints, activity)
        summary["activity"] = {"name": chosen, "evidence": evidence}
        log(f"activity: {chosen} ({evidence})")
        stage("refine", {"keypoints": _file_hash(keypoints / "keypoints.npz"),
                         "camera": _file_hash(keypoints / "camera.yaml"), "height": height,
                         "activity": chosen, "config": _config_hash(chosen)},
              lambda folder: run_refine(keypoints / "keypoints.npz", keypoints / "camera.yaml", height,
                                        folder, activity=chosen, progress=progress, threads=threads))
        refine = out / "refine"
        stage("ik", {"markers": _file_hash(refine / "markers.trc"), "static": _file_hash(refine / "static.trc"),
                     "mass": mass},
              lambda folder: run_ik(markers_path=refine / "markers.trc", static_path=refine / "static.trc",
                                    mass=mass, out_dir=folder, static_on_floor=True, quiet=not progress))
        ik = out / "ik"
        failure = None
        if dynamics:
            windows = [list(window)] if window is not None else _windows(refine, chosen)
            summary["dynamics_window_s"] = windows[0]

            def simulate(folder):
                # The first window's results are OUT/dynamics/ itself; further repetitions go beside
                # them, each on its own: one that fails leaves the others standing.
                for k, (start, end) in enumerate(windows, 1):
                    try:
                        run_dynamics(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"),
                                     activity=chosen, out_dir=folder if k == 1 else folder / f"repetition_{k}",
                                     start=start, end=end, quiet=not progress)
                    except DrakecapError:
                        if k == 1:
                            raise
                        log(f"dynamics: repetition {k} ({start:g}-{end:g} s) failed; see "
                            f"{folder / f'repetition_{k}'}")
                for stale in folder.glob("repetition_*"):               # from a run with more of them
                    if int(stale.name.split("_")[1]) > len(windows):
                        shutil.rmtree(stale)

            try:
                stage("dynamics", {"kinematics": _file_hash(ik / "kinematics.mot"), "activity": chosen,
                                   "windows": windows, "config": _config_hash(chosen)}, simulate)
            except DrakecapError as error:
                # The kinematics stand; the summary says what happened before the run reports failure.
                failure = error
                summary["stages"]["dynamics"] = {"error": str(error)}
            if len(windows) > 1:
                summary["repetitions"] = _repetition_outcomes(out / "dynamics", windows)
        if stopped_before_dynamics:
            summary["stages"]["dynamics"] = {"skipped": "after --to"}
        summary["flags"] = _flags(out, dynamics, mass)
        if failure is not None:
            summary["flags"].append({"flag": "dynamics failed", "error": str(failure)})
        summary["outcomes"] = _outcomes(out, dynamics and failure is None)
        write_json(out / "summary.json", summary)
        export_html(out, out / "viz.html")
        write_report(out, summary)
        log(f"report: {out / 'report.html'}")
        if failure is not None:
            raise DrakecapError(f"{failure} (kinematics are in {out / 'ik'}; see {out / 'summary.json'})")
        return summary
    except BaseException:
        # Nothing done (a video with nobody in it, say): no empty folder is left behind.
        if created and not any(out.iterdir()):
            out.rmdir()
        raise


def _selected(first, last, dynamics) -> list[str]:
    names = list(STAGES if dynamics else STAGES[:-1])
    for given in (first, last):
        if given is not None and given not in names:
            raise DrakecapError(f"unknown stage {given!r} (stages: {', '.join(names)})")
    a = names.index(first) if first else 0
    b = names.index(last) if last else len(names) - 1
    if a > b:
        raise DrakecapError(f"--from {first} comes after --to {last}")
    return names[a:b + 1]


def _file_hash(path) -> str | None:
    if path is None:
        return None
    path = Path(path)
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _config_hash(activity: str) -> str:
    from importlib import resources

    return hashlib.sha256((resources.files("drakecap.configs") / f"{activity}.yaml").read_bytes()).hexdigest()


def _signature(inputs: dict) -> str:
    return hashlib.sha256(json.dumps([__version__, inputs], sort_keys=True).encode()).hexdigest()


def _versions() -> dict:
    from importlib.metadata import version

    return {"drakecap": __version__, "python": platform.python_version(),
            **{name: version(name) for name in ("torch", "drake", "opencv-python-headless", "numpy")}}


def _activity(keypoints: Path, given: str | None) -> tuple[str, str]:
    """The activity, from the motion of BlazePose's hips and ankles unless the user named it.

    Measured in body heights, from the 2D landmarks (the camera is static): a walker's hips
    travel across the image while the ankles alternate; in squats and sit-to-stand the hips go
    down and up with the ankles still, and a seated phase (hips low, still) marks sit-to-stand.
    """
    if given is not None:
        return given, "given with --activity"
    from drakecap.io.keypoints_file import Keypoints

    kp = Keypoints.load(keypoints / "keypoints.npz")
    px = kp.pixels[kp.usable]
    if len(px) < 10:
        return "other", "too few usable frames to tell"
    size = np.median(kp.box[kp.usable, 3] - kp.box[kp.usable, 1])
    hips = px[:, 23:25, :2].mean(1) / size
    ankles = px[:, 27:29, :2].mean(1) / size
    travel = float(np.ptp(hips[:, 0]))
    ankle_travel = float(np.ptp(ankles[:, 0]))
    drop = float(np.ptp(hips[:, 1]))
    low = hips[:, 1] > hips[:, 1].min() + 0.7 * drop
    seated = float(low.mean())
    evidence = (f"hips travel {travel:.2f} and drop {drop:.2f} body heights, ankles travel "
                f"{ankle_travel:.2f}; hips low in {seated:.0%} of the frames")
    if travel > 0.8 and ankle_travel > 0.8:
        return "walking", evidence
    if drop > 0.15 and ankle_travel < 0.3:
        return ("sts" if seated > 0.3 else "squats"), evidence
    return "other", evidence


def _windows(refine: Path, activity: str) -> list[list[float]]:
    """Which parts of the trial to simulate: for walking, one gait cycle (right heel strike to
    the next, from the contact bouts; the left heel where the right never strikes); for squats
    and sit-to-stand every repetition (`repetitions`); otherwise the deepest one (the pelvis from
    its highest before its lowest point to its highest after); each at most MAX_GAIT_CYCLE_S
    and MAX_DYNAMICS_S."""
    refined = np.load(refine / "refined.npz")
    times = refined["times"] - refined["times"][0]
    if activity == "walking":
        contact = np.loadtxt(refine / "contacts.csv", delimiter=",", skiprows=1)
        for heel in (contact[:, 5], contact[:, 7]):              # right heel, else left heel
            strikes = times[np.nonzero(np.diff(heel) > 0)[0] + 1]
            # A heel bout that breaks for a few frames is no new step: the
            # cycle is the first pair of strikes a plausible stride apart.
            for i, first in enumerate(strikes):
                later = strikes[i + 1:]
                stride = later[(later - first >= MIN_GAIT_CYCLE_S) & (later - first <= MAX_GAIT_CYCLE_S)]
                if len(stride):
                    return [[round(float(first), 3), round(float(stride[0]), 3)]]
            if len(strikes):
                return [[round(float(strikes[0]), 3),
                         round(float(min(times[-1], strikes[0] + MAX_GAIT_CYCLE_S)), 3)]]
    pelvis = refined["root_position"][:, 2]
    if activity in ("squats", "sts"):
        # A sit-to-stand's repetition is its rise: seated, the chair (which the model lacks)
        # carries the body.
        found = repetitions(times, pelvis, rise_only=activity == "sts")
        if found:
            return found
    bottom = int(np.argmin(pelvis))
    a = int(np.argmax(pelvis[:bottom + 1]))
    b = bottom + int(np.argmax(pelvis[bottom:]))
    if times[b] - times[a] < MIN_REPETITION_S:
        a, b = 0, len(times) - 1
    return [_capped(times, a, b)]


def repetitions(times: np.ndarray, pelvis: np.ndarray, rise_only: bool = False) -> list[list[float]]:
    """[start, end] (s) of each repetition: each stretch where the pelvis (T,) is lower than
    the middle of its range, from its highest point since the last such stretch (`rise_only`:
    its lowest point in the stretch) to its highest before the next; shorter than
    MIN_REPETITION_S, or with the clip ending before the pelvis is back up, is no
    repetition."""
    low = pelvis < pelvis.min() + 0.5 * np.ptp(pelvis)
    edges = np.diff(np.concatenate([[0], low.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)     # stretches [s, e)
    found = []
    for i, (s, e) in enumerate(zip(starts, ends)):
        if e == len(low):
            continue              # the clip ends low (seated): no rise after it
        previous = ends[i - 1] if i else 0
        following = starts[i + 1] if i + 1 < len(starts) else len(low)
        a = (s + int(np.argmin(pelvis[s:e])) if rise_only
             else previous + int(np.argmax(pelvis[previous:s + 1])))
        b = e - 1 + int(np.argmax(pelvis[e - 1:following]))
        if times[b] - times[a] >= MIN_REPETITION_S:
            found.append(_capped(times, a, b))
    return found


def _capped(times, a: int, b: int) -> list[float]:
    start = float(times[a])
    return [round(start, 3), round(float(min(times[b], start + MAX_DYNAMICS_S)), 3)]


def _repetition_outcomes(dynamics: Path, windows: list[list[float]]) -> list[dict]:
    """Each repetition's window and outcomes, or what became of it, from its report."""
    rows = []
    for k, window in enumerate(windows, 1):
        report = (dynamics if k == 1 else dynamics / f"repetition_{k}") / "dynamics_report.json"
        row = {"window_s": window}
        if not report.exists():
            row["error"] = "no result (see the log)"
        else:
            dyn = json.loads(report.read_text())
            row.update({"outcomes": dyn.get("outcomes", {})} if dyn["solver"]["converged"]
                       else {"error": f"did not converge in {dyn['solver']['iterations']} iterations"})
        rows.append(row)
    return rows


def _flags(out: Path, dynamics: bool, mass: float) -> list[dict]:
    flags = []
    refine = json.loads((out / "refine" / "refine_report.json").read_text())
    error = refine["final"]["reprojection_px"]["mean"]
    if error > MAX_REPROJECTION_PX:
        flags.append({"flag": "large reprojection error", "value_px": error, "limit_px": MAX_REPROJECTION_PX})
    # Over the frames the person is in view: someone who walks through part of the clip is
    # not lost for the rest of it.
    keypoints = out / "keypoints" / "keypoints_report.json"
    in_view = json.loads(keypoints.read_text())["person"].get("frames_in_view") if keypoints.is_file() else None
    share = refine["usable_frames"] / max(in_view or refine["frames"], 1)
    if share < MIN_USABLE_SHARE:
        flags.append({"flag": "person unusable in many of the frames they are in view",
                      "usable_share": round(share, 3), "frames_in_view": in_view or refine["frames"],
                      "limit": MIN_USABLE_SHARE})
    contacts = np.loadtxt(out / "refine" / "contacts.csv", delimiter=",", skiprows=1)
    if contacts[:, 5:].sum() == 0:
        flags.append({"flag": "no foot contact found: feet unseen or always moving"})
    ik = json.loads((out / "ik" / "ik_report.json").read_text())
    rms = ik["marker_rms_m"]["mean"]
    if rms > MAX_MARKER_RMS_M:
        flags.append({"flag": "IK marker error large", "value_m": rms, "limit_m": MAX_MARKER_RMS_M})
    report = out / "dynamics" / "dynamics_report.json"
    if dynamics and report.exists():
        dyn = json.loads(report.read_text())
        if not dyn["solver"]["converged"]:
            flags.append({"flag": "dynamics solver did not converge",
                          "iterations": dyn["solver"]["iterations"]})
        residual = dyn["pelvis_residual_max"]["force_N"]
        if residual > MAX_RESIDUAL_N:
            flags.append({"flag": "pelvis residual force large", "value_N": residual, "limit_N": MAX_RESIDUAL_N})
        grf = out / "dynamics" / "grf.mot"
        if grf.exists():
            series = read_storage(grf)
            weight = mass * GRAVITY
            mean = float(np.mean(series.column("ground_force_r_vy") + series.column("ground_force_l_vy"))) / weight
            low, high = MEAN_GRF_BODY_WEIGHTS
            if not low <= mean <= high:
                flags.append({"flag": "implausible ground reaction force", "mean_vertical_body_weights":
                              round(mean, 3), "expected": [low, high]})
            airborne = _longest_run((series.column("ground_force_r_vy") < FOOT_LOADED_N)
                                    & (series.column("ground_force_l_vy") < FOOT_LOADED_N), series.time)
            if airborne > MAX_FLIGHT_S:
                flags.append({"flag": "simulated body in flight", "longest_s": round(airborne, 3),
                              "limit_s": MAX_FLIGHT_S})
    return flags


def _longest_run(mask: np.ndarray, time_s: np.ndarray) -> float:
    """Duration (s) of the longest stretch of True in `mask`."""
    longest, start = 0.0, None
    for k, value in enumerate(mask):
        if value and start is None:
            start = k
        if start is not None and (not value or k == len(mask) - 1):
            end = k if value else k - 1
            longest = max(longest, float(time_s[end] - time_s[start]))
            start = None
    return longest


def _outcomes(out: Path, dynamics: bool) -> dict:
    report = out / "dynamics" / "dynamics_report.json"
    if not (dynamics and report.exists()):
        return {}
    return json.loads(report.read_text()).get("outcomes", {})
