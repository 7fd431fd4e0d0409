"""Settings: `configs/base.yaml` (every setting, its unit and meaning) overridden by
`configs/<activity>.yaml` or by a user's file of the same layout, loaded into typed
dataclasses and validated: an unknown key or a wrong type is a one-line error naming
the file and the key. base.yaml is the one source of every value: the dataclasses
have no defaults."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import yaml

from drakecap.activities import NAMES as ACTIVITIES
from drakecap.errors import DrakecapError

SETTINGS_FILE = "settings.yaml"          # the resolved settings, beside a stage's results
# Mappings whose keys are the user's (coordinate names): an override adds to them.
OPEN_MAPPINGS = ("coordinate_factors",)
STAGES = ("keypoints", "refine", "ik", "dynamics", "muscles")   # drakecap process's stages, in order: OUT/<stage>/


@dataclass
class DynamicsWeights:
    coordinates: float
    speeds: float
    accelerations: float
    effort: float
    com_vertical_acceleration: float


@dataclass
class DynamicsConfig:
    knots_per_second: float
    filter_hz: float
    max_iterations: int
    weights: DynamicsWeights
    coordinate_factors: dict[str, float]
    padding_s: float
    contact_stiffness_factor: float


@dataclass
class ShapeWeights:
    """Stage 1 of the refinement: body shape and camera extrinsics, pose held."""

    reprojection: float
    height: float
    shape: float
    keypoint_shift: float


@dataclass
class PoseWeights:
    """Stage 2: pose, root translation and camera, shape held."""

    reprojection: float
    camera: float
    foot_velocity: float
    foot_slide: float
    flat_floor: float
    ballistic: float
    foot_roll: float
    smoothness: float
    lumbopelvic: float
    pose_prior: float


@dataclass
class MuscleWeights:
    activations: float
    reserves: float


@dataclass
class MusclesConfig:
    """The muscle redundancy problem (solvers/muscle_redundancy.py)."""

    min_activation: float
    activation_s: float
    deactivation_s: float
    reserve_optimal_Nm: float
    reserve_flag: float
    activation_dynamics: bool
    passive_forces: bool
    compliant_tendons: list[str]
    weights: MuscleWeights


REFINE_SOLVERS = ("gauss-newton", "lbfgs")


@dataclass
class RefineConfig:
    """`solver`: "gauss-newton" or "lbfgs" (solvers/least_squares.py); `iterations`: its
    most iterations per stage; `unswap_sides`: undo the network's left/right swaps
    (drakecap/body/fit.py side_swaps); `contact_level_gap_m`: contact bouts this much apart in
    height stand on levels of their own (a box, a step; 0: one floor)."""

    filter_hz: float
    unswap_sides: bool
    contact_level_gap_m: float
    stage1: ShapeWeights
    stage2: PoseWeights
    solver: str
    iterations: int

    def __post_init__(self):
        if self.solver not in REFINE_SOLVERS:
            raise DrakecapError(f"refine solver {self.solver!r}: choose from {', '.join(REFINE_SOLVERS)}")


@dataclass
class ActivityConfig:
    dynamics: DynamicsConfig
    refine: RefineConfig
    muscles: MusclesConfig


def load_config(activity_or_path: str) -> ActivityConfig:
    """configs/base.yaml overridden by an activity's shipped settings or by a settings file."""
    if activity_or_path in ACTIVITIES:
        overrides = _shipped(f"{activity_or_path}.yaml")
        where = f"configs/{activity_or_path}.yaml"
    else:
        path = Path(activity_or_path)
        if not path.is_file():
            raise DrakecapError(f"{activity_or_path!r} is neither an activity "
                                f"({', '.join(ACTIVITIES)}) nor a settings file")
        overrides, where = _read(path), str(path)
    return _build(ActivityConfig, _merged(_shipped("base.yaml"), overrides, where), where)


def settings_dict(config) -> dict:
    """A loaded config as plain data: what a stage writes beside its results and hashes."""
    return dataclasses.asdict(config)


def write_settings(path, section: str, config) -> None:
    """The resolved settings a stage ran with, as `section:` of a settings file (which
    `--config` reads back)."""
    Path(path).write_text(yaml.safe_dump({section: settings_dict(config)}, sort_keys=False))


def _shipped(name: str) -> dict:
    source = resources.files("drakecap.configs") / name
    with resources.as_file(source) as path:
        return _read(path)


def _merged(base: dict, overrides, where: str) -> dict:
    """base with `overrides` laid over it, mapping by mapping."""
    if overrides is None:
        return base
    if not isinstance(overrides, dict):
        raise DrakecapError(f"{where}: expected a mapping, found {type(overrides).__name__}")
    merged = dict(base)
    for key, value in overrides.items():
        if key not in base:
            raise DrakecapError(f"{where}: unknown key {key!r} (known: {', '.join(base)})")
        if key in OPEN_MAPPINGS and isinstance(value, dict):
            merged[key] = {**base[key], **value}
        elif isinstance(base[key], dict) and isinstance(value, dict):
            merged[key] = _merged(base[key], value, f"{where}: {key}")
        else:
            merged[key] = value
    return merged


def _read(path: Path):
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(error, "problem", None) or "unreadable"
        raise DrakecapError(f"{path}: not valid YAML ({where}{problem})") from None


def _build(cls, data, where: str):
    """data (from YAML) -> an instance of dataclass `cls`, checked field by field."""
    if not isinstance(data, dict):
        raise DrakecapError(f"{where}: expected a mapping, found {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise DrakecapError(f"{where}: unknown key {unknown[0]!r} "
                            f"(known: {', '.join(fields)})")
    values = {}
    for name, f in fields.items():
        key = f"{where}: {name}"
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise DrakecapError(f"{key} is missing")
            continue
        values[name] = _value(hints[name], data[name], key)
    return cls(**values)


def _value(hint, value, key):
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, key)
    if typing.get_origin(hint) is list:
        if not isinstance(value, list):
            raise DrakecapError(f"{key} must be a list")
        (item_type,) = typing.get_args(hint)
        return [_value(item_type, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if typing.get_origin(hint) is dict:
        if not isinstance(value, dict):
            raise DrakecapError(f"{key} must be a mapping")
        _, value_type = typing.get_args(hint)
        return {str(k): _value(value_type, v, f"{key}.{k}") for k, v in value.items()}
    if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint is str and isinstance(value, str):
        return value
    if hint is bool and isinstance(value, bool):
        return value
    raise DrakecapError(f"{key} must be {hint.__name__}, found {value!r}")
