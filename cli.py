"""The `drakecap` command line: parses arguments, calls one stage, and turns
every user mistake into one line on stderr and a non-zero exit."""

from __future__ import annotations

import argparse
import atexit
import errno
import logging
import os
import re
import signal
import sys

from drakecap import __version__
from drakecap.activities import NAMES as ACTIVITIES
from drakecap.config import STAGES
from drakecap.errors import DrakecapError


def _ik(args) -> None:
    from drakecap.kinematics import run_ik

    result = run_ik(markers_path=args.markers, static_path=args.static, mass=args.mass,
                    height=args.height, out_dir=args.out, model=args.model,
                    solver=args.solver, static_on_floor=args.static_on_floor, quiet=args.quiet)
    rms = result.report["marker_rms_m"]
    print(f"IK of {result.report['frames']} frames, solved at {result.report['frames_per_second']:.0f} "
          f"frames per second of computing: marker RMS {100 * rms['mean']:.2f} cm mean, {100 * rms['max']:.2f} cm max; "
          f"results in {args.out}")


def _id(args) -> None:
    from drakecap.kinetics import run_id

    bodies = {}
    for item in args.apply or ():
        name, _, body = item.partition("=")
        if not body:
            raise DrakecapError(f"--apply takes LOAD=BODY, got {item!r}")
        bodies[name] = body
    cutoff = None if args.filter <= 0 else args.filter
    kinetics = run_id(kinematics_path=args.kinematics, model=args.model, grf_path=args.grf,
                      external_forces_path=args.external_forces, out_dir=args.out,
                      cutoff_hz=cutoff, start=args.start, end=args.end, bodies=bodies,
                      quiet=args.quiet)
    print(f"inverse dynamics of {len(kinetics.time)} frames; results in {args.out}")


def _dynamics(args) -> None:
    from drakecap.simulation import run_dynamics

    report = run_dynamics(kinematics_path=args.kinematics, model=args.model,
                          activity=args.activity, config_path=args.config, out_dir=args.out,
                          start=args.start,
                          end=args.end, solver=args.solver, quiet=args.quiet).report
    solver = report["solver"]
    print(f"tracking simulation of {solver['knots']} knots converged in {solver['iterations']} "
          f"iterations ({solver['wall_time_s']:.0f} s); results in {args.out}")


def _muscles(args) -> None:
    from drakecap.muscles import run_muscles

    report = run_muscles(args.folder, args.out, model=args.model, config_path=args.config,
                         quiet=args.quiet).report
    flagged = [f["coordinate"] for f in report["flags"] if f["flag"] == "reserves"]
    print(f"{report['muscles']} muscles over {report['knots']} knots ({report['wall_time_s']:.1f} s); "
          f"reserves {100 * report['reserves_share']:.1f} % of the joint moments"
          + (f", over {100 * report['reserve_flag']:g} % of the peak at {', '.join(flagged)}" if flagged else "")
          + f"; results in {args.out}")


def _setup(args) -> None:
    from drakecap.examples import fetch_example
    from drakecap.pose.weights import setup

    setup(wheel=args.wheel)
    if not args.no_example:
        print(f"example video: {fetch_example()}")


def _keypoints(args) -> None:
    from drakecap.keypoints import run_keypoints

    keypoints = run_keypoints(args.video, args.out, calibration=args.intrinsics, device=args.device,
                              camera_name=args.camera_name, person=_point(args.person),
                              overlay=args.overlay,
                              progress=not args.quiet, threads=args.threads)
    info = keypoints.info
    print(f"{int(keypoints.usable.sum())} of {len(keypoints.times)} frames usable; person: "
          f"track {info['person']['chosen']['track']}, {info['person']['why']}; "
          f"camera: {info['camera']}; results in {args.out}")


