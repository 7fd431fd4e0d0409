"""The rest geometry of the vision-side body model, taken from the musculoskeletal model.

The pose refinement (Torch, drakecap/body/) fits a compact skeleton to the video;
its joint centres, virtual markers and BlazePose keypoints are placed from the
same model `drakecap ik` later scales and tracks, standing in its default pose,
so that the markers it writes mean what the model's markers mean. This module
computes that geometry with Drake and writes it as plain YAML
(drakecap/data/body_template.yaml); the refinement reads the YAML and never
imports Drake. A test checks that the shipped file is what this module makes.

Frame: Drake's world W (x forward, y left, z up), floor at z = 0, the pelvis
origin above the world origin. Metres.
"""

from __future__ import annotations

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from drakecap.models.plant import build_plant
from drakecap.models.skeleton import Skeleton

# Vision joints: name -> (parent, the model body whose origin is the joint centre, scale group);
# the sided ones per side (_r, _l), parents before children.
JOINTS = {"pelvis": (None, "pelvis", "pelvis"), "lumbar": ("pelvis", "torso", "pelvis"),
          "neck": ("lumbar", None, "trunk")}
for _s in "rl":
    for _name, _parent, _body, _group in (
            ("hip", "pelvis", "femur", "pelvis"), ("knee", "hip", "tibia", "thigh"),
            ("ankle", "knee", "talus", "shank"), ("shoulder", "lumbar", "humerus", "trunk"),
            ("elbow", "shoulder", "ulna", "upper_arm"), ("wrist", "elbow", "hand", "forearm")):
        JOINTS[f"{_name}_{_s}"] = (_parent if _parent in JOINTS else f"{_parent}_{_s}", f"{_body}_{_s}", _group)
# Which vision joint carries the points fixed on each model body: the body whose origin the
# joint is, and the bodies that move with those.
BODY_JOINT = {body: joint for joint, (_, body, _) in JOINTS.items() if body}
BODY_JOINT.update({f"{body}_{s}": f"{joint}_{s}" for s in "rl" for body, joint in
                   (("patella", "knee"), ("calcn", "ankle"), ("toes", "ankle"), ("radius", "elbow"))})
# The anatomical markers of the model that the refinement writes: OpenCap Monocular's virtual
# set (its T6, L4, big toes, index and pinky added to the model by monocular_markers.yaml),
# and the hip joint centres, which the scaling set-up measures the femurs with; the thigh and
# shank clusters are left out.
VIRTUAL_MARKERS = [
    "C7", "R_Shoulder", "L_Shoulder", "R_Sternum", "L_Sternum", "r.ASIS", "L.ASIS", "r.PSIS",
    "L.PSIS", "r_knee", "r_mknee", "L_knee", "L_mknee", "r_ankle", "r_mankle", "L_ankle",
    "L_mankle", "r_calc", "r_toe", "r_5meta", "L_calc", "L_toe", "L_5meta", "R_elbow_lat",
    "R_elbow_med", "L_elbow_lat", "L_elbow_med", "R_wrist_radius", "R_wrist_ulna",
    "L_wrist_radius", "L_wrist_ulna", "T6", "L4", "r_bigtoe", "L_bigtoe", "R_index", "R_pinky",
    "L_index", "L_pinky", "R_HJC", "L_HJC",
]
# BlazePose landmarks fixed on model bodies (body, point in the body frame, m; left mirrors z).
# Hips, knees, ankles, shoulders, elbows and wrists are the joint centres.
BODY_KEYPOINTS = {
    "heel": ("calcn", [-0.005, 0.01, 0.0]),
    "foot_index": ("toes", [0.065, -0.005, 0.0]),
    "index": ("hand", [0.005, -0.09, 0.015]),
    "pinky": ("hand", [-0.01, -0.08, -0.03]),
    "thumb": ("hand", [0.03, -0.05, 0.03]),
}
KEYPOINT_JOINTS = {"hip": "hip", "knee": "knee", "ankle": "ankle", "shoulder": "shoulder",
                   "elbow": "elbow", "wrist": "wrist"}
# Face landmarks and the top of the head, from the C7 marker (the neck joint), for a model
# of the template's height; they scale with the trunk. (x forward, y left, z up; m, left side +y.)
HEAD_POINTS = {
    "nose": [0.115, 0.0, 0.155], "left_eye_inner": [0.095, 0.016, 0.185],
    "left_eye": [0.09, 0.032, 0.186], "left_eye_outer": [0.085, 0.045, 0.186],
    "right_eye_inner": [0.095, -0.016, 0.185], "right_eye": [0.09, -0.032, 0.186],
    "right_eye_outer": [0.085, -0.045, 0.186], "left_ear": [0.0, 0.075, 0.165],
    "right_ear": [0.0, -0.075, 0.165], "mouth_left": [0.1, 0.025, 0.115],
    "mouth_right": [0.1, -0.025, 0.115], "head_top": [0.03, 0.0, 0.27],
}


