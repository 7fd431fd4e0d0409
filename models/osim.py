"""Converts an OpenSim model (.osim) and its set-up files into a `Skeleton`.

Supported, and how:
- Bodies: mass, mass centre, inertia. Ground is OpenSim's ground G.
- Joints: WeldJoint; PinJoint (about Z of the joint frames); SliderJoint
  (along X); GimbalJoint (body-fixed X, Y, Z); CustomJoint whose transform
  axes are Constant or LinearFunction (slope +-1, no offset on a rotation),
  one coordinate per axis. Translations are applied in F, then rotations in
  order, each about its axis in the frame reached so far (OpenSim's rule).
- CustomJoint axes that are non-linear functions (Polynomial, SimmSpline,
  NaturalCubicSpline, Multiplier) of one coordinate, such as the Walker knee:
  Drake has no such joint, so the converter fits the revolute joint (axis
  and pivot on the parent, zero pose on the child) that best reproduces the
  child body over the coordinate's range, and records the error in the
  joint's `note`.
- Coordinates driven by a CoordinateCouplerConstraint (the patella's
  `knee_angle_r_beta`): the joint is welded at the pose the constraint gives
  at the independent coordinate's default value. Its mass stays in the model.
- Markers from the model's MarkerSet and from a marker-set file; IK weights
  from an IK set-up file; measurements and the static-pose tasks from a
  Scale set-up file.
A Scale set-up marker pair that joins a right and a left body, in a measurement
whose other pairs stay on one side, is taken for a typo and dropped (warned).
Rejected with a message: BallJoint, FreeJoint, EllipsoidJoint, PlanarJoint and
other joint types; coupled coordinates across axes; non-linear functions of
two coordinates; constant non-zero rotations inside a CustomJoint.
Muscles, contact geometry and meshes are not read.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from drakecap.errors import DrakecapError
from drakecap.models.geometry import default_geometry
from drakecap.models.skeleton import (
    Body, Coordinate, Joint, Marker, Measurement, Motion, Pose, Skeleton, StaticPoseTask)

log = logging.getLogger(__name__)
GROUND = "ground"
# Samples over a fitted coordinate's range, enough to resolve a quartic.
_FIT_SAMPLES = 61
# Child-body points whose positions the revolute fit matches (m, in the child
# frame): the origin, and points spread like a segment's joints and markers.
_FIT_POINTS_C = np.array([[0, 0, 0], [0, -0.2, 0], [0, -0.4, 0], [0.05, -0.2, 0],
                          [0, -0.2, 0.05]], dtype=float)


def convert_osim(osim_path: str | Path, *, marker_set: str | Path | None = None,
                 ik_setup: str | Path | None = None, scale_setup: str | Path | None = None,
                 height: float = 1.70, locked_for_ik: tuple[str, ...] = ()) -> Skeleton:
    """Reads an .osim model (and optional set-up files) into a `Skeleton`.

    `height` is the standing height (m) of the person the model represents;
    `locked_for_ik` names coordinates that IK holds at their default.
    """
    model = _parse(osim_path, "Model")
    coupled = _coupled_coordinates(model)
    defaults = {c.get("name"): float(c.findtext("default_value", "0"))
                for c in model.iter("Coordinate")}
    bodies = [_body(element) for element in _objects(model, "BodySet")]
    joints, coordinates = [], []
    for element in _objects(model, "JointSet"):
        joint, joint_coordinates = _joint(element, coupled, defaults)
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
                        source=f"converted by drakecap from {Path(osim_path).name}")
    if ik_setup is not None:
        weights = _marker_weights(_parse(ik_setup, "InverseKinematicsTool"))
        for marker in skeleton.markers:
            marker.weight = weights.get(marker.name, 0.0)
    if scale_setup is not None:
        tool = _parse(scale_setup, "ScaleTool")
        skeleton.measurements = _same_side_pairs(_measurements(tool), skeleton)
        skeleton.static_pose = _static_pose(tool.find("MarkerPlacer"))
    for body in skeleton.bodies:
        body.geometry = default_geometry(skeleton, body.name)
    return skeleton


# --- XML helpers -------------------------------------------------------------

def _parse(path, tag) -> ET.Element:
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"no such file: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise DrakecapError(f"{path}: not valid XML ({error})") from None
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
        inner, _ = _function(_first_function(element.find("function")))
        scale = float(element.findtext("scale"))
        return (lambda x: scale * inner(x)), None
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


def _X_FM(axes: list[_Axis], values: dict[str, float]) -> np.ndarray:
    """The joint's F -> M transform at the given coordinate values."""
    p_FM = np.zeros(3)
    R_FM = np.eye(3)
    for axis in axes:
        x = np.array(values.get(axis.coordinate, 0.0), dtype=float)
        amount = float(axis.function(x))
        if axis.kind == "translation":
            p_FM += amount * axis.axis
        else:
            R_FM = R_FM @ Rotation.from_rotvec(amount * axis.axis / np.linalg.norm(axis.axis)).as_matrix()
    return _transform(R_FM, p_FM)