def _refine(args) -> None:
    from drakecap.refine import run_refine

    report = run_refine(args.keypoints, args.camera, args.height, args.out, activity=args.activity,
                        config_path=args.config, refine=not args.no_refine, progress=not args.quiet,
                        threads=args.threads, extrinsics=not args.ignore_extrinsics, offsets=args.offsets,
                        sync_auto=args.sync == "auto", refine_extrinsics=args.refine_extrinsics).report
    error = report["final"]["reprojection_px"]
    what = "refined" if report["refined"] else "initial estimate (--no-refine)"
    swapped = report["sides_swapped_frames"]
    swaps = (f"; left and right put back in {swapped['upper_body']} frames (upper body) and "
             f"{swapped['legs']} (legs), where the detector had turned the person round"
             if any(swapped.values()) else "")
    if "sync" in report:
        print(f"{len(report['views'])} views; offsets {', '.join(f'{o:+.3f}' for o in report['sync']['offsets_s'])} s "
              f"({report['sync']['how']})")
    print(f"{what}: {report['frames']} frames, reprojection error {error['mean']:.1f} px mean "
          f"(initial {report['initial']['reprojection_px']['mean']:.1f}), {report['wall_time_s']:.1f} s{swaps}; "
          f"results in {args.out}")


def _process(args) -> None:
    import json
    import time

    from drakecap.pipeline import run_process

    def log(message: str) -> None:
        if args.log_json:
            print(json.dumps({"time": round(time.time(), 3), "message": message}), flush=True)
        elif not args.quiet:
            print(message, flush=True)

    summary = run_process(args.video if len(args.video) > 1 else args.video[0], args.out, process_options(args),
                          progress=not (args.quiet or args.log_json), log=log)
    flags = "; ".join(f["flag"] for f in summary["flags"]) or "none"
    log(f"activity {summary['activity']['name']}; quality flags: {flags}; summary in "
        f"{args.out}/summary.json")


def process_options(args):
    """`drakecap process`'s parsed arguments as the ProcessOptions they stand for."""
    from drakecap.options import ProcessOptions

    return ProcessOptions(height=args.height, mass=args.mass, activity=args.activity,
                          calibration=args.intrinsics, device=args.device,
                          person=tuple(_point(p) for p in args.person) if args.person else None,
                          window=tuple(args.window) if args.window else None,
                          extrinsics=not args.ignore_extrinsics, dynamics=not args.no_dynamics,
                          muscles=not args.no_muscles, first=args.first, last=args.last, force=args.force,
                          threads=args.threads, offsets=tuple(args.offsets) if args.offsets else None,
                          sync_auto=args.sync == "auto", refine_extrinsics=args.refine_extrinsics)


def _batch(args) -> int:
    """Exit status 1 where a video failed: the batch itself finished."""
    import json
    import time
    from collections import Counter

    from drakecap.batch import BatchOptions, run_batch
    from drakecap.threads import resolve

    def log(event: dict) -> None:
        if args.log_json:
            print(json.dumps({"time": round(time.time(), 3), **event}), flush=True)

    options = BatchOptions(last=args.last, dynamics=not args.no_dynamics, muscles=not args.no_muscles,
                           threads=resolve(args.threads),
                           retry=args.retry, rerun_failed=args.rerun_failed)
    results = run_batch(args.manifest, args.out, workers=args.workers, options=options,
                        use_ray=args.ray is not None, ray_address=args.ray or None,
                        progress=not (args.quiet or args.log_json), log=log)
    failed = [r for r in results if r.failed]
    for result in failed:
        print(f"drakecap: {result.id}: {result.status}: {result.error}", file=sys.stderr)
    counts = Counter(result.status for result in results)
    message = (f"{len(results)} videos: " + ", ".join(f"{n} {status}" for status, n in counts.items())
               + f"; summary in {args.out}/batch_summary.csv, report in {args.out}/batch_report.html")
    if args.log_json:
        log({"event": "finished", "message": message})
    else:
        print(message)
    return 1 if failed else 0


