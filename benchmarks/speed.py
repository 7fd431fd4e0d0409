"""Whole commands at the pace a user waits for them, as ratios against peers timed in the same run.

    python benchmarks/speed.py [--data ../shared/data] [--mediapipe-python /tmp/mpvenv/bin/python]
                               [--loads idle busy]

Every figure is a whole command in a process of its own (start-up included), on an idle machine
and beside two busy loops (`busy`: two `while :; do :; done` shells, one per core of a 2-core
machine), each against its peer in the same load:
- start-up: `drakecap --version`, and `drakecap keypoints` / `refine` / `ik` up to their first
  check of the input (a file that is not there: the imports a command needs before its first frame);
- `drakecap keypoints` on the shared clips (and, where FFmpeg's command line is installed, a
  600-frame 720x1280 H.264 clip made from cam01 played forward and back, the length of a user's
  take), frames per second, against MediaPipe 0.10.21's whole command timed the same way, as a
  process of its own: import, graph start-up, OpenCV decoding and Pose.process on every frame
  (benchmarks/mediapipe_reference.py --process-only, in its own venv);
- `drakecap refine` of the synthetic phone's keypoints of walking1, squats1 and STS1
  (benchmarks/synthetic_monocular.py's default condition, 1080x1920 at 60 fps), against the time
  MediaPipe takes to see as many frames (its loop's frame rate on cam01, a 1080x1920 clip, decoding
  included and its start-up not: the stricter peer);
- `drakecap dynamics` of walking1's gait cycle and STS1's first rise (the mocap's `ik` above, the
  windows of benchmarks/dynamics_labvalidation.py), against the time MediaPipe's loop takes for 10 s
  of 30 fps video (300 frames);
- `drakecap ik` of the mocap trials (scaling included), frames per second, against OpenSim 4.6's
  Scale and IK tools with OpenCap's set-ups as a whole command of its own (benchmarks/opensim_ik.py:
  import, Scale, IK, files), and against its IK tool's loop alone (the stricter peer).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import DEFAULT_DATA
from keypoints import CLIPS, mediapipe_fps
from synthetic_monocular import CONDITIONS, RATE, keypoints_from_markers, phone, resample
from drakecap.io.opensim_files import read_trc

DRAKECAP = [sys.executable, "-m", "drakecap.app.cli"]
MEDIAPIPE = Path(__file__).with_name("mediapipe_reference.py")
OPENSIM_IK = Path(__file__).with_name("opensim_ik.py")
TRIALS = ("walking1", "squats1", "STS1")
# walking1's gait cycle, and STS1's first rise as `process` picks it (dynamics_labvalidation.py).
DYNAMICS_WINDOWS = {"walking1": ("walking", 0.05, 1.25), "STS1": ("sts", 0.76, 1.43)}
ACTIVITY = {"walking1": "walking", "squats1": "squats", "STS1": "sts"}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--mediapipe-python", help="python of a venv with mediapipe==0.10.21")
    parser.add_argument("--loads", nargs="+", default=["idle", "busy"], choices=["idle", "busy"])
    args = parser.parse_args()
    subject = args.data / "mocap" / "labvalidation_subject4"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        inputs = _synthetic_keypoints(subject, tmp) if (subject / "MarkerData").is_dir() else {}
        figures = {}
        for load in args.loads:
            print(f"\n== {load}", flush=True)
            with _busy(2 if load == "busy" else 0):
                figures[load] = _measure(args, subject, inputs, tmp / load)
        if len(figures) == 2:
            print("\n== busy against idle (each figure's time beside two busy loops over its idle time)")
            for key in figures["idle"]:
                if key in figures["busy"]:
                    print(f"{key}: {figures['busy'][key] / figures['idle'][key]:.2f}x")


def _measure(args, subject: Path, inputs: dict, work: Path) -> dict:
    """Prints one load's figures; -> {what: seconds} for the busy/idle ratios."""
    work.mkdir()
    seconds = {}
    missing = str(work / "not_there")
    for name, command in (("--version", ["--version"]),
                          ("keypoints", ["keypoints", missing + ".mp4", "-o", str(work / "x")]),
                          ("refine", ["refine", missing + ".npz", "--camera", missing + ".yaml", "--height", "1.7",
                                      "-o", str(work / "x")]),
                          ("ik", ["ik", missing + ".trc", "--mass", "60", "-o", str(work / "x")])):
        seconds[f"start-up {name}"] = _timed(DRAKECAP + command, check=False)
    print("start-up (to the first check of the input): " + ", ".join(
        f"{k.split(' ', 1)[1]} {v:.2f} s" for k, v in seconds.items()), flush=True)
    mediapipe_rate = None
    for video in _clips(args.data, work):
        out = work / video.stem
        wall = _timed(DRAKECAP + ["keypoints", str(video), "-o", str(out), "--quiet"])
        frames = len(np.load(out / "keypoints.npz")["times"])
        seconds[f"keypoints {video.name}"] = wall
        line = f"keypoints {video.name} ({frames} frames): {frames / wall:.1f} frames/s"
        if args.mediapipe_python:
            theirs = _timed([args.mediapipe_python, str(MEDIAPIPE), str(video), "--process-only"])
            line += f"; MediaPipe's whole command {frames / theirs:.1f}: {theirs / wall:.2f}x its frame rate"
            if video.name == "cam01.mp4":
                loop = mediapipe_fps(args.mediapipe_python, video)
                mediapipe_rate = loop[1] if loop else None
        print(line, flush=True)
    for trial, (keypoints, camera, frames) in inputs.items():
        wall = _timed(DRAKECAP + ["refine", str(keypoints), "--camera", str(camera), "--height", "1.73",
                                  "--activity", ACTIVITY[trial], "-o", str(work / f"refine_{trial}"), "--quiet"])
        seconds[f"refine {trial}"] = wall
        line = f"refine {trial} ({frames} frames, {frames / RATE:.1f} s of video): {wall:.1f} s"
        if mediapipe_rate:
            line += (f"; MediaPipe sees as many frames in {frames / mediapipe_rate:.1f} s: "
                     f"{wall / (frames / mediapipe_rate):.2f}x its time")
        print(line, flush=True)
    for trial in TRIALS if (subject / "MarkerData").is_dir() else ():
        out = work / f"ik_{trial}"
        wall = _timed(DRAKECAP + ["ik", str(subject / "MarkerData" / f"{trial}.trc"), "--static",
                                  str(subject / "MarkerData" / "static1.trc"), "--mass", "60", "-o", str(out),
                                  "--quiet"])
        report = json.loads((out / "ik_report.json").read_text())
        seconds[f"ik {trial}"] = wall
        line = (f"ik {trial} ({report['frames']} frames): whole command {report['frames'] / wall:.0f} frames/s, "
                f"IK alone {report['frames_per_second']:.0f}")
        peer = _opensim_ik(args.data, trial, work)
        if peer is not None:
            whole, alone = peer
            line += (f"; OpenSim's whole command {whole:.0f} frames/s, its IK alone {alone:.0f}: "
                     f"{report['frames'] / wall / whole:.2f}x whole against whole, "
                     f"{report['frames'] / wall / alone:.2f}x our whole against its IK alone, "
                     f"{report['frames_per_second'] / alone:.2f}x IK alone")
        print(line, flush=True)
        if trial in DYNAMICS_WINDOWS:
            activity, start, end = DYNAMICS_WINDOWS[trial]
            wall = _timed(DRAKECAP + ["dynamics", str(out / "kinematics.mot"), "--model", str(out / "model"),
                                      "--activity", activity, "--start", str(start), "--end", str(end),
                                      "-o", str(work / f"dynamics_{trial}"), "--quiet"])
            seconds[f"dynamics {trial}"] = wall
            report = json.loads((work / f"dynamics_{trial}" / "dynamics_report.json").read_text())
            line = (f"dynamics {trial} {start:g}-{end:g} s: {wall:.1f} s, {report['solver']['iterations']} "
                    f"iterations")
            if mediapipe_rate:
                line += (f"; MediaPipe sees 10 s of 30 fps video in {300 / mediapipe_rate:.1f} s: "
                         f"{wall / (300 / mediapipe_rate):.2f}x its time")
            print(line, flush=True)
    return seconds


