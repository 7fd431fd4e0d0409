"""The Torch stages idle and beside two CPU-bound processes, per thread count.

    python benchmarks/threads.py [--video VIDEO] [--threads 1 2] [--repeats 1]

Runs `drakecap keypoints` and `drakecap refine` on the example video (what `drakecap
setup` fetches) as a user would, each command timed whole, first on an idle machine
and then beside two busy-looping processes (a fair share of two cores among three
processes is 1.5x the idle time). Prints the seconds and the loaded/idle ratio.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HOG = "while True: pass"


def timed(command: list[str], threads: int) -> float:
    env = dict(os.environ, DRAKECAP_THREADS=str(threads))
    start = time.perf_counter()
    subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--video", type=Path, help="default: the example video of drakecap setup")
    parser.add_argument("--height", type=float, default=1.65)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=1, help="runs per figure (the fastest is kept)")
    args = parser.parse_args()
    if args.video is None:
        from drakecap.examples import fetch_example
        args.video = fetch_example()
    drakecap = [sys.executable, "-m", "drakecap.app.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        stages = {
            "keypoints": drakecap + ["keypoints", str(args.video), "-o", str(out / "k"), "--quiet"],
            "refine": drakecap + ["refine", str(out / "k" / "keypoints.npz"), "--camera",
                                  str(out / "k" / "camera.yaml"), "--height", str(args.height),
                                  "--activity", "walking", "-o", str(out / "r"), "--quiet"],
        }
        subprocess.run(stages["keypoints"], check=True, stdout=subprocess.DEVNULL)
        print(f"{args.video.name}, {os.cpu_count()} cores")
        print(f"{'stage':10s} {'threads':>7s} {'idle s':>8s} {'loaded s':>9s} {'ratio':>6s}")
        for name, command in stages.items():
            for threads in args.threads:
                idle = min(timed(command, threads) for _ in range(args.repeats))
                hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2)]
                try:
                    time.sleep(0.5)
                    loaded = min(timed(command, threads) for _ in range(args.repeats))
                finally:
                    for hog in hogs:
                        hog.kill()
                        hog.wait()
                print(f"{name:10s} {threads:7d} {idle:8.1f} {loaded:9.1f} {loaded / idle:6.2f}", flush=True)


if __name__ == "__main__":
    main()