def _point(text: str | None):
    if not text:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise DrakecapError(f"--person takes X,Y in pixels, got {text!r}") from None
    return x, y


def _view(args) -> None:
    from drakecap.viz import serve

    serve(args.folder, port=args.port)


def _export_html(args) -> None:
    from drakecap.viz import export_html

    path = export_html(args.folder, args.html)
    print(f"replay written to {path}")


def _convert_osim(args) -> None:
    from drakecap.models.osim import convert_osim

    skeleton = convert_osim(args.osim, marker_set=args.markers, extra_markers=args.extra_markers,
                            ik_setup=args.ik_setup,
                            scale_setup=args.scale_setup, contact=args.contact, height=args.height,
                            locked_for_ik=tuple(args.lock or ()))
    path = skeleton.save(args.out)
    notes = [f"  {j.name}: {j.note}" for j in skeleton.joints if j.note]
    notes += [f"  {b.name}: {b.note}" for b in skeleton.bodies if b.note]
    print(f"{len(skeleton.bodies)} bodies, {len(skeleton.coordinates)} coordinates, "
          f"{len(skeleton.markers)} markers, {len(skeleton.muscles)} muscles -> {path}")
    if notes:
        print("\n".join(["notes:", *notes]))


def _outputs(command: argparse.ArgumentParser, run, threads: str = "NumPy's BLAS") -> None:
    """The options every stage command shares, and what it runs; `threads`: what --threads
    sets the threads of in this command."""
    command.add_argument("-o", "--out", required=True, help="output folder")
    command.add_argument("--quiet", action="store_true", help="no progress bars")
    command.add_argument("--threads", type=int, metavar="N",
                         help=f"threads of {threads} (default: $DRAKECAP_THREADS, else 1)")
    command.set_defaults(run=run)


TORCH_THREADS = "Torch and OpenCV"
ALL_THREADS = "Torch, OpenCV and NumPy's BLAS, in every stage"


