"""The declarative skeleton definition: bodies, joints, coordinates, markers.

A `Skeleton` is plain data (it round-trips through YAML) and knows nothing of
Drake; `drakecap.models.plant.build_plant` turns it into a MultibodyPlant.

Frames (Drake monogram notation):
    G  OpenSim's ground (Y up). The plant welds it to Drake's world W (Z up).
    P  a joint's parent body,  F  the joint frame fixed on P.
    C  a joint's child body,   M  the joint frame fixed on C.
    B  any body, Bcm its centre of mass.
A joint's motion maps F onto M through its `motions`, applied in order, each
about or along an axis expressed in the frame reached so far (OpenSim's
body-fixed convention). Units: metres, kilograms, radians.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError

SKELETON_FILE = "model.yaml"


@dataclass
class Pose:
    """A rigid transform: `translation` (m) and Drake roll-pitch-yaw (rad).

    Roll-pitch-yaw is Drake's `RollPitchYaw`: R = Rz(yaw) Ry(pitch) Rx(roll).
    """

    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class Geometry:
    """A visual shape fixed on a body, in the body frame B.

    kind "capsule": the segment `p_BA`-`p_BZ` with `radius`.
    kind "ellipsoid": centred at `p_BA` with semi-axes `radii` along B's axes.
    """

    kind: str
    p_BA: list[float]
    p_BZ: list[float] | None = None
    radius: float | None = None
    radii: list[float] | None = None


@dataclass
class Body:
    """A rigid body: mass (kg), `p_BBcm` (m), central inertia (kg m^2).

    `inertia` is [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about Bcm, expressed in B.
    """

    name: str
    mass: float
    p_BBcm: list[float]
    inertia: list[float]
    geometry: list[Geometry] = field(default_factory=list)
    note: str = ""


@dataclass
class Motion:
    """One elementary motion of a joint: "revolute" or "prismatic" along
    `axis` (unit vector in the frame reached so far), driven by `coordinate`.

    Without `function` the motion's amount is the coordinate's value. With
    one, the amount is the natural cubic spline through `function["x"]`
    (coordinate values) and `function["y"]` (rad or m): OpenSim's coupled
    motions, such as the Walker knee's, kept exactly.
    """

    kind: str
    axis: list[float]
    coordinate: str
    function: dict[str, list[float]] | None = None


@dataclass
class Joint:
    name: str
    parent: str
    child: str
    X_PF: Pose
    X_CM: Pose
    motions: list[Motion] = field(default_factory=list)
    note: str = ""


@dataclass
class Coordinate:
    """A generalised coordinate; `range` in rad or m, as `kind` says."""

    name: str
    kind: str
    range: list[float]
    default: float = 0.0
    locked_for_ik: bool = False


@dataclass
class Marker:
    """A marker at `p_BM` (m) on `body`; `weight` is its IK weight."""

    name: str
    body: str
    p_BM: list[float]
    weight: float = 1.0


@dataclass
class Measurement:
    """A scaling measurement (OpenSim Scale tool): the mean ratio of
    experimental to model distance over `marker_pairs` scales `bodies`
    along `axes` (a subset of "XYZ")."""

    name: str
    marker_pairs: list[list[str]]
    bodies: list[str]
    axes: str


@dataclass
class StaticPoseTask:
    """Targets for the static pose used to place markers: coordinate
    values (rad or m) with weights, and per-marker weights."""

    coordinate_targets: dict[str, list[float]] = field(default_factory=dict)
    marker_weights: dict[str, float] = field(default_factory=dict)


@dataclass
class ContactSphere:
    """A foot-ground contact sphere fixed on `body` at p_BS (m) with `radius` (m)."""

    name: str
    body: str
    p_BS: list[float]
    radius: float


@dataclass
class ContactModel:
    """Smooth Hunt-Crossley spheres against the floor: stiffness N/m,
    dissipation s/m, friction coefficients, transition velocity m/s."""

    spheres: list[ContactSphere] = field(default_factory=list)
    stiffness: float = 1e6
    dissipation: float = 2.0
    static_friction: float = 0.8
    dynamic_friction: float = 0.8
    viscous_friction: float = 0.5
    transition_velocity: float = 0.2


@dataclass
class PathPoint:
    """A fixed point of a muscle's path, at `p_BP` (m) on `body`."""

    body: str
    p_BP: list[float]


@dataclass
class WrapCylinder:
    """A cylinder of `radius` (m) that muscle paths may wrap over, fixed on `body`.

    X_BW places the cylinder frame W on the body: its axis is z_W, centred at W's origin,
    `length` (m) long. `quadrant` ("all", "x", "-x", "y", "-y") is the side of the cylinder
    a path may touch (OpenSim's WrapCylinder quadrant)."""

    name: str
    body: str
    X_BW: Pose
    radius: float
    length: float
    quadrant: str = "all"


@dataclass
class PathWrap:
    """A wrap cylinder checked against a muscle's path, between its path points `first` and
    `last` (0-based, inclusive; None: the path's ends), as OpenSim's PathWrap range."""

    cylinder: str
    first: int | None = None
    last: int | None = None


@dataclass
class Muscle:
    """A muscle-tendon unit (Hill type) along a path of fixed points.

    `wraps` are the wrap cylinders its path is checked against, in order (OpenSim's
    PathWrapSet). Forces in N, lengths in m, the pennation
    angle at optimal fibre length in rad, the maximum contraction velocity in optimal
    fibre lengths per second; `passive_strain` the fibre strain at which the passive force
    is the maximum isometric force, `fiber_damping` the damping force per normalised fibre
    speed, in maximum isometric forces; `active_width_scale` widens the active force-length
    curve about its peak (DeGrooteFregly2016Muscle's active_force_width_scale)."""

    name: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_at_optimal: float
    points: list[PathPoint]
    wraps: list[PathWrap] = field(default_factory=list)
    max_contraction_velocity: float = 10.0
    passive_strain: float = 0.6
    fiber_damping: float = 0.0
    active_width_scale: float = 1.0


@dataclass
class Skeleton:
    """A whole model. `height` is the standing height (m) the geometry
    represents; `gravity` (m/s^2) is expressed in ground G; `scale_factors`
    records what scaling produced it."""

    name: str
    height: float
    bodies: list[Body]
    joints: list[Joint]
    coordinates: list[Coordinate]
    markers: list[Marker]
    measurements: list[Measurement] = field(default_factory=list)
    static_pose: StaticPoseTask = field(default_factory=StaticPoseTask)
    gravity: list[float] = field(default_factory=lambda: [0.0, -GRAVITY, 0.0])
    contact: ContactModel = field(default_factory=ContactModel)
    scale_factors: dict[str, list[float]] = field(default_factory=dict)
    source: str = ""
    wrap_cylinders: list[WrapCylinder] = field(default_factory=list)
    muscles: list[Muscle] = field(default_factory=list)

    @property
    def mass(self) -> float:
        return float(sum(body.mass for body in self.bodies))

    def body(self, name: str) -> Body:
        return _by_name(self.bodies, name, "body")

    def coordinate(self, name: str) -> Coordinate:
        return _by_name(self.coordinates, name, "coordinate")

    def marker(self, name: str) -> Marker:
        return _by_name(self.markers, name, "marker")

    def muscle(self, name: str) -> Muscle:
        return _by_name(self.muscles, name, "muscle")

    def wrap_cylinder(self, name: str) -> WrapCylinder:
        return _by_name(self.wrap_cylinders, name, "wrap cylinder")

    def save(self, path: str | Path) -> Path:
        """Writes the skeleton as YAML; a folder gets `model.yaml` inside."""
        path = Path(path)
        if path.suffix not in (".yaml", ".yml"):
            path = path / SKELETON_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        text = yaml.dump(_to_plain(dataclasses.asdict(self)), Dumper=_FlowListDumper,
                         sort_keys=False, width=100)
        path.write_text(text)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Skeleton":
        """Reads a skeleton YAML file, or `model.yaml` in a folder."""
        path = Path(path)
        if path.is_dir():
            path = path / SKELETON_FILE
        if not path.is_file():
            raise DrakecapError(f"no model definition at {path}")
        try:
            data = yaml.load(path.read_text(), Loader=_Loader)
            return _skeleton_from_dict(data)
        except (yaml.YAMLError, TypeError, KeyError) as error:
            raise DrakecapError(f"{path} is not a valid model definition: {error}") from None


def _by_name(items, name, what):
    for item in items:
        if item.name == name:
            return item
    raise DrakecapError(f"the model has no {what} named {name!r}")


# libyaml's parser and emitter where PyYAML has them (its wheels do): the model file takes
# 0.42 s to read in Python's, 0.07 s in libyaml's, in every command that loads a model.
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _FlowListDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """Writes short lists of numbers or names on one line: [x, y, z]."""


def _represent_list(dumper, items):
    flow = all(not isinstance(item, (list, dict)) for item in items)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", items, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)


def _to_plain(value):
    """Makes numpy scalars and arrays YAML-safe Python values."""
    if isinstance(value, dict):
        return {key: _to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_to_plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _skeleton_from_dict(data: dict) -> Skeleton:
    def pose(d):
        return Pose(**d)

    bodies = [
        Body(**{**b, "geometry": [Geometry(**g) for g in b.get("geometry", [])]})
        for b in data["bodies"]
    ]
    joints = [
        Joint(**{**j, "X_PF": pose(j["X_PF"]), "X_CM": pose(j["X_CM"]),
                 "motions": [Motion(**m) for m in j.get("motions", [])]})
        for j in data["joints"]
    ]
    return Skeleton(
        name=data["name"],
        height=data["height"],
        bodies=bodies,
        joints=joints,
        coordinates=[Coordinate(**c) for c in data["coordinates"]],
        markers=[Marker(**m) for m in data["markers"]],
        measurements=[Measurement(**m) for m in data.get("measurements", [])],
        static_pose=StaticPoseTask(**data.get("static_pose", {})),
        gravity=data.get("gravity", [0.0, -GRAVITY, 0.0]),
        contact=contact_model_from_dict(data.get("contact", {})),
        scale_factors=data.get("scale_factors", {}),
        source=data.get("source", ""),
        wrap_cylinders=[WrapCylinder(**{**w, "X_BW": pose(w["X_BW"])})
                        for w in data.get("wrap_cylinders", [])],
        muscles=[Muscle(**{**m, "points": [PathPoint(**p) for p in m["points"]],
                          "wraps": [PathWrap(**w) for w in m.get("wraps", [])]})
                 for m in data.get("muscles", [])],
    )


def contact_model_from_dict(data: dict) -> ContactModel:
    spheres = [ContactSphere(**sphere) for sphere in data.get("spheres", [])]
    parameters = {key: float(value) for key, value in data.items() if key != "spheres"}
    return ContactModel(spheres=spheres, **parameters)