def _joint(element: ET.Element, coupled: dict,
           defaults: dict[str, float]) -> tuple[Joint, list[Coordinate]]:
    name = element.get("name")
    parent, X_PF, child, X_CM = _joint_frames(element)
    axes = _axes(element)
    used = [(e, n) for e, n in _coordinates(element)]
    kinds = {a.coordinate: ("rotational" if a.kind == "rotation" else "translational")
             for a in axes if a.coordinate}
    coordinates = [_coordinate(e, kinds.get(n, "rotational")) for e, n in used]
    driving = {a.coordinate for a in axes if a.coordinate}
    if driving and driving <= set(coupled):
        # Every coordinate of this joint follows another through a coupler:
        # freeze it where the coupler puts it at the independent default.
        values = {c: float(f(np.array(defaults.get(independent, 0.0))))
                  for c, (independent, f) in coupled.items() if c in driving}
        X_FM = _X_FM(axes, values)
        joint = Joint(name, parent, child, _pose(X_PF @ X_FM), _pose(X_CM),
                      note="welded: its coordinates are coupled to another joint's")
        return joint, coordinates
    nonlinear = [a for a in axes if a.coordinate and a.linear is None]
    if nonlinear:
        if len(driving) != 1:
            raise DrakecapError(f"joint {name}: non-linear functions of several coordinates "
                                "are not supported")
        coordinate = coordinates[[c.name for c in coordinates].index(next(iter(driving)))]
        return _fitted_revolute(name, parent, X_PF, child, X_CM, axes, coordinate), coordinates
    return Joint(name, parent, child, *_linear_joint(name, X_PF, X_CM, axes)), coordinates


def _linear_joint(name, X_PF, X_CM, axes) -> tuple[Pose, Pose, list[Motion]]:
    motions = []
    p_offset_F = np.zeros(3)
    for axis in axes:
        slope, offset = axis.linear
        if axis.coordinate is None or slope == 0.0:
            if axis.kind == "translation":
                p_offset_F += offset * axis.axis
            elif offset != 0.0:
                raise DrakecapError(f"joint {name}: a constant non-zero rotation is not supported")
            continue
        if abs(abs(slope) - 1.0) > 1e-12 or (axis.kind == "rotation" and offset != 0.0):
            raise DrakecapError(f"joint {name}: axis function {slope} q + {offset} is not supported "
                                "(slope must be +-1, rotations without offset)")
        if axis.kind == "translation":
            p_offset_F += offset * axis.axis
        direction = slope * axis.axis / np.linalg.norm(axis.axis)
        motions.append(Motion("revolute" if axis.kind == "rotation" else "prismatic",
                              direction.tolist(), axis.coordinate))
    if np.any(p_offset_F) and any(m.kind == "prismatic" for m in motions):
        raise DrakecapError(f"joint {name}: constant translations mixed with coordinate-driven "
                            "ones are not supported")
    X_PF = X_PF @ _transform(np.eye(3), p_offset_F)
    return _pose(X_PF), _pose(X_CM), motions


