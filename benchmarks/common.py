"""What the lab-validation benchmarks share: their command line, and the shape of a trial
prepared from another data set."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
from pathlib import Path

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def lab_validation_arguments(description: str, other_trials: tuple[str, ...] = (), opensim: bool = False
                             ) -> tuple[argparse.Namespace, Path | None]:
    """--data and --trials (the subject's, then `other_trials`, from other
    data sets); -> (arguments, the subject folder or None if absent, or if `opensim`, the
    peer, is wanted and not installed)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--trials", nargs="+", default=["walking1", "squats1", "STS1", *other_trials])
    args = parser.parse_args()
    subject = args.data / "mocap/labvalidation_subject4"
    if not subject.is_dir():
        print(f"no lab-validation data at {subject}: nothing to benchmark")
        return args, None
    if opensim and importlib.util.find_spec("opensim") is None:
        print("opensim is not installed (pip install opensim==4.6): no peer to compare with")
        return args, None
    return args, subject


def video_route_parser(description: str, trials: tuple[str, ...], conditions: list[str]) -> argparse.ArgumentParser:
    """--data, --trials (of `trials`) and --conditions (the synthetic phone's, `conditions` by
    default): what the benchmarks that take lab trials through the video route share."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--trials", nargs="+", default=list(trials), choices=trials)
    parser.add_argument("--conditions", nargs="+", default=["default", "left 45", "noise 5 px"],
                        choices=conditions, metavar="CONDITION")
    return parser


@dataclasses.dataclass
class PreparedTrial:
    """A trial from another data set written in LaiUhlrich2022's terms (the
    OpenSim files `ik`, `dynamics` and `id` take), and the subject's mass (kg)."""

    markers: Path
    static: Path
    model: Path
    grf: Path
    loads: Path
    mass: float
