"""What `drakecap process` is asked to do with one video (or several of one take): one object
that the command line builds, `run_process` takes, and `batch` builds from a manifest row and
hands on to the child process it starts (as the command line's own options, `arguments`)."""

from __future__ import annotations

from dataclasses import dataclass

from drakecap.activities import NAMES as ACTIVITIES
from drakecap.config import STAGES
from drakecap.errors import DrakecapError


@dataclass(frozen=True)
class ProcessOptions:
    """The subject (height m, mass kg), what is known of the video (activity, calibration file,
    phone model, the person's pixel X,Y in each video, the dynamics' window in s from the first
    frame; whether a calibration's extrinsics give the vertical), and which stages run
    (`dynamics`, `muscles`, `first`/`last` stage, `force` all of them again; `threads` per
    process, None: the default). Several videos: `offsets` (one per video, frames or seconds ending in s;
    drakecap.sync) or `sync_auto`, and `refine_extrinsics` to let the calibrated cameras move."""

    height: float
    mass: float
    activity: str | None = None
    calibration: str | None = None
    device: str | None = None
    person: tuple[tuple[float, float], ...] | None = None
    window: tuple[float, float] | None = None
    extrinsics: bool = True
    dynamics: bool = True
    muscles: bool = True
    first: str | None = None
    last: str | None = None
    force: bool = False
    threads: int | None = None
    offsets: tuple[str, ...] | None = None
    sync_auto: bool = False
    refine_extrinsics: bool = False

    def __post_init__(self):
        if self.activity is not None and self.activity not in ACTIVITIES:
            raise DrakecapError(f"unknown activity {self.activity!r} (choose from {', '.join(ACTIVITIES)})")
        for given in (self.first, self.last):
            if given is not None and given not in STAGES:
                raise DrakecapError(f"unknown stage {given!r} (stages: {', '.join(STAGES)})")
        if self.offsets is not None and self.sync_auto:
            raise DrakecapError("--offsets and --sync auto: give one or the other")
        if self.window is not None and not 0 <= self.window[0] < self.window[1]:
            raise DrakecapError(f"window {self.window[0]:g}-{self.window[1]:g} s: it must start at 0 s or "
                                f"later and end after it starts")

    def arguments(self) -> list[str]:
        """`drakecap process VIDEO ...`'s options that give these (floats exactly, by repr)."""
        arguments = ["--height", repr(self.height), "--mass", repr(self.mass)]
        for flag, value in (("--activity", self.activity), ("--intrinsics", self.calibration),
                            ("--device", self.device), ("--from", self.first), ("--to", self.last)):
            if value is not None:
                arguments += [flag, value]
        if self.person is not None:
            arguments += ["--person", *(f"{x!r},{y!r}" for x, y in self.person)]
        if self.window is not None:
            arguments += ["--window", repr(self.window[0]), repr(self.window[1])]
        if self.threads is not None:
            arguments += ["--threads", str(self.threads)]
        if self.offsets is not None:
            arguments += ["--offsets", *self.offsets]
        if self.sync_auto:
            arguments += ["--sync", "auto"]
        for flag, given in (("--ignore-extrinsics", not self.extrinsics), ("--no-dynamics", not self.dynamics),
                            ("--no-muscles", not self.muscles), ("--force", self.force),
                            ("--refine-extrinsics", self.refine_extrinsics)):
            if given:
                arguments.append(flag)
        return arguments
