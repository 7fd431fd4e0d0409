"""`drakecap process`: video -> keypoints -> refined body -> scaled model and IK -> dynamics
-> muscles.

Each stage writes its own folder under OUT/ (keypoints/, refine/, ik/, dynamics/, muscles/), atomically,
and then a stamp (OUT/<stage>/stage.json) with what it was computed from; a re-run skips a
stage whose inputs, settings and drakecap version are unchanged, so a run resumes after a
failure or Ctrl-C from the first stage that did not finish. OUT/summary.json gathers the
inputs, versions, settings, timings, the activity and its evidence, the clinical outcomes and
the quality flags; OUT/viz.html is the Meshcat replay and OUT/report.html shows it all.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import platform
import shutil
import time
from pathlib import Path


from drakecap import __version__
from drakecap.activities import detect_activity
from drakecap.config import STAGES, load_config, settings_dict
from drakecap.errors import DrakecapError
from drakecap.io.outputs import check_output_folder, folder_lock, write_json
from drakecap.io.video import check_person, video_info
from drakecap.options import ProcessOptions
from drakecap.camera import match_cameras
from drakecap.sync import MIN_OVERLAP_FRAMES, check_same_clock, offset_seconds, parse_offsets
from drakecap.io.layout import PAGES, VIEWS_FILE, ProcessFolder
from drakecap.models.skeleton import SKELETON_FILE
from drakecap.quality import camera_views, current_stages, flag, muscle_flags, muscle_outcomes, outcomes, quality_flags, repetition_outcomes
from drakecap.solvers.scaling import check_subject

STAMP = "stage.json"


def run_process(video, out_dir, options: ProcessOptions, *, progress: bool = True, log=print,
                dry_run: bool = False) -> dict:
    """Runs the stages of `options` (ProcessOptions: from `first` to `last`, default all) on
    `video` (a path, or a list of several calibrated, synchronised videos of one take);
    returns the summary. Its `window` (s from the video's first frame) is what the dynamics
    simulates, else it is chosen. `dry_run` runs nothing and writes nothing: it raises
    WouldRun at the first stage that would run (see pending_stage)."""
    from drakecap.keypoints import run_keypoints
    from drakecap.kinematics import run_ik
    from drakecap.muscles import run_muscles
    from drakecap.refine import run_refine
    from drakecap.report import write_report
    from drakecap.simulation import run_dynamics
    from drakecap.viz import export_html

    height, mass, window = options.height, options.mass, options.window
    check_subject(mass, height)
    check_output_folder(out_dir)
    videos = [Path(v) for v in (video if isinstance(video, (list, tuple)) else [video])]
    out = Path(out_dir)
    stages = _selected(options.first, options.last, options.dynamics, options.muscles)
    views = _views(videos, options)
    # Before any stage: a folder, a file that is not a video, a still image, a window past the end.
    infos = [video_info(path) for path in videos]
    _check_overlap(videos, infos, options)
    if options.person is not None and len(options.person) != len(videos):
        raise DrakecapError(f"--person gives {len(options.person)} points for {len(videos)} videos: "
                            "give one X,Y per video")
    people = options.person or (None,) * len(videos)
    for path, info, person in zip(videos, infos, people):
        last_frame_s = (info.frame_count - 1) / info.fps
        if window is not None and info.frame_count > 0 and window[1] > last_frame_s + 0.5 / info.fps:
            raise DrakecapError(f"window {window[0]:g}-{window[1]:g} s ends after the video's last frame "
                                f"(at {last_frame_s:.2f} s{f', {path.name}' if len(videos) > 1 else ''})")
        check_person(person, info)
    # A stage after --to is not reached; one before --from is read from its stamp.
    reached = {name: name in STAGES[:STAGES.index(stages[-1]) + 1] for name in ("dynamics", "muscles")}
    wanted = {"dynamics": options.dynamics, "muscles": options.dynamics and options.muscles}
    stopped_before = [name for name in ("dynamics", "muscles") if wanted[name] and not reached[name]]
    dynamics = wanted["dynamics"] and reached["dynamics"]
    muscles = wanted["muscles"] and reached["muscles"]
    created = not out.exists()
    if not dry_run:
        out.mkdir(parents=True, exist_ok=True)
    # Held while this process writes: a second one into the same folder is refused.
    lock = contextlib.ExitStack()
    try:
        if not dry_run:
            lock.enter_context(folder_lock(out))
        calibration, device = options.calibration, options.device
        summary = {"inputs": {"video": str(videos[0].resolve()), "height_m": height, "mass_kg": mass,
                              "calibration": str(calibration) if calibration else None, "device": device,
                              "activity": options.activity},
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
            if not (options.force or options.first) and stamp.exists() and json.loads(stamp.read_text())["signature"] == signature:
                summary["stages"][name] = {**json.loads(stamp.read_text()), "skipped": "inputs unchanged"}
                log(f"{name}: up to date, skipped")
                return
            if dry_run:
                raise WouldRun(name)
            start = time.perf_counter()
            replace_stage(out, name, run, retire_pages, reported=name in ("dynamics", "muscles"))
            record = {"signature": signature, "inputs": inputs, "wall_time_s": round(time.perf_counter() - start, 2)}
            write_json(stamp, record)
            summary["stages"][name] = record
            log(f"{name}: done in {record['wall_time_s']:.1f} s")

        def retire_pages():
            for page in PAGES:
                (out / page).unlink(missing_ok=True)

        if len(videos) > 1:
            summary["inputs"]["videos"] = [str(v.resolve()) for v in videos]
            summary["inputs"]["cameras"] = {"names": [name for name, _ in views], "matched": views.how}

        def keypoints(folder):
            # Several videos: each its own folder, named after its camera, in the videos' order.
            from drakecap.pose.blazepose import BlazePose

            model = BlazePose()                           # built once, for every video
            for path, (name, subfolder), person in zip(videos, views, people):
                run_keypoints(path, folder / subfolder if subfolder else folder, calibration=calibration,
                              device=device, camera_name=name, person=person, overlay=True,
                              progress=progress, threads=options.threads, model=model)
            if len(videos) > 1:
                write_json(folder / VIEWS_FILE, [subfolder for _, subfolder in views])

        stage("keypoints", {"video": [file_hash(v) for v in videos] if len(videos) > 1 else file_hash(videos[0]),
                            "calibration": file_hash(calibration), "device": device,
                            "person": people[0] if len(videos) == 1 else list(people),
                            **({"cameras": [name for name, _ in views]} if len(videos) > 1 else {})}, keypoints)
        layout = ProcessFolder(out)
        activity, evidence = detect_activity(layout.keypoints, options.activity)
        chosen = activity.name
        summary["activity"] = {"name": chosen, "evidence": evidence}
        log(f"activity: {chosen} ({evidence})")
        # One video's stamp as before; several videos', each file's.
        hashes = lambda paths: file_hash(paths[0]) if len(paths) == 1 else [file_hash(p) for p in paths]  # noqa: E731
        one = len(videos) == 1
        stage("refine", {"keypoints": hashes(layout.view_keypoints), "camera": hashes(layout.view_cameras),
                         "height": height, "activity": chosen, "config": _config_hash(chosen, "refine"),
                         "extrinsics": options.extrinsics,
                         **({} if one else {"offsets": options.offsets, "sync_auto": options.sync_auto,
                                            "refine_extrinsics": options.refine_extrinsics})},
              lambda folder: run_refine(layout.view_keypoints, layout.view_cameras, height,
                                        folder, activity=chosen, progress=progress, threads=options.threads,
                                        extrinsics=options.extrinsics, offsets=options.offsets,
                                        sync_auto=options.sync_auto, refine_extrinsics=options.refine_extrinsics))
        # The height given is the model's stature, which the %BW*ht outcomes divide by.
        stage("ik", {"markers": file_hash(layout.markers), "static": file_hash(layout.static),
                     "mass": mass, "height": height},
              lambda folder: run_ik(markers_path=layout.markers, static_path=layout.static,
                                    mass=mass, height=height, out_dir=folder, static_on_floor=True,
                                    quiet=not progress))
        failure = None
        if dynamics:
            windows = [list(window)] if window is not None else activity.windows(layout)
            summary["dynamics_window_s"] = windows[0]

            def simulate(folder):
                # The first window's results are OUT/dynamics/ itself; further repetitions go beside
                # them, each on its own: one that fails leaves the others standing.
                for k, (start, end) in enumerate(windows, 1):
                    try:
                        run_dynamics(kinematics_path=layout.kinematics, model=str(layout.model),
                                     activity=chosen, out_dir=folder if k == 1 else folder / f"repetition_{k}",
                                     start=start, end=end, quiet=not progress)
                    except DrakecapError:
                        if k == 1:
                            raise
                        log(f"dynamics: repetition {k} ({start:g}-{end:g} s) failed; see "
                            f"{folder / f'repetition_{k}'}")

            try:
                stage("dynamics", {"kinematics": file_hash(layout.kinematics), "activity": chosen,
                                   "windows": windows, "config": _config_hash(chosen, "dynamics")}, simulate)
            except DrakecapError as error:
                # The kinematics stand; the summary says what happened before the run reports failure.
                failure = error
                summary["stages"]["dynamics"] = {"error": str(error)}
            if muscles and failure is None:
                def solve_muscles(folder):
                    # Each repetition's muscles beside its dynamics; one whose dynamics failed has none.
                    for k, (start, end) in enumerate(windows, 1):
                        source = layout.window(k)
                        if k > 1 and not source.moments.is_file():
                            continue
                        try:
                            run_muscles(source.stage("dynamics"), folder if k == 1 else folder / f"repetition_{k}",
                                        model=str(layout.model), activity=chosen, quiet=not progress)
                        except DrakecapError:
                            if k == 1:
                                raise
                            log(f"muscles: repetition {k} ({start:g}-{end:g} s) failed")

                try:
                    # The dynamics' stamp covers every window's moments (its kinematics, windows,
                    # settings and version).
                    dynamics_stamp = json.loads((layout.stage("dynamics") / STAMP).read_text())["signature"]
                    stage("muscles", {"dynamics": dynamics_stamp, "model": file_hash(layout.model / SKELETON_FILE),
                                      "config": _config_hash(chosen, "muscles")}, solve_muscles)
                except DrakecapError as error:
                    failure = error
                    summary["stages"]["muscles"] = {"error": str(error)}
            if len(windows) > 1:
                summary["repetitions"] = repetition_outcomes(layout, windows, muscles)
        for name in stopped_before:
            summary["stages"][name] = {"skipped": "after --to"}
        if dry_run:
            if not layout.summary.is_file():
                raise WouldRun("summary")
            return json.loads(layout.summary.read_text())
        summary["flags"] = quality_flags(layout, current_stages(summary), mass, activity)
        if failure is not None:
            failed = "muscles" if "error" in summary["stages"].get("muscles", {}) else "dynamics"
            summary["flags"].append(flag(f"{failed} failed", error=str(failure)))
        cameras = camera_views(layout) if "refine" in current_stages(summary) else None
        if cameras:
            summary["cameras"] = cameras
        summary["outcomes"] = outcomes(layout, dynamics and failure is None)
        if muscles and failure is None:
            summary["muscles"] = muscle_outcomes(layout)
            summary["flags"] += muscle_flags(layout, activity)
        write_json(layout.summary, summary)
        if "ik" in current_stages(summary):
            export_html(out, layout.replay, current_stages(summary))
        write_report(out, summary)
        log(f"report: {layout.report}")
        if failure is not None:
            raise DrakecapError(f"{failure} (kinematics are in {layout.stage('ik')}; see {layout.summary})")
        return summary
    except BaseException:
        lock.close()
        # Nothing done (a video with nobody in it, say): no empty folder is left behind.
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    finally:
        lock.close()


class _Views(list):
    """Several videos' (camera name, keypoints subfolder) in their order, and how the cameras
    were matched to them; one video's [(None, "")]."""

    how: str = ""


def _views(videos: list[Path], options: ProcessOptions) -> _Views:
    """Checked before any stage: several videos need one calibration with a camera (and its
    extrinsics) for each, and a readable file each."""
    from drakecap.camera import read_calibration

    views = _Views()
    if len(videos) == 1:
        if options.offsets is not None or options.sync_auto:
            raise DrakecapError("--offsets and --sync are for several videos of one take")
        views.append((None, ""))
        return views
    if options.calibration is None:
        raise DrakecapError(f"{len(videos)} videos need --calibration: a file with every camera's "
                            "intrinsics and extrinsics")
    if options.offsets is not None:
        parse_offsets(list(options.offsets), len(videos))
    names, views.how = match_cameras(options.calibration, videos)
    for path, name in zip(videos, names):
        if read_calibration(options.calibration, name).R_CW is None:
            raise DrakecapError(f"{options.calibration}: camera {name or path.name} has no extrinsics; several "
                                "videos need where each camera stands")
    used = set()
    for path, name in zip(videos, names):
        subfolder = name or path.stem
        while subfolder in used:
            subfolder += "_"
        used.add(subfolder)
        views.append((name, subfolder))
    return views


def _check_overlap(videos: list[Path], infos, options: ProcessOptions) -> None:
    """Several videos, before any stage: without offsets they must be of one length and rate
    (as drakecap.sync takes them), with offsets they must overlap."""
    if len(videos) == 1 or options.sync_auto:
        return
    if options.offsets is None:
        check_same_clock([i.frame_count for i in infos], [i.fps for i in infos], [p.name for p in videos])
        return
    offsets = [offset_seconds(o, i.fps) for o, i in zip(options.offsets, infos)]
    starts = [-(o - offsets[0]) for o in offsets]
    ends = [s + (i.frame_count - 1) / i.fps for s, i in zip(starts, infos)]
    overlap = min(ends) - max(starts)
    if overlap * min(i.fps for i in infos) < MIN_OVERLAP_FRAMES - 1:
        raise DrakecapError(f"with --offsets {' '.join(options.offsets)} the videos overlap "
                            f"{max(overlap, 0.0):.2f} s: check that they film the same take")


def replace_stage(out: Path, name: str, run, retire_pages, reported: bool = False) -> None:
    """Runs `run(folder)` into a staging folder, then puts it in place of OUT/<name>/.

    The earlier run's folder (and its stamp) stands until this one is whole, and the earlier
    summary and pages with it until the first stage is replaced (`retire_pages`): Ctrl-C or
    bad input found by the stage leaves the folder as the last finished run left it, pages
    included. A `reported` stage's failure (DrakecapError; the dynamics, the muscles) goes
    into this run's summary instead of ending the run, so its earlier results and the pages
    go with it: they must not stand beside a summary that says the stage failed."""
    folder, staging = out / name, out / f".staging-{name}"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    try:
        run(staging)
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        if reported and isinstance(error, DrakecapError):
            retire_pages()
            if folder.exists():
                shutil.rmtree(folder)
        raise
    retire_pages()
    if folder.exists():
        shutil.rmtree(folder)
    staging.rename(folder)


class WouldRun(Exception):
    """Raised by a dry run: `stage` would run."""

    def __init__(self, stage: str):
        super().__init__(stage)
        self.stage = stage


def pending_stage(video, out_dir, options: ProcessOptions) -> str | None:
    """The first stage `run_process(video, out_dir, options)` would run ("summary" where only
    the summary is missing), or None where its results are all up to date. Runs no stage."""
    try:
        run_process(video, out_dir, options, log=lambda message: None, progress=False, dry_run=True)
    except WouldRun as would:
        return would.stage
    return None


def _selected(first, last, dynamics, muscles=True) -> list[str]:
    names = [name for name in STAGES
             if (dynamics or name not in ("dynamics", "muscles")) and (muscles or name != "muscles")]
    for given in (first, last):
        if given is not None and given not in names:
            raise DrakecapError(f"unknown stage {given!r} (stages: {', '.join(names)})")
    a = names.index(first) if first else 0
    b = names.index(last) if last else len(names) - 1
    if a > b:
        raise DrakecapError(f"--from {first} comes after --to {last}")
    return names[a:b + 1]


def file_hash(path) -> str | None:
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


def _config_hash(activity: str, section: str) -> str:
    """Of the settings of one stage (`section` of configs/base.yaml) the activity resolves to:
    a muscle setting changed reruns the muscles, not the refinement."""
    settings = settings_dict(load_config(activity))[section]
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def _signature(inputs: dict) -> str:
    return hashlib.sha256(json.dumps([__version__, inputs], sort_keys=True).encode()).hexdigest()


def _versions() -> dict:
    from importlib.metadata import version

    return {"drakecap": __version__, "python": platform.python_version(),
            **{name: version(name) for name in ("torch", "drake", "opencv-python-headless", "numpy")}}


