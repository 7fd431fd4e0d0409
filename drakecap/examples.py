"""The example video the quickstart runs on: the Sports2D demo (BSD-3-Clause), a woman walking
across a park with a man on a box, from the PyPI wheel sports2d==0.8.34; fetched by
`drakecap setup` into the cache."""

from __future__ import annotations

from pathlib import Path

from drakecap.io.cache import cache_dir
from drakecap.io.pypi import fetch

WHEEL = "sports2d==0.8.34"
DEMO = ("Sports2D/Demo/demo.mp4", "d9a66417185647b112304b57093f0c180f37a768e6a14daca75ca541f3b78039")


def example_video() -> Path:
    return cache_dir() / "examples" / "sports2d_demo.mp4"


def fetch_example(log=print) -> Path:
    if not example_video().exists():
        fetch(WHEEL, {str(example_video()): DEMO}, "the example video (9 MB)", log=log)
    return example_video()
