"""The models that ship with drakecap, loaded by name."""

from __future__ import annotations

from importlib import resources

from drakecap.errors import DrakecapError
from drakecap.models.skeleton import Skeleton

MODELS = {"LaiUhlrich2022": "laiuhlrich2022.yaml"}
DEFAULT_MODEL = "LaiUhlrich2022"


def load_model(name_or_path: str = DEFAULT_MODEL) -> Skeleton:
    """A shipped model by name, or a model definition file or folder."""
    if name_or_path in MODELS:
        with resources.as_file(resources.files("drakecap.models") / "data" / MODELS[name_or_path]) as path:
            return Skeleton.load(path)
    try:
        return Skeleton.load(name_or_path)
    except DrakecapError:
        raise DrakecapError(f"{name_or_path!r} is neither a shipped model "
                            f"({', '.join(MODELS)}) nor a model definition") from None
