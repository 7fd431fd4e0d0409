"""`drakecap batch` of copies of one video, with 1 and with 2 workers, against one `process`.

    python benchmarks/batch.py [--video VIDEO] [--copies 4] [--workers 1 2] [--to STAGE]

Runs `drakecap process` once on the video (the example video of `drakecap setup` by
default), then `drakecap batch` over a manifest of `--copies` copies of it (each its own
video id, so each is processed from scratch) with each worker count, every command timed
whole. Prints the batch's wall time, the time per video, the speed-up over one worker and
the per-video time against the single `process`. Peak memory per video process is read
from /usr/bin/time where it exists.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(command: list[str], cwd: Path) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=False, cwd=cwd, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def peak_memory_gb(command: list[str], cwd: Path) -> float | None:
    if not Path("/usr/bin/time").exists():
        return None
    run = subprocess.run(["/usr/bin/time", "-v", *command], cwd=cwd, capture_output=True, text=True)
    found = re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr)
    return int(found.group(1)) / 1024**2 if found else None


def stage_times(folder: Path) -> dict[str, float]:
    """Seconds per stage, from the folder's summary.json (empty where it has none)."""
    summary = folder / "summary.json"
    if not summary.is_file():
        return {}
    stages = json.loads(summary.read_text())["stages"]
    return {name: stage["wall_time_s"] for name, stage in stages.items() if "wall_time_s" in stage}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--video", type=Path, help="default: the example video of drakecap setup")
    parser.add_argument("--height", type=float, default=1.65)
    parser.add_argument("--mass", type=float, default=60.0)
    parser.add_argument("--copies", type=int, default=4)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--to", help="stop each video after this stage (default: all, dynamics included)")
    args = parser.parse_args()
    if args.video is None:
        from drakecap.examples import fetch_example
        args.video = fetch_example()
    drakecap = [sys.executable, "-m", "drakecap.app.cli"]
    stop = ["--to", args.to] if args.to else []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        single = drakecap + ["process", str(args.video.resolve()), "--height", str(args.height), "--mass",
                             str(args.mass), "-o", str(tmp / "single"), "--quiet", *stop]
        memory = peak_memory_gb(single, tmp)
        shutil.rmtree(tmp / "single", ignore_errors=True)
        one = timed(single, tmp)
        stages = stage_times(tmp / "single")
        manifest = tmp / "study.csv"
        with open(manifest, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["id", "video", "height", "mass"])
            for k in range(args.copies):
                writer.writerow([f"copy{k + 1}", str(args.video.resolve()), args.height, args.mass])
        print(f"{args.video.name}, {len(os.sched_getaffinity(0))} cores, {args.copies} copies"
              f"{', to ' + args.to if args.to else ', every stage'}")
        print(f"single process: {one:.1f} s ({', '.join(f'{k} {v:.1f}' for k, v in stages.items())})"
              + (f", peak memory {memory:.2f} GB" if memory else ""))
        print(f"{'workers':>7s} {'batch s':>8s} {'s/video':>8s} {'speed-up':>8s} {'vs process':>10s} {'failed':>6s}"
              "  stages, mean s per video")
        first = None
        for workers in args.workers:
            out = tmp / f"batch{workers}"
            wall = timed(drakecap + ["batch", str(manifest), "-o", str(out), "--workers", str(workers),
                                     "--quiet", *stop], tmp)
            with open(out / "batch_summary.csv", newline="") as f:
                failed = sum(row["status"] != "done" for row in csv.DictReader(f))
            first = first or wall
            per_stage = [stage_times(out / f"copy{k + 1}") for k in range(args.copies)]
            means = {name: sum(t.get(name, 0.0) for t in per_stage) / args.copies for name in stages}
            print(f"{workers:7d} {wall:8.1f} {wall / args.copies:8.1f} {first / wall:7.2f}x "
                  f"{wall / args.copies / one:9.2f}x {failed:6d}  "
                  + ", ".join(f"{k} {v:.1f}" for k, v in means.items()))


if __name__ == "__main__":
    main()