def _fitted_revolute(name, parent, X_PF, child, X_CM, axes, coordinate: Coordinate) -> Joint:
    """Best revolute joint for a joint whose axes are non-linear in one coordinate.

    The revolute turns about unit axis u through point c (both in F) by the
    coordinate's value, from a fitted zero pose X_FZ of the child frame:
        X_FM(q) ~ T(c) Rot(u, q) T(-c) X_FZ.
    Unknowns: u (3, normalised), c (3), X_FZ (rotation vector 3, translation 3),
    chosen to match child-body points over the coordinate's range.
    """
    q = np.linspace(*coordinate.range, _FIT_SAMPLES)
    X_MC = np.linalg.inv(X_CM)
    X_FC_exact = np.array([_X_FM(axes, {coordinate.name: v}) @ X_MC for v in q])
    points_F = np.einsum("kij,pj->kpi", X_FC_exact[:, :3, :3], _FIT_POINTS_C) + X_FC_exact[:, None, :3, 3]
    first = next(a for a in axes if a.kind == "rotation" and a.coordinate)
    X_FZ0 = _X_FM(axes, {coordinate.name: 0.0})

    def unpack(x):
        u = x[:3] / np.linalg.norm(x[:3])
        return u, x[3:6], _transform(Rotation.from_rotvec(x[6:9]).as_matrix(), x[9:12])

    def approx_X_FC(x, values):
        u, c, X_FZ = unpack(x)
        R = Rotation.from_rotvec(np.outer(values, u)).as_matrix()     # (K, 3, 3)
        X = np.tile(np.eye(4), (len(values), 1, 1))
        X[:, :3, :3] = R
        X[:, :3, 3] = c - np.einsum("kij,j->ki", R, c)
        return X @ X_FZ @ X_MC

    def residuals(x):
        X = approx_X_FC(x, q)
        p = np.einsum("kij,pj->kpi", X[:, :3, :3], _FIT_POINTS_C) + X[:, None, :3, 3]
        u_norm = np.linalg.norm(x[:3]) - 1.0
        # c slides freely along u: pin its axial component softly.
        axial = np.dot(x[3:6], x[:3] / np.linalg.norm(x[:3]))
        return np.concatenate([(p - points_F).ravel(), [u_norm, 1e-3 * axial]])

    x0 = np.concatenate([first.linear[0] * first.axis, np.zeros(3),
                         Rotation.from_matrix(X_FZ0[:3, :3]).as_rotvec(), X_FZ0[:3, 3]])
    x = least_squares(residuals, x0, xtol=1e-12, ftol=1e-12).x
    u, c, X_FZ = unpack(x)
    error = _origin_error(approx_X_FC(x, q), X_FC_exact)
    X_PFnew = X_PF @ _transform(np.eye(3), c)
    X_MnewC = _transform(np.eye(3), -c) @ X_FZ @ X_MC
    note = (f"revolute fitted to OpenSim's coupled motion of {coordinate.name} over "
            f"[{np.rad2deg(coordinate.range[0]):.0f}, {np.rad2deg(coordinate.range[1]):.0f}] deg: "
            f"child-origin error RMS {1e3 * np.sqrt(np.mean(error ** 2)):.2f} mm, "
            f"max {1e3 * error.max():.2f} mm")
    return Joint(name, parent, child, _pose(X_PFnew), _pose(np.linalg.inv(X_MnewC)),
                 motions=[Motion("revolute", u.tolist(), coordinate.name)], note=note)


def _origin_error(X_a: np.ndarray, X_b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(X_a[:, :3, 3] - X_b[:, :3, 3], axis=1)


def knee_fit_error(osim_path: str | Path, joint_name: str, skeleton: Skeleton,
                   q: np.ndarray) -> np.ndarray:
    """Child-origin position error (m) of `skeleton`'s joint against the .osim's
    exact coupled motion at coordinate values `q` (rad): the figure the model
    docs quote for the Walker knee."""
    model = _parse(osim_path, "Model")
    element = next(e for e in _objects(model, "JointSet") if e.get("name") == joint_name)
    _, X_PF, _, X_CM = _joint_frames(element)
    axes = _axes(element)
    joint = next(j for j in skeleton.joints if j.name == joint_name)
    coordinate = joint.motions[0].coordinate
    X_exact = np.array([X_PF @ _X_FM(axes, {coordinate: v}) @ np.linalg.inv(X_CM) for v in q])
    X_PFfit = pose_matrix(joint.X_PF)
    X_MCfit = np.linalg.inv(pose_matrix(joint.X_CM))
    u = np.array(joint.motions[0].axis)
    X_fit = np.array([X_PFfit @ _transform(Rotation.from_rotvec(v * u).as_matrix(), np.zeros(3))
                      @ X_MCfit for v in q])
    return _origin_error(X_fit, X_exact)


def pose_matrix(pose: Pose) -> np.ndarray:
    """Pose -> 4x4 transform (Drake roll-pitch-yaw)."""
    return _transform(Rotation.from_euler("xyz", pose.rpy).as_matrix(), np.array(pose.translation))
