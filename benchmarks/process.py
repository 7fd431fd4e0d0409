"""Wall time per stage of `drakecap process`, per 10 s of video, on this machine.

    python benchmarks/process.py [VIDEO ...] [--height 1.65 --mass 60]

Default: the example video (`drakecap setup` fetches the Sports2D demo, 7.7 s, 1768x994,
30 fps, two people). Prints each stage's seconds, the same scaled to 10 s of video, and the
video-to-kinematics total (keypoints + refine + ik) against the target of 60 s per 10 s.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from drakecap.errors import DrakecapError
from drakecap.examples import fetch_example
from drakecap.io.video import video_info
from drakecap.options import ProcessOptions
from drakecap.pipeline import run_process


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("videos", nargs="*", type=Path)
    parser.add_argument("--height", type=float, default=1.65)
    parser.add_argument("--mass", type=float, default=60.0)
    parser.add_argument("--no-dynamics", action="store_true")
    args = parser.parse_args()
    for video in args.videos or [fetch_example()]:
        info = video_info(video)
        seconds = info.frame_count / info.fps
        with tempfile.TemporaryDirectory() as out:
            try:
                summary = run_process(video, out, ProcessOptions(height=args.height, mass=args.mass,
                                                                 dynamics=not args.no_dynamics),
                                      progress=False, log=lambda _: None)
            except DrakecapError as error:          # a failed stage: the others' timings still count
                print(f"{video.name}: {error}")
                summary = json.loads((Path(out) / "summary.json").read_text())
        times = {k: v.get("wall_time_s") for k, v in summary["stages"].items() if v.get("wall_time_s")}
        per10 = {k: v * 10 / seconds for k, v in times.items()}
        kinematics = sum(per10.get(k, 0.0) for k in ("keypoints", "refine", "ik"))
        print(f"{video.name} ({seconds:.1f} s, {info.width}x{info.height}, {info.fps:g} fps, activity "
              f"{summary['activity']['name']}): " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
        print("    per 10 s of video: " + ", ".join(f"{k} {v:.1f} s" for k, v in per10.items())
              + f"; video to kinematics {kinematics:.1f} s (target 60 s)")


if __name__ == "__main__":
    main()