def _sync_options(command: argparse.ArgumentParser) -> None:
    """The options of several cameras, which `refine` and `process` share."""
    # A negative offset in seconds ("-0.2s") is a value, not an option: argparse's own test for
    # a negative number (which Python 3.13 widens itself), widened to the seconds' suffix.
    command._negative_number_matcher = re.compile(r"^-\d+s?$|^-\d*\.\d+s?$")
    command.add_argument("--offsets", nargs="+", metavar="OFFSET",
                         help="several videos: per video, how much later in it the same moment comes than in "
                              "the first, in frames (12) or seconds (0.2s); default: none, for videos of equal "
                              "length and frame rate")
    command.add_argument("--sync", choices=["auto"],
                         help="several videos: estimate the offsets from the keypoints' vertical speeds")
    command.add_argument("--refine-extrinsics", action="store_true",
                         help="let calibrated cameras move a little with the body (held at the calibration "
                              "otherwise)")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drakecap", description="3D biomechanics from one smartphone video: joint angles, ground "
        "reaction forces and joint moments. Start with `drakecap setup`, then `drakecap process VIDEO "
        "--height M --mass KG -o OUT/`.")
    parser.add_argument("--version", action="version", version=f"drakecap {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    ik = commands.add_parser("ik", help="scale the model and run marker inverse kinematics")
    ik.add_argument("markers", help="marker trial (.trc or .c3d)")
    ik.add_argument("--static", help="static trial for scaling (.trc or .c3d)")
    ik.add_argument("--static-on-floor", action="store_true",
                    help="the static trial stands on z = 0 (drakecap refine's static.trc): stand the "
                         "model's feet there")
    ik.add_argument("--mass", type=float, required=True, help="subject mass (kg)")
    ik.add_argument("--height", type=float, help="subject height (m); needed without --static")
    ik.add_argument("--model", default="LaiUhlrich2022",
                    help="shipped model name or model definition (default: LaiUhlrich2022)")
    ik.add_argument("--solver", default="gauss-newton", choices=["gauss-newton", "snopt"],
                    help="IK solver (default: gauss-newton)")
    _outputs(ik, _ik)

    inverse = commands.add_parser("id", help="inverse dynamics with measured force plates")
    inverse.add_argument("kinematics", help="coordinates (.mot, OpenSim names)")
    inverse.add_argument("--model", required=True,
                         help="model folder or definition (drakecap ik's OUT/model) or shipped name")
    inverse.add_argument("--grf", required=True, help="force-plate data (.mot/.sto)")
    inverse.add_argument("--external-forces", required=True,
                         help="OpenSim ExternalLoads .xml naming the --grf columns")
    inverse.add_argument("--apply", action="append", metavar="LOAD=BODY",
                         help="apply the named load to another body (repeatable)")
    inverse.add_argument("--filter", type=float, default=6.0,
                         help="kinematics low-pass cutoff (Hz, default 6; 0 for none)")
    inverse.add_argument("--start", type=float, help="first time (s)")
    inverse.add_argument("--end", type=float, help="last time (s)")
    _outputs(inverse, _id)

    dynamics = commands.add_parser("dynamics", help="kinetics without force plates: a tracking "
                                   "simulation with compliant foot contact")
    dynamics.add_argument("kinematics", help="coordinates (.mot), e.g. drakecap ik's kinematics.mot")
    dynamics.add_argument("--model", required=True, help="scaled model (drakecap ik's OUT/model)")
    dynamics.add_argument("--activity", default="other", choices=ACTIVITIES,
                          help="selects the settings in configs/ and the outcomes (default other)")
    dynamics.add_argument("--config", help="a settings .yaml to use instead of the activity's")
    dynamics.add_argument("--start", type=float, help="first time (s)")
    dynamics.add_argument("--end", type=float, help="last time (s)")
    dynamics.add_argument("--solver", default="gauss-newton", choices=["gauss-newton", "ipopt"],
                          help="gauss-newton (default: an SQP with the cost's exact Hessian) or ipopt "
                               "(Drake's IPOPT on the same transcription; slower)")
    _outputs(dynamics, _dynamics)

    muscles = commands.add_parser("muscles", help="muscle activations and forces that reproduce the "
                                  "joint moments of a dynamics or id folder")
    muscles.add_argument("folder", help="a drakecap dynamics or drakecap id output folder")
    muscles.add_argument("--model", help="the model, if not the one the folder's report names")
    muscles.add_argument("--config", help="a settings .yaml whose muscles: section overrides the shipped one")
    _outputs(muscles, _muscles)

    setup = commands.add_parser("setup", help="fetch and convert the BlazePose weights (once)")
    setup.add_argument("--wheel", help="a downloaded mediapipe==0.10.21 wheel, for offline machines")
    setup.add_argument("--no-example", action="store_true",
                       help="skip the example video (the Sports2D demo, 9 MB)")
    setup.set_defaults(run=_setup)

    keypoints = commands.add_parser("keypoints", help="video -> BlazePose landmarks of one person")
    keypoints.add_argument("video", help="the video (any format OpenCV reads: .mov, .mp4, ...)")
    keypoints.add_argument("--intrinsics", help="calibration file (OpenCV .yaml/.xml/.json, "
                           "Pose2Sim/Sports2D .toml, Qualisys .qca)")
    keypoints.add_argument("--camera-name", help="which camera of a multi-camera calibration "
                           "(default: matched to the video's file name)")
    keypoints.add_argument("--device", help="phone model for intrinsics without a calibration, "
                           "e.g. iPhone13,3 or 'iPhone 12 Pro'")
    keypoints.add_argument("--person", metavar="X,Y",
                           help="follow the person nearest this pixel (default: who moves most)")
    keypoints.add_argument("--overlay", action="store_true", help="also write OUT/overlay.webm")
    _outputs(keypoints, _keypoints, TORCH_THREADS)

    refine = commands.add_parser("refine", help="keypoints -> refined 3D body and virtual markers")
    refine.add_argument("keypoints", nargs="+", help="drakecap keypoints' OUT/keypoints.npz; several, one per "
                        "calibrated camera, to refine from all views")
    refine.add_argument("--camera", required=True, nargs="+",
                        help="drakecap keypoints' OUT/camera.yaml, one per keypoints file, in their order")
    refine.add_argument("--height", type=float, required=True, help="subject height (m)")
    refine.add_argument("--activity", default="other", choices=ACTIVITIES,
                        help="selects the weights in configs/ (default other)")
    refine.add_argument("--config", help="a settings .yaml to use instead of the activity's")
    refine.add_argument("--no-refine", action="store_true",
                        help="write the initial estimate only (the CV+IK baseline)")
    refine.add_argument("--ignore-extrinsics", action="store_true",
                        help="estimate the floor and the vertical from the body even where the camera file "
                             "has a calibration's extrinsics")
    _sync_options(refine)
    _outputs(refine, _refine, TORCH_THREADS)

    process = commands.add_parser("process", help="video -> kinematics and kinetics, every stage")
    process.add_argument("video", nargs="+", help="the video; or several, of one take by calibrated cameras "
                         "(with --calibration)")
    process.add_argument("--height", type=float, required=True, help="subject height (m)")
    process.add_argument("--mass", type=float, required=True, help="subject mass (kg)")
    process.add_argument("--activity", choices=ACTIVITIES,
                         help="default: detected from the motion")
    process.add_argument("--intrinsics", "--calibration", dest="intrinsics",
                         help="camera calibration file (see drakecap keypoints); several videos: one file with "
                              "every camera, matched to the videos by name, else by order")
    process.add_argument("--device", help="phone model for intrinsics, e.g. iPhone13,3")
    process.add_argument("--person", metavar="X,Y", nargs="+",
                         help="follow the person nearest this pixel; several videos: one X,Y per video")
    process.add_argument("--ignore-extrinsics", action="store_true",
                         help="estimate the floor and the vertical from the body even where --intrinsics "
                              "has the camera's extrinsics")
    process.add_argument("--no-dynamics", action="store_true", help="stop after kinematics")
    process.add_argument("--no-muscles", action="store_true", help="stop after the joint moments")
    process.add_argument("--window", type=float, nargs=2, metavar=("START", "END"),
                         help="simulate these seconds of the video (default: a gait cycle, every squat or rise)")
    process.add_argument("--from", dest="first", choices=STAGES,
                         help="rerun from this stage (earlier ones must have run)")
    process.add_argument("--to", dest="last", choices=STAGES,
                         help="stop after this stage")
    process.add_argument("--force", action="store_true", help="rerun stages even if up to date")
    process.add_argument("--log-json", action="store_true", help="log lines as JSON, no progress bars")
    _sync_options(process)
    _outputs(process, _process, ALL_THREADS)

    batch = commands.add_parser("batch", help="a study: every video of a manifest through process")
    batch.add_argument("manifest", help="study .csv or .yaml: a row per video with id, video, height, mass "
                       "and optionally activity, intrinsics, device, person, window, ignore_extrinsics "
                       "(paths relative to it)")
    batch.add_argument("--workers", type=int, metavar="N",
                       help="videos at once on this machine (default: its cores / --threads)")
    batch.add_argument("--ray", nargs="?", const="auto", metavar="ADDRESS",
                       help="run the videos as Ray tasks on the cluster at ADDRESS (default: auto, the one "
                            "this node is in); OUT must be on storage every node shares")
    batch.add_argument("--retry", type=int, default=0, metavar="K",
                       help="run a video whose process was lost (killed, crashed) again, K times (default 0)")
    batch.add_argument("--rerun-failed", action="store_true",
                       help="run again the videos that failed before with the same inputs")
    batch.add_argument("--to", dest="last", choices=STAGES, help="stop each video after this stage")
    batch.add_argument("--no-dynamics", action="store_true", help="stop each video after kinematics")
    batch.add_argument("--no-muscles", action="store_true", help="stop each video after the joint moments")
    batch.add_argument("--log-json", action="store_true", help="a JSON line per event, no progress bar")
    _outputs(batch, _batch, ALL_THREADS + " of each video")

    view = commands.add_parser("view", help="replay a processed folder in Meshcat (127.0.0.1)")
    view.add_argument("folder", help="drakecap process' OUT/")
    view.add_argument("--port", type=int, help="port (default: Meshcat's first free one from 7000)")
    view.set_defaults(run=_view)

    export = commands.add_parser("export-html", help="write the replay as one self-contained HTML file")
    export.add_argument("folder", help="drakecap process' OUT/")
    export.add_argument("html", help="the .html file to write")
    export.set_defaults(run=_export_html)

    convert = commands.add_parser("convert-osim", help="convert an OpenSim model to a drakecap model")
    convert.add_argument("osim", help="OpenSim model (.osim)")
    convert.add_argument("--markers", help="OpenSim marker set (.xml)")
    convert.add_argument("--extra-markers", help="more markers with IK weights (.yaml with a markers: "
                         "list, as models/data/monocular_markers.yaml)")
    convert.add_argument("--ik-setup", help="OpenSim IK set-up (.xml), for marker weights")
    convert.add_argument("--scale-setup", help="OpenSim Scale set-up (.xml), for measurements")
    convert.add_argument("--contact", help="foot contact spheres (.yaml with a contact: section)")
    convert.add_argument("--height", type=float, default=1.70,
                         help="standing height the model represents (m, default 1.70)")
    convert.add_argument("--lock", action="append", metavar="COORDINATE",
                         help="coordinate that IK holds at its default (repeatable)")
    convert.add_argument("-o", "--out", required=True, help="output .yaml file or folder")
    convert.set_defaults(run=_convert_osim)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="drakecap: %(message)s")
    try:
        if hasattr(args, "threads"):
            from drakecap.threads import environment, resolve

            # Before any stage loads NumPy: its BLAS (in IK and the simulation) reads its thread
            # count once, when loaded. One thread there costs nothing idle (the demo's gait cycle:
            # 51.2 s with one, 50.9 s with two, using 130 % of a core) and spares a busy machine.
            os.environ.update(environment(resolve(args.threads)))
        status = args.run(args)
    except DrakecapError as error:
        print(f"drakecap: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        # A full disk or quota mid-stage: the stage's staging folder is already gone, so the
        # output folder holds what it held before.
        if error.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        where = f" for {args.out}" if getattr(args, "out", None) else ""
        print(f"drakecap: error: no space left on the device{where}; nothing partial was kept: "
              f"free some space and run the command again", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # A second interrupt (native code can re-raise a pending one at exit) must not turn the
        # exit status into a signal death: from here on Ctrl-C is ignored.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("drakecap: interrupted; finished outputs are kept, nothing partial was written",
              file=sys.stderr)
        return 130
    return status or 0


def run() -> None:
    """The console script: main's exit status, then out without the interpreter's teardown.

    Every output is closed by then, and the exit handlers still run (a local Ray cluster's
    shutdown among them); what is skipped is unloading the modules, which costs Torch 1.2 s
    and pydrake 0.3 s a command (measured: `import torch` alone, 2.6 s a process with the
    teardown, 1.3 s without). It also keeps 130 after Ctrl-C: Python ends itself with SIGINT
    at exit (status -2) when a KeyboardInterrupt once ended an evaluation run from native code
    (pybind11 can run Python that way), however it was handled afterwards (measured,
    interrupted 0.4-0.6 s into the refinement: 2 of 7 runs died by the signal, none of 8
    with os._exit, which leaves before that check)."""
    status = main()
    logging.shutdown()
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    run()
