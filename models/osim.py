"""Converts an OpenSim model (.osim) and its set-up files into a `Skeleton`.

Supported, and how:
- Bodies: mass, mass centre, inertia. Ground is OpenSim's ground G.
- Joints: WeldJoint; PinJoint (about Z of the joint frames); SliderJoint
  (along X); GimbalJoint (body-fixed X, Y, Z); CustomJoint whose transform
  axes are Constant or LinearFunction (slope +-1, no offset on a rotation),
  one coordinate per axis. Translations are applied in F, then rotations in
  order, each about its axis in the frame reached so far (OpenSim's rule).
- CustomJoint axes that are other functions (Polynomial, SimmSpline,
  NaturalCubicSpline, Multiplier, Linear with another slope) of one
  coordinate, such as the Walker knee's off-axis rotations and translations:
  each becomes its own 1-DOF Drake joint whose position is a spline of the
  driving coordinate (`Motion.function`). The plant then has more positions
  than the skeleton has coordinates; `SkeletonPlant.q_from_coordinates`
  fills them in, so the kinematics are OpenSim's, not an approximation.
- Coordinates driven by a CoordinateCouplerConstraint (the patella's
  `knee_angle_r_beta`): the coupler is composed into the spline, so the
  patella moves with the knee angle.
- Markers from the model's MarkerSet and from a marker-set file; IK weights
  from an IK set-up file; measurements and the static-pose tasks from a
  Scale set-up file.
A Scale set-up marker pair that joins a right and a left body, in a measurement
whose other pairs stay on one side, is taken for a typo and dropped (warned).
Rejected with a message: BallJoint, FreeJoint, EllipsoidJoint, PlanarJoint and
other joint types; an axis driven by two coordinates; constant non-zero
rotations inside a CustomJoint.
- Muscles (any `*Muscle` with a GeometryPath of fixed PathPoints): the Hill parameters
  and the path; WrapCylinders on bodies, with each path's PathWraps and their ranges.
  Rejected with a message: ConditionalPathPoint, MovingPathPoint and wrap surfaces other
  than cylinders (spheres, ellipsoids, tori), which the muscle geometry does not compute.
Contact geometry and meshes are not read.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.io.xml_files import parse_xml
from drakecap.models.geometry import default_geometry
from drakecap.models.skeleton import (
    Body, ContactModel, Coordinate, Joint, Marker, Measurement, Motion, Muscle, PathPoint, PathWrap,
    Pose, Skeleton, StaticPoseTask, WrapCylinder, contact_model_from_dict)

log = logging.getLogger(__name__)
GROUND = "ground"
# Knots of the splines that carry coupled motions over their coordinate's
# range: a quartic (the Walker knee's) is then interpolated to ~1e-9 m.
_SPLINE_KNOTS = 61


def convert_osim(osim_path: str | Path, *, marker_set: str | Path | None = None,
                 ik_setup: str | Path | None = None, scale_setup: str | Path | None = None,
                 contact: str | Path | None = None, height: float = 1.70,
                 locked_for_ik: tuple[str, ...] = (), extra_markers: str | Path | None = None) -> Skeleton:
    """Reads an .osim model (and optional set-up files) into a `Skeleton`.

    `contact` is a YAML file with a `contact:` section (foot spheres and
    their parameters, as `opencap_foot_contact.yaml`); `height` is the
    standing height (m) of the person the model represents; `locked_for_ik`
    names coordinates that IK holds at their default; `extra_markers` is a YAML file
    with a `markers:` list (name, body, p_BM, weight) added after the set-up's weights, as
    `monocular_markers.yaml`.
    """
    model = _parse(osim_path, "Model")
    coupled = _coupled_coordinates(model)
    ranges = {c.get("name"): tuple(_floats(c.findtext("range"), 2)) for c in model.iter("Coordinate")}
    identity_used: set[str] = set()
    bodies = [_body(element) for element in _objects(model, "BodySet")]
    joints, coordinates = [], []
    for element in _objects(model, "JointSet"):
        joint, joint_coordinates = _joint(element, coupled, ranges, identity_used)
        joints.append(joint)
        coordinates += [c for c in joint_coordinates if c.name not in coupled]
    for coordinate in coordinates:
        coordinate.locked_for_ik = coordinate.name in locked_for_ik
    markers = _markers(model.find("MarkerSet"))
    if marker_set is not None:
        markers.update(_markers(_parse(marker_set, "MarkerSet")))
    skeleton = Skeleton(name=model.get("name", Path(osim_path).stem), height=height,
                        bodies=bodies, joints=joints, coordinates=coordinates,
                        markers=list(markers.values()),
                        gravity=_floats(model.findtext("gravity", f"0 {-GRAVITY} 0"), 3).tolist(),
                        source=f"converted by drakecap from {Path(osim_path).name}",
                        wrap_cylinders=[])
    skeleton.wrap_cylinders, inactive = _wrap_cylinders(model)
    skeleton.muscles = _muscles(model, skeleton, inactive)
    if ik_setup is not None:
        weights = _marker_weights(_parse(ik_setup, "InverseKinematicsTool"))
        for marker in skeleton.markers:
            marker.weight = weights.get(marker.name, 0.0)
    if extra_markers is not None:
        skeleton.markers += _extra_markers(extra_markers, skeleton)
    if scale_setup is not None:
        tool = _parse(scale_setup, "ScaleTool")
        skeleton.measurements = _same_side_pairs(_measurements(tool), skeleton)
        skeleton.static_pose = _static_pose(tool.find("MarkerPlacer"))
    if contact is not None:
        skeleton.contact = _contact(contact, skeleton)
    for body in skeleton.bodies:
        body.geometry = default_geometry(skeleton, body.name)
    return skeleton


def _contact(path, skeleton: Skeleton) -> ContactModel:
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"no such file: {path}")
    try:
        model = contact_model_from_dict(yaml.safe_load(path.read_text())["contact"])
    except (yaml.YAMLError, KeyError, TypeError) as error:
        raise DrakecapError(f"{path}: not a contact definition ({error})") from None
    bodies = {b.name for b in skeleton.bodies}
    for sphere in model.spheres:
        if sphere.body not in bodies:
            raise DrakecapError(f"{path}: sphere {sphere.name} is on {sphere.body!r}, "
                                "which the model lacks")
    return model


# --- Muscles ---------------------------------------------------------------------

_PATH_POINT_TYPES = {"PathPoint"}
_UNSUPPORTED_PATH_POINTS = {"ConditionalPathPoint", "MovingPathPoint"}
_QUADRANTS = {"all", "x", "-x", "y", "-y"}      # after "+x" -> "x"


def _wrap_cylinders(model: ET.Element) -> tuple[list[WrapCylinder], set[str]]:
    """The active wrap cylinders, and the names of the inactive ones (paths skip those)."""
    cylinders, inactive = [], set()
    for body in [*_objects(model, "BodySet"), *model.iter("Ground")]:
        for element in _objects(body, "WrapObjectSet"):
            name = element.get("name")
            if element.tag != "WrapCylinder":
                raise DrakecapError(f"wrap object {name} is a {element.tag}: only WrapCylinder "
                                    "is supported")
            if (element.findtext("active") or "true").strip() == "false":
                inactive.add(name)
                continue
            quadrant = (element.findtext("quadrant") or "all").strip().lower().replace("+", "")
            if quadrant not in _QUADRANTS:
                raise DrakecapError(f"wrap cylinder {name}: unknown quadrant {quadrant!r}")
            X_BW = _transform(_rotation_XYZ(_floats(element.findtext("xyz_body_rotation") or "0 0 0", 3)),
                              _floats(element.findtext("translation") or "0 0 0", 3))
            cylinders.append(WrapCylinder(
                name=name, body="ground" if body.tag == "Ground" else body.get("name"),
                X_BW=_pose(X_BW), radius=float(element.findtext("radius")),
                length=float(element.findtext("length") or 1.0), quadrant=quadrant))
    return cylinders, inactive


def _muscles(model: ET.Element, skeleton: Skeleton, inactive: set[str]) -> list[Muscle]:
    bodies = {b.name for b in skeleton.bodies} | {"ground"}
    cylinders = {w.name for w in skeleton.wrap_cylinders}
    muscles = []
    for element in _objects(model, "ForceSet"):
        if not element.tag.endswith("Muscle"):
            continue
        name = element.get("name")
        path = element.find("GeometryPath")
        if path is None:
            raise DrakecapError(f"muscle {name}: no GeometryPath")
        points = []
        for point in _objects(path, "PathPointSet"):
            if point.tag in _UNSUPPORTED_PATH_POINTS:
                raise DrakecapError(f"muscle {name}: {point.tag} {point.get('name')} is not supported "
                                    "(only fixed PathPoints)")
            if point.tag not in _PATH_POINT_TYPES:
                raise DrakecapError(f"muscle {name}: unknown path point type {point.tag}")
            body = _body_name(point.findtext("socket_parent_frame") or point.findtext("body") or "")
            if body not in bodies:
                raise DrakecapError(f"muscle {name}: path point on {body!r}, which the model lacks")
            points.append(PathPoint(body=body, p_BP=_floats(point.findtext("location"), 3).tolist()))
        if len(points) < 2:
            raise DrakecapError(f"muscle {name}: a path needs two points at least")
        wraps = []
        for wrap in _objects(path, "PathWrapSet"):
            cylinder = (wrap.findtext("wrap_object") or "").strip()
            if cylinder in inactive:
                continue
            if cylinder not in cylinders:
                raise DrakecapError(f"muscle {name}: wraps over {cylinder!r}, which is not an active "
                                    "wrap cylinder of the model")
            start, end = (int(v) for v in _floats(wrap.findtext("range") or "-1 -1", 2))
            wraps.append(PathWrap(cylinder=cylinder, first=start - 1 if start >= 1 else None,
                                  last=end - 1 if end >= 1 else None))

        def number(tag, default=None):
            text = element.findtext(tag)
            if text is None:
                if default is None:
                    raise DrakecapError(f"muscle {name}: no <{tag}>")
                return default
            return float(text)

        muscles.append(Muscle(
            name=name, max_isometric_force=number("max_isometric_force"),
            optimal_fiber_length=number("optimal_fiber_length"),
            tendon_slack_length=number("tendon_slack_length"),
            pennation_at_optimal=number("pennation_angle_at_optimal", 0.0),
            max_contraction_velocity=number("max_contraction_velocity", 10.0),
            passive_strain=_passive_strain(element), fiber_damping=number("fiber_damping", 0.0),
            active_width_scale=number("active_force_width_scale", 1.0),
            points=points, wraps=wraps))
    return muscles


def _passive_strain(element: ET.Element) -> float:
    """The fibre strain at one normalised passive force, wherever the muscle type keeps it
    (as DeGrooteFregly2016Muscle::replaceMuscles reads it)."""
    for path in ("FiberForceLengthCurve/strain_at_one_norm_force", "FmaxMuscleStrain",
                 "passive_fiber_strain_at_one_norm_force"):
        text = element.findtext(path)
        if text is not None:
            return float(text)
    return 0.6


# --- XML helpers -------------------------------------------------------------

def _parse(path, tag) -> ET.Element:
    root = parse_xml(path)
    element = root if root.tag == tag else root.find(f".//{tag}")
    if element is None:
        raise DrakecapError(f"{path}: no <{tag}> element")
    return element


def _objects(parent: ET.Element, set_tag: str) -> list[ET.Element]:
    objects = parent.find(f"{set_tag}/objects")
    return list(objects) if objects is not None else []


def _floats(text: str | None, n: int | None = None) -> np.ndarray:
    values = np.array([float(v) for v in (text or "").split()])
    if n is not None and values.size != n:
        raise DrakecapError(f"expected {n} numbers, found {text!r}")
    return values


def _body_name(path: str) -> str:
    """'/bodyset/femur_r', 'femur_r', '../femur_r', '/ground' -> body name."""
    return path.strip().rstrip("/").split("/")[-1]


# --- Bodies and markers --------------------------------------------------------

def _body(element: ET.Element) -> Body:
    inertia, note = _physical_inertia(_floats(element.findtext("inertia"), 6))
    return Body(name=element.get("name"), mass=float(element.findtext("mass")),
                p_BBcm=_floats(element.findtext("mass_center"), 3).tolist(),
                inertia=inertia.tolist(), note=note)


def _physical_inertia(I6: np.ndarray) -> tuple[np.ndarray, str]:
    """Raises principal moments that break the triangle inequality (OpenSim
    accepts them, Drake rejects them) just enough to satisfy it."""
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = I6
    I = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    moments, axes = np.linalg.eigh(I)
    if moments[0] + moments[1] >= moments[2]:
        return I6, ""
    scale = moments[2] / (moments[0] + moments[1])
    fixed = moments.copy()
    fixed[:2] *= scale
    I = axes @ np.diag(fixed) @ axes.T
    note = (f"inertia {I6[:3].tolist()} breaks the triangle inequality: the two "
            f"smaller principal moments were multiplied by {scale:.3f}")
    return np.array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]), note


def _markers(marker_set: ET.Element | None) -> dict[str, Marker]:
    if marker_set is None:
        return {}
    markers = {}
    for element in marker_set.iter("Marker"):
        frame = element.findtext("socket_parent_frame") or element.findtext("body")
        markers[element.get("name")] = Marker(
            name=element.get("name"), body=_body_name(frame),
            p_BM=_floats(element.findtext("location"), 3).tolist())
    return markers


def _extra_markers(path, skeleton: Skeleton) -> list[Marker]:
    try:
        entries = yaml.safe_load(Path(path).read_text())["markers"]
        markers = [Marker(name=e["name"], body=e["body"], p_BM=[float(v) for v in e["p_BM"]],
                          weight=float(e["weight"])) for e in entries]
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as error:
        raise DrakecapError(f"{path}: not a marker list ({error})") from None
    bodies = {b.name for b in skeleton.bodies}
    existing = {m.name for m in skeleton.markers}
    for marker in markers:
        if marker.body not in bodies or marker.name in existing:
            raise DrakecapError(f"{path}: marker {marker.name} is on no body of the model or already in it")
    return markers


def _marker_weights(tool: ET.Element) -> dict[str, float]:
    return {task.get("name"): float(task.findtext("weight"))
            for task in tool.iter("IKMarkerTask")
            if task.findtext("apply", "true").strip() == "true"}


def _measurements(tool: ET.Element) -> list[Measurement]:
    measurements = []
    for element in tool.iter("Measurement"):
        if element.findtext("apply", "true").strip() != "true":
            continue
        pairs = [pair.findtext("markers").split() for pair in element.iter("MarkerPair")]
        scales = [(scale.get("name"), "".join(scale.findtext("axes").split()))
                  for scale in element.iter("BodyScale")]
        axes = {a for _, a in scales}
        if len(axes) != 1:
            raise DrakecapError(f"measurement {element.get('name')}: bodies scale different axes")
        measurements.append(Measurement(name=element.get("name"), marker_pairs=pairs,
                                        bodies=[name for name, _ in scales], axes=axes.pop()))
    return measurements


def _same_side_pairs(measurements: list[Measurement], skeleton: Skeleton) -> list[Measurement]:
    """In a measurement of one-sided pairs, drops a pair that joins a right
    body to a left one: a typo such as OpenCap's R_wrist_radius-L_elbow_med,
    whose distance depends on posture. Measurements made only of such pairs
    (hip centre to hip centre) are meant and kept."""
    side = {m.name: m.body[-2:] for m in skeleton.markers if m.body[-2:] in ("_r", "_l")}

    def mixed(pair):
        return len({side.get(name) for name in pair} - {None}) == 2

    for measurement in measurements:
        if all(mixed(pair) for pair in measurement.marker_pairs):
            continue
        for pair in filter(mixed, measurement.marker_pairs):
            log.warning("measurement %s: dropped marker pair %s-%s, which joins the right "
                        "and left sides while its other pairs stay on one", measurement.name, *pair)
        measurement.marker_pairs = [p for p in measurement.marker_pairs if not mixed(p)]
    return measurements


def _static_pose(placer: ET.Element | None) -> StaticPoseTask:
    if placer is None:
        return StaticPoseTask()
    targets = {}
    for task in placer.iter("IKCoordinateTask"):
        if task.findtext("apply", "true").strip() != "true":
            continue
        if task.findtext("value_type", "").strip() not in ("manual_value", "default_value"):
            continue
        targets[task.get("name")] = [float(task.findtext("value", "0")),
                                     float(task.findtext("weight"))]
    return StaticPoseTask(coordinate_targets=targets, marker_weights=_marker_weights(placer))


# --- OpenSim functions -----------------------------------------------------------

@dataclass
class _Axis:
    """A TransformAxis: motion `kind` along `axis` by f(coordinate)."""

    kind: str                # "rotation" or "translation"
    axis: np.ndarray         # (3,) in the frame reached so far (rotations) or F
    coordinate: str | None
    function: Callable[[np.ndarray], np.ndarray]
    linear: tuple[float, float] | None   # (slope, offset) where the function is linear


def _function(element: ET.Element | None) -> tuple[Callable, tuple[float, float] | None]:
    """An OpenSim Function element -> (callable, (slope, offset) if linear)."""
    if element is None:
        return (lambda x: np.zeros_like(x)), (0.0, 0.0)
    tag = element.tag
    if tag == "Constant":
        value = float(element.findtext("value"))
        return (lambda x: np.full_like(x, value)), (0.0, value)
    if tag == "LinearFunction":
        slope, offset = _floats(element.findtext("coefficients"), 2)
        return (lambda x: slope * x + offset), (float(slope), float(offset))
    if tag == "PolynomialFunction":
        coefficients = _floats(element.findtext("coefficients"))
        return (lambda x: np.polyval(coefficients, x)), None
    if tag in ("SimmSpline", "NaturalCubicSpline"):
        x, y = _floats(element.findtext("x")), _floats(element.findtext("y"))
        spline = CubicSpline(x, y, bc_type="natural")
        return spline, None
    if tag == "MultiplierFunction":
        inner, linear = _function(_first_function(element.find("function")))
        scale = float(element.findtext("scale"))
        if linear is not None:
            linear = (scale * linear[0], scale * linear[1])
        return (lambda x: scale * inner(x)), linear
    raise DrakecapError(f"OpenSim function type <{tag}> is not supported")


def _first_function(element: ET.Element | None) -> ET.Element | None:
    if element is None:
        return None
    children = [c for c in element if c.tag not in ("coordinates", "axis")]
    return children[0] if children else None


def _coupled_coordinates(model: ET.Element) -> dict[str, tuple[str, Callable]]:
    coupled = {}
    for element in _objects(model, "ConstraintSet"):
        if element.tag != "CoordinateCouplerConstraint":
            continue
        if element.findtext("isEnforced", "true").strip() != "true":
            continue
        independent = element.findtext("independent_coordinate_names").split()
        if len(independent) != 1:
            raise DrakecapError(f"{element.get('name')}: only one independent coordinate is supported")
        function, _ = _function(_first_function(element.find("coupled_coordinates_function")))
        coupled[element.findtext("dependent_coordinate_name").strip()] = (independent[0], function)
    return coupled


# --- Joints ----------------------------------------------------------------------

def _rotation_XYZ(angles: np.ndarray) -> np.ndarray:
    """OpenSim frame orientation: body-fixed X-Y-Z angles -> R (3, 3)."""
    return Rotation.from_euler("XYZ", angles).as_matrix()


def _transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def _pose(X: np.ndarray) -> Pose:
    """4x4 transform -> Pose with Drake roll-pitch-yaw (extrinsic x-y-z)."""
    rpy = Rotation.from_matrix(X[:3, :3]).as_euler("xyz")
    return Pose(translation=X[:3, 3].tolist(), rpy=rpy.tolist())


def _joint_frames(element: ET.Element) -> tuple[str, np.ndarray, str, np.ndarray]:
    """-> (parent body, X_PF, child body, X_CM), 4x4 transforms."""
    offsets = {}
    frames = element.find("frames")
    for frame in (frames if frames is not None else []):
        X = _transform(_rotation_XYZ(_floats(frame.findtext("orientation"), 3)),
                       _floats(frame.findtext("translation"), 3))
        offsets[frame.get("name")] = (_body_name(frame.findtext("socket_parent")), X)

    def resolve(socket):
        name = element.findtext(socket).strip()
        if name in offsets:
            return offsets[name]
        return _body_name(name), np.eye(4)

    parent, X_PF = resolve("socket_parent_frame")
    child, X_CM = resolve("socket_child_frame")
    return parent, X_PF, child, X_CM


def _coordinates(element: ET.Element) -> list[tuple[ET.Element, str]]:
    return [(c, c.get("name")) for c in element.iter("Coordinate")]


def _coordinate(element: ET.Element, kind: str) -> Coordinate:
    low, high = _floats(element.findtext("range"), 2)
    return Coordinate(name=element.get("name"), kind=kind, range=[float(low), float(high)],
                      default=float(element.findtext("default_value", "0")))


def _axes(element: ET.Element) -> list[_Axis]:
    """The joint's motion as TransformAxis-like steps, translations first."""
    tag = element.tag
    names = [name for _, name in _coordinates(element)]
    unit = np.eye(3)
    identity = (lambda x: x), (1.0, 0.0)
    if tag == "WeldJoint":
        return []
    if tag == "PinJoint":
        return [_Axis("rotation", unit[2], names[0], *identity)]
    if tag == "SliderJoint":
        return [_Axis("translation", unit[0], names[0], *identity)]
    if tag == "GimbalJoint":
        return [_Axis("rotation", unit[i], names[i], *identity) for i in range(3)]
    if tag != "CustomJoint":
        raise DrakecapError(f"joint {element.get('name')}: OpenSim <{tag}> is not supported "
                            "(supported: WeldJoint, PinJoint, SliderJoint, GimbalJoint, CustomJoint)")
    axes = []
    for transform_axis in element.find("SpatialTransform"):
        used = (transform_axis.findtext("coordinates") or "").split()
        if len(used) > 1:
            raise DrakecapError(f"joint {element.get('name')}: an axis driven by several "
                                "coordinates is not supported")
        kind = "rotation" if transform_axis.get("name").startswith("rotation") else "translation"
        function, linear = _function(_first_function(transform_axis))
        axes.append(_Axis(kind, _floats(transform_axis.findtext("axis"), 3), used[0] if used else None,
                          function, linear))
    return [a for a in axes if a.kind == "translation"] + [a for a in axes if a.kind == "rotation"]


