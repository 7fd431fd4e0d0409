"""Activities: what a clip shows, which parts of it the dynamics simulates, what is measured
there and which quality flags apply.

An activity is one module of this package, holding an `ACTIVITY` (an `activities.base.Activity`),
and its settings, `configs/<name>.yaml` over `configs/base.yaml`; nothing else names it. The
names are known without importing the modules (nor NumPy, which the command line loads only
after it has set the BLAS's threads); `ACTIVITIES` imports them on first use.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from pathlib import Path

from drakecap.errors import DrakecapError

_SHARED = {"base", "measures"}       # this package's modules that are no activity
NAMES = tuple(sorted(module.name for module in pkgutil.iter_modules(__path__) if module.name not in _SHARED))


@functools.cache
def _discovered() -> dict:
    found = [importlib.import_module(f"{__name__}.{name}").ACTIVITY for name in NAMES]
    return {activity.name: activity for activity in sorted(found, key=lambda a: a.detection_order)}


def __getattr__(name: str):
    if name == "ACTIVITIES":                 # {name: Activity}, in detection order
        return _discovered()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get_activity(name: str):
    """The Activity of that name."""
    if name not in NAMES:
        raise DrakecapError(f"unknown activity {name!r} (choose from {', '.join(NAMES)})")
    return _discovered()[name]


def detect_activity(keypoints: Path, given: str | None):
    """(Activity, the evidence for it) from the motion of BlazePose's landmarks in the
    keypoints file at `keypoints`, unless the user named it: the first, in detection order,
    whose `detect` takes the motion."""
    if given is not None:
        return get_activity(given), "given with --activity"
    from drakecap.activities.base import ImageMotion
    from drakecap.io.keypoints_file import Keypoints

    motion = ImageMotion.from_keypoints(Keypoints.load(keypoints))
    if motion is None:
        return _discovered()["other"], "too few usable frames to tell"
    return next(a for a in _discovered().values() if a.detect(motion)), motion.evidence()