def _clips(data: Path, work: Path) -> list[Path]:
    """The shared clips there are, and the long clip where FFmpeg can make it."""
    clips = [data / clip for clip in CLIPS if (data / clip).exists()]
    cam01 = data / CLIPS[0]
    if cam01.exists() and shutil.which("ffmpeg"):
        long = work / "cam01_720p_600_frames.mp4"
        subprocess.run(["ffmpeg", "-v", "error", "-y", "-i", str(cam01), "-filter_complex",
                        "[0:v]scale=720:1280,split[a][b];[b]reverse[r];[a][r]concat=n=2:v=1:a=0,"
                        "loop=loop=2:size=200[v]", "-map", "[v]", "-c:v", "libx264", "-pix_fmt", "yuv420p",
                        "-an", str(long)], check=True)
        clips.append(long)
    return clips


def _synthetic_keypoints(subject: Path, tmp: Path) -> dict:
    """trial -> (keypoints.npz, camera.yaml, frames): the default condition's phone, one seed."""
    from dataclasses import replace

    inputs = {}
    for k, trial in enumerate(TRIALS):
        markers = resample(read_trc(subject / "MarkerData" / f"{trial}.trc"), RATE)
        keypoints, camera = phone(keypoints_from_markers(markers), CONDITIONS["default"], np.random.default_rng(k))
        keypoints.save(tmp / f"{trial}.npz")
        replace(camera, R_CW=None, p_CW=None).save(tmp / f"{trial}.yaml")
        inputs[trial] = (tmp / f"{trial}.npz", tmp / f"{trial}.yaml", len(keypoints.times))
    return inputs


def _opensim_ik(data: Path, trial: str, work: Path) -> tuple[float, float] | None:
    """OpenSim's frames per second on the trial: its whole command (benchmarks/opensim_ik.py as a
    process: import, Scale, IK, files) and its IK tool alone; None without opensim."""
    if importlib.util.find_spec("opensim") is None:
        return None
    folder = work / f"opensim_{trial}"
    folder.mkdir()
    command = [sys.executable, str(OPENSIM_IK), str(data), trial, str(folder)]
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    found = re.search(r"frames (\d+) ik_wall_s ([\d.]+)", result.stdout)
    if result.returncode != 0 or not found:
        raise SystemExit(f"{' '.join(command)} failed: {result.stderr.strip().splitlines()[-1:]}")
    frames = int(found[1])
    return frames / wall, frames / float(found[2])


def _timed(command: list[str], check: bool = True) -> float:
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if check and result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed: {result.stderr.strip().splitlines()[-1:]}")
    if not check and not re.search(r"error|drakecap \d", result.stderr + result.stdout):
        raise SystemExit(f"{' '.join(command)}: expected a version or an error line")
    return wall


class _busy:
    """`count` CPU-bound shells for the duration of a with block."""

    def __init__(self, count: int):
        self.count, self.loops = count, []

    def __enter__(self):
        self.loops = [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(self.count)]
        return self

    def __exit__(self, *exc):
        for loop in self.loops:
            loop.kill()
            loop.wait()


if __name__ == "__main__":
    main()