# The Walker knee turns the tibia about more than its flexion axis (screw home: ~8 deg of
# internal rotation by 50 deg of flexion, and a varus tilt growing to 18 deg): the vision
# knee follows it, so that its shank and foot points sit where the model's would.
KNEE_COUPLING_DEGREE = 4


def knee_coupling(sp, context, side: str) -> list[list[float]]:
    """(degree + 1, 3) polynomial coefficients, lowest first, of the tibia's rotation
    (axis-angle in W, relative to the default pose, femur held) against knee flexion (rad)."""
    i = sp.coordinate_names.index(f"knee_angle_{side}")
    coordinate = sp.skeleton.coordinates[i]
    tibia = sp.body_frame(f"tibia_{side}")

    def R_WT(angle):
        values = sp.default_coordinates()
        values[i] = angle
        sp.plant.SetPositions(context, sp.q_from_coordinates(values))
        return tibia.CalcPoseInWorld(context).rotation().matrix()

    angles = np.linspace(max(coordinate.range[0], 0.0), coordinate.range[1], 41)
    rest = R_WT(0.0)
    rotvecs = np.array([Rotation.from_matrix(R_WT(a) @ rest.T).as_rotvec() for a in angles])
    # Through zero, so that the rest pose stays the model's default pose.
    powers = angles[:, None] ** np.arange(1, KNEE_COUPLING_DEGREE + 1)
    coefficients = np.vstack([np.zeros(3), np.linalg.lstsq(powers, rotvecs, rcond=None)[0]])
    return [[round(float(v), 6) for v in row] for row in coefficients]


def body_template(skeleton: Skeleton) -> dict:
    """Joint centres and points of `skeleton` standing in its default pose, in W."""
    sp = build_plant(skeleton)
    plant = sp.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, sp.q_from_coordinates(sp.default_coordinates()))
    world = plant.world_frame()

    def p_W(body: str, p_B=(0.0, 0.0, 0.0)) -> np.ndarray:
        return plant.CalcPointsPositions(context, sp.body_frame(body), np.array(p_B, float),
                                         world).ravel()

    names = [m.name for m in skeleton.markers]
    markers = {name: p_W(skeleton.markers[names.index(name)].body,
                         skeleton.markers[names.index(name)].p_BM) for name in VIRTUAL_MARKERS}
    joints = {name: (p_W(body) if body else markers["C7"]) for name, (_, body, _) in JOINTS.items()}
    points = {name: (BODY_JOINT[skeleton.markers[names.index(name)].body], p) for name, p in markers.items()}
    for side, s in (("right", "r"), ("left", "l")):
        for kind, joint in KEYPOINT_JOINTS.items():
            points[f"{side}_{kind}"] = (f"{joint}_{s}", joints[f"{joint}_{s}"])
        for kind, (body, p_B) in BODY_KEYPOINTS.items():
            p_B = np.array(p_B) * (1, 1, 1 if s == "r" else -1)
            points[f"{side}_{kind}"] = (BODY_JOINT[f"{body}_{s}"], p_W(f"{body}_{s}", p_B))
    for name, offset in HEAD_POINTS.items():
        points[name] = ("neck", joints["neck"] + np.array(offset))

    coupling = {f"knee_{s}": knee_coupling(sp, context, s) for s in "rl"}
    floor = min(p[2] for _, p in points.values())
    shift = np.array([joints["pelvis"][0], joints["pelvis"][1], floor])
    rnd = lambda p: [round(float(v), 5) for v in p - shift]  # noqa: E731
    return {
        "source": f"{skeleton.name}, default pose (models/body_template.py)",
        "frame": "W: x forward, y left, z up; floor at z = 0; metres",
        "height": round(float(points["head_top"][1][2] - floor), 5),
        "joints": {name: {"parent": parent, "group": group, "p_W": rnd(joints[name])}
                   for name, (parent, _, group) in JOINTS.items()},
        "points": {name: {"joint": joint, "p_W": rnd(p)} for name, (joint, p) in points.items()},
        "markers": VIRTUAL_MARKERS,
        "knee_coupling": coupling,
    }


def write_template(skeleton: Skeleton, path) -> None:
    with open(path, "w") as f:
        f.write("# Generated by models/body_template.py from the LaiUhlrich2022 model: do not edit.\n")
        yaml.safe_dump(body_template(skeleton), f, sort_keys=False, default_flow_style=None)