def _joint(element: ET.Element, coupled: dict, ranges: dict[str, tuple[float, float]],
           identity_used: set[str]) -> tuple[Joint, list[Coordinate]]:
    """One OpenSim joint -> Joint with its elementary motions, in order:
    translations along F's axes, then rotations (OpenSim's convention).

    A motion that is the coordinate itself (slope +-1, no offset) becomes a
    plain Drake joint; any other function of one coordinate, including a
    coupler-driven one, becomes a `Motion.function` spline over the driving
    coordinate's range. Constant translations fold into the F frame.
    """
    name = element.get("name")
    parent, X_PF, child, X_CM = _joint_frames(element)
    motions, p_offset_F = [], np.zeros(3)
    for axis in _axes(element):
        driver, function, linear = axis.coordinate, axis.function, axis.linear
        if driver in coupled:
            driver, coupler = coupled[driver]
            function, linear = (lambda x, f=function, c=coupler: f(c(x))), None
        unit = axis.axis / np.linalg.norm(axis.axis)
        kind = "revolute" if axis.kind == "rotation" else "prismatic"
        if driver is None or (linear is not None and linear[0] == 0.0):
            constant = float(function(np.array(0.0)))
            if kind == "prismatic":
                p_offset_F += constant * unit
            elif constant != 0.0:
                raise DrakecapError(f"joint {name}: a constant non-zero rotation is not supported")
            continue
        is_identity = (linear is not None and abs(abs(linear[0]) - 1.0) < 1e-12
                       and (linear[1] == 0.0 or kind == "prismatic"))
        if is_identity and driver not in identity_used:
            identity_used.add(driver)
            p_offset_F += linear[1] * unit
            motions.append(Motion(kind, (linear[0] * unit).tolist(), driver))
            continue
        x = np.linspace(*ranges[driver], _SPLINE_KNOTS)
        motions.append(Motion(kind, unit.tolist(), driver,
                              function={"x": x.tolist(), "y": np.asarray(function(x)).tolist()}))
    if np.any(p_offset_F) and any(m.kind == "prismatic" and m.function is None for m in motions):
        # F then moves with the prismatic coordinate: its constant part would
        # change the coordinate's meaning.
        raise DrakecapError(f"joint {name}: a translation offset on a coordinate-driven "
                            "translation is not supported")
    X_PF = X_PF @ _transform(np.eye(3), p_offset_F)
    kinds = {m.coordinate: ("rotational" if m.kind == "revolute" else "translational")
             for m in motions if m.function is None}
    coordinates = [_coordinate(e, kinds.get(n, "rotational")) for e, n in _coordinates(element)]
    return Joint(name, parent, child, _pose(X_PF), _pose(X_CM), motions), coordinates

