"""The viewer stage: a processed folder replayed in Drake's Meshcat.

The scaled skeleton's geometry and contact spheres move with the kinematics (the
dynamically consistent motion where the dynamics ran, else IK), the refined virtual
markers alongside, the floor, an arrow per foot for the ground reaction force
(1 m per body weight) and, where the muscles ran, each muscle's path as lines coloured by
its activation, all as one Meshcat animation at the video's time.
`drakecap view` serves it on 127.0.0.1; `drakecap export-html` writes it as one
self-contained HTML file (Meshcat's static export).
"""

from __future__ import annotations

import logging
import socket
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, MeshcatParams, MeshcatVisualizer, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drakecap.errors import DrakecapError
from drakecap.io.kinematics_file import read_kinematics
from drakecap.io.layout import SIMULATED_KINEMATICS_FILE, ProcessFolder
from drakecap.io.opensim_files import R_GW, read_storage, read_trc
from drakecap.io.outputs import check_output_file, write_text
from drakecap.models.muscle_paths import MusclePaths
from drakecap.models.plant import build_plant
from drakecap.models.skeleton import Skeleton

MARKER_COLOUR = Rgba(0.1, 0.6, 1.0, 1.0)
GRF_COLOUR = Rgba(0.9, 0.2, 0.1, 0.9)
SPHERE_COLOUR = Rgba(0.2, 0.8, 0.3, 0.6)
CAMERA_COLOUR = Rgba(0.3, 0.3, 0.3, 1.0)
FRUSTUM_DEPTH = 0.4            # m: each camera drawn as a pyramid this deep
# Activation bands, each its own colour: Meshcat animates transforms and visibility, so a
# muscle segment is drawn once per band and the band of its activation is the one shown.
ACTIVATION_BANDS = (0.1, 0.3, 0.6)
ACTIVATION_COLOURS = (Rgba(0.55, 0.55, 0.7, 0.8), Rgba(0.95, 0.8, 0.2, 0.9), Rgba(0.95, 0.5, 0.1, 0.95),
                      Rgba(0.75, 0.0, 0.4, 1.0))        # crimson: not the GRF arrows' red
MUSCLE_RADIUS = 0.004
MUSCLE_KEYS_PER_S = 25.0
METRES_PER_BODY_WEIGHT = 1.0


def _paths(folder: Path, stages: set[str] | None = None) -> dict:
    """The files a replay shows; `stages`, where given, the stages whose folders to read (a run
    stopped by --to leaves an earlier run's later stages in place)."""
    out = ProcessFolder(folder)

    def found(path: Path) -> Path | None:
        return path if path.is_file() and (stages is None or path.relative_to(out.root).parts[0] in stages) else None

    if not out.model.is_dir() or not out.kinematics.is_file():
        raise DrakecapError(f"{folder}: no ik/model and ik/kinematics.mot (run drakecap process first)")
    simulated = found(out.simulated_kinematics)
    return {"model": out.model, "kinematics": simulated or out.kinematics, "grf": found(out.grf),
            "activations": found(out.activations) if simulated else None, "markers": found(out.markers),
            "refined": found(out.refined)}


def build_scene(folder, meshcat: Meshcat, stages: set[str] | None = None) -> float:
    """Records the animation of `folder` into `meshcat`; returns its duration (s)."""
    paths = _paths(folder, stages)
    skeleton = Skeleton.load(paths["model"])
    builder = DiagramBuilder()
    sp = build_plant(skeleton, builder)
    MeshcatVisualizer.AddToBuilder(builder, sp.scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = sp.plant.GetMyMutableContextFromRoot(context)
    clip_times, coordinates = read_kinematics(paths["kinematics"], skeleton)
    # The animation starts at 0; the markers and forces keep the clip's clock.
    times = clip_times - clip_times[0]

    # A floor under the whole path, and the camera looking at its middle from the side.
    pelvis = sp.plant.GetBodyByName("pelvis")
    pelvis_W = []
    for values in coordinates[:: max(1, len(coordinates) // 20)]:
        sp.plant.SetPositions(plant_context, sp.q_from_coordinates(values))
        pelvis_W.append(sp.plant.EvalBodyPoseInWorld(plant_context, pelvis).translation())
    pelvis_W = np.array(pelvis_W)
    centre = np.array([*pelvis_W[:, :2].mean(0), 0.0])
    extent = np.ptp(pelvis_W[:, :2], axis=0) + 2.0
    meshcat.SetObject("/drakecap/floor", Box(extent[0], extent[1], 0.01), Rgba(0.8, 0.8, 0.8, 1.0))
    meshcat.SetTransform("/drakecap/floor", RigidTransform(centre - [0.0, 0.0, 0.005]))
    # Looking across the path (a sagittal view of walking); Meshcat keeps the view in its static
    # export too (a set_target and the camera's position).
    _, _, axes = np.linalg.svd(pelvis_W[:, :2] - pelvis_W[:, :2].mean(0))
    across = np.array([-axes[0, 1], axes[0, 0], 0.0]) if np.ptp(pelvis_W[:, :2], axis=0).max() > 0.3 \
        else np.array([0.0, -1.0, 0.0])
    # Near enough that the body, not the floor, fills the view: the path's length fits
    # Meshcat's 75 deg field of view at about 0.65 of it.
    meshcat.SetCameraPose(centre + max(3.0, 0.65 * extent.max()) * across + [0.0, 0.0, 1.2],
                          centre + [0.0, 0.0, 0.9])
    for default in ("/Grid", "/Axes"):          # Meshcat's own grid and triad: our floor replaces them
        meshcat.SetProperty(default, "visible", False)
    for sphere in skeleton.contact.spheres:
        meshcat.SetObject(f"/drakecap/contact/{sphere.name}", Sphere(sphere.radius), SPHERE_COLOUR)
    if paths["refined"]:
        _camera_frustums(meshcat, paths["refined"])
    markers = read_trc(paths["markers"]) if paths["markers"] else None
    # The marker sample nearest each time, whichever way the two clocks round.
    marker_half_step = 0.5 * float(np.median(np.diff(markers.time))) if markers is not None and \
        len(markers.time) > 1 else 0.0
    if markers is not None:
        for name in markers.names:
            meshcat.SetObject(f"/drakecap/markers/{name}", Sphere(0.012), MARKER_COLOUR)
    grf = read_storage(paths["grf"]) if paths["grf"] else None
    for side in ("r", "l"):
        meshcat.SetObject(f"/drakecap/grf/{side}", Cylinder(0.01, 1.0), GRF_COLOUR)
        meshcat.SetProperty(f"/drakecap/grf/{side}", "visible", grf is not None)
    weight = skeleton.mass * float(np.linalg.norm(skeleton.gravity))
    muscles = _muscle_lines(meshcat, sp, coordinates, paths["activations"])

    rate = 1.0 / np.median(np.diff(times)) if len(times) > 1 else 30.0
    # Hundreds of muscle segments: keyed at MUSCLE_KEYS_PER_S at most (Meshcat interpolates
    # between), which keeps the export a few MB.
    muscle_step = max(1, int(np.ceil(rate / MUSCLE_KEYS_PER_S)))
    meshcat.StartRecording(frames_per_second=rate, set_visualizations_while_recording=False)
    animation = meshcat.get_mutable_recording()
    for k, clip_t in enumerate(clip_times):
        # Meshcat files a time under frame floor(t * rate): a time k / rate that rounds a hair
        # low would land on the frame before and overwrite it, so each sample is put at the
        # middle of its own frame.
        context.SetTime((round(times[k] * rate) + 0.5) / rate)
        sp.plant.SetPositions(plant_context, sp.q_from_coordinates(coordinates[k]))
        diagram.ForcedPublish(context)
        frame = animation.frame(context.get_time())
        for sphere in skeleton.contact.spheres:
            p_WS = sp.plant.CalcPointsPositions(plant_context, sp.body_frame(sphere.body),
                                                np.array(sphere.p_BS), sp.plant.world_frame()).ravel()
            animation.SetTransform(frame, f"/drakecap/contact/{sphere.name}", RigidTransform(p_WS))
        if markers is not None:
            row = min(int(np.searchsorted(markers.time, clip_t - marker_half_step)), len(markers.time) - 1)
            for j, name in enumerate(markers.names):
                p_W = R_GW.T @ markers.p_GM[row, j]
                if np.isfinite(p_W).all():
                    animation.SetTransform(frame, f"/drakecap/markers/{name}", RigidTransform(p_W))
        if grf is not None:
            for side in ("r", "l"):
                _set_arrow(animation, frame, side, grf, clip_t, weight)
        if muscles is not None and (k % muscle_step == 0 or k == len(clip_times) - 1):
            _set_muscles(animation, frame, muscles, k, clip_t)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return float(times[-1])


def _camera_frustums(meshcat, refined_path: Path) -> None:
    """Each camera of the refinement (refined.npz: R_CW, p_CW, K per camera) as a pyramid of
    lines from its centre to its image's corners FRUSTUM_DEPTH away."""
    with np.load(refined_path) as refined:
        R_CW, p_CW, K = (refined["R_CW"].reshape(-1, 3, 3), refined["p_CW"].reshape(-1, 3),
                         refined["K"].reshape(-1, 3, 3))
    for v, (R, p, intrinsics) in enumerate(zip(R_CW, p_CW, K)):
        centre = -R.T @ p
        # The image's corners (the principal point at its middle), at the depth along the axis.
        half = intrinsics[:2, 2] / intrinsics[[0, 1], [0, 1]]
        corners_C = np.array([[sx * half[0], sy * half[1], 1.0] for sx, sy in
                              ((-1, -1), (1, -1), (1, 1), (-1, 1))]) * FRUSTUM_DEPTH
        corners_W = corners_C @ R + centre                     # R^T p_C, row-wise
        start = np.vstack([np.tile(centre, (4, 1)), corners_W])
        end = np.vstack([corners_W, np.roll(corners_W, -1, axis=0)])
        meshcat.SetLineSegments(f"/drakecap/cameras/{v + 1}", start.T, end.T, 2.0, CAMERA_COLOUR)


def _set_arrow(animation, frame, side, grf, t, weight):
    """The ground reaction force of one foot as a cylinder from its centre of pressure."""
    force_G = np.array([np.interp(t, grf.time, grf.column(f"ground_force_{side}_v{a}")) for a in "xyz"])
    cop_G = np.array([np.interp(t, grf.time, grf.column(f"ground_force_{side}_p{a}")) for a in "xyz"])
    force_W, cop_W = R_GW.T @ force_G, R_GW.T @ cop_G
    length = float(np.linalg.norm(force_W)) / weight * METRES_PER_BODY_WEIGHT
    path = f"/drakecap/grf/{side}"
    if length < 1e-3:
        animation.SetProperty(frame, path, "visible", False)
        return
    animation.SetProperty(frame, path, "visible", True)
    R = RotationMatrix.MakeFromOneVector(force_W, 2)
    # The cylinder is 1 m long about its centre, along z: scaled to the force, standing on the CoP.
    animation.SetTransform(frame, path, RigidTransform(R, cop_W + 0.5 * length * force_W / np.linalg.norm(force_W)))
    animation.SetProperty(frame, path, "scale", [1.0, 1.0, length])


def _muscle_lines(meshcat, sp, coordinates, activations_path):
    """The muscles' segments (per muscle (T, S, 2, 3)), activations and the bands shown so
    far, their objects set; None without muscles."""
    if activations_path is None or not sp.skeleton.muscles:
        return None
    activations = read_storage(activations_path)
    names = [m.name for m in sp.skeleton.muscles if m.name in activations.labels]
    lines = MusclePaths(sp, names).lines(coordinates)
    for name, segments in zip(names, lines):
        for s in range(segments.shape[1]):
            for band, colour in enumerate(ACTIVATION_COLOURS):
                meshcat.SetObject(f"/drakecap/muscles/{name}/{s}/{band}", Cylinder(MUSCLE_RADIUS, 1.0), colour)
                meshcat.SetProperty(f"/drakecap/muscles/{name}/{s}/{band}", "visible", False)
    return names, lines, activations, {}


def _set_muscles(animation, frame, muscles, k, t):
    """Each segment shown in its activation's band, the other bands hidden. Visibility is a
    step track: it is keyed only where it changes, which keeps the export small."""
    names, lines, activations, shown_before = muscles
    for name, segments in zip(names, lines):
        band = int(np.searchsorted(ACTIVATION_BANDS, np.interp(t, activations.time, activations.column(name))))
        for s, (p_A, p_B) in enumerate(segments[k]):
            d = p_B - p_A
            length = float(np.linalg.norm(d))
            shown = band if np.isfinite(length) and length > 1e-6 else None
            if shown_before.get((name, s), -1) != shown:
                for other in range(len(ACTIVATION_COLOURS)):
                    animation.SetProperty(frame, f"/drakecap/muscles/{name}/{s}/{other}", "visible", other == shown)
                shown_before[(name, s)] = shown
            if shown is not None:
                path = f"/drakecap/muscles/{name}/{s}/{band}"
                animation.SetTransform(frame, path, RigidTransform(RotationMatrix.MakeFromOneVector(d, 2),
                                                                   p_A + 0.5 * d))
                animation.SetProperty(frame, path, "scale", [1.0, 1.0, length])


def export_html(folder, path, stages: set[str] | None = None) -> Path:
    """The replay of `folder` (of its `stages` only, where given) as one HTML file."""
    check_output_file(path)
    # The server Meshcat starts is not used here: its "listening" notice would only mislead.
    logging.getLogger("drake").setLevel(logging.WARNING)
    meshcat = Meshcat(MeshcatParams(host="127.0.0.1", port=None))
    build_scene(folder, meshcat, stages)
    page = meshcat.StaticHtml()
    legend = _legend(_paths(folder, stages))
    # After the page's own markup, so that it is drawn over the scene.
    at = page.rfind("</body>")
    return write_text(path, page[:at] + legend + page[at:] if at >= 0 else page + legend)


def _legend(paths: dict) -> str:
    """What the replay's colours and arrows stand for, as a box in the page's corner."""
    def swatch(colour: Rgba, text: str, shape: str = "50%") -> str:
        rgb = ",".join(str(int(255 * v)) for v in (colour.r(), colour.g(), colour.b()))
        return (f"<div><span style='display:inline-block;width:10px;height:10px;border-radius:{shape};"
                f"background:rgb({rgb});margin-right:6px'></span>{text}</div>")

    items = [swatch(SPHERE_COLOUR, "foot contact spheres")]
    if paths["markers"]:
        items.append(swatch(MARKER_COLOUR, "virtual markers from the video"))
    if paths["refined"]:
        with np.load(paths["refined"]) as refined:
            count = len(refined["p_CW"].reshape(-1, 3))
        items.append(swatch(CAMERA_COLOUR, f"the camera{'s' * (count > 1)}, {FRUSTUM_DEPTH:g} m deep", "0"))
    if paths["grf"]:
        items.append(swatch(GRF_COLOUR, f"ground reaction force per foot, from its centre of pressure "
                                        f"({METRES_PER_BODY_WEIGHT:g} m per body weight)", "0"))
    if paths["activations"]:
        bounds = (0.0, *ACTIVATION_BANDS, 1.0)
        items += [swatch(colour, f"muscle activation {low:g}-{high:g}", "0")
                  for colour, low, high in zip(ACTIVATION_COLOURS, bounds[:-1], bounds[1:])]
    motion = "simulated motion (dynamics)" if paths["kinematics"].name == SIMULATED_KINEMATICS_FILE else \
        "inverse kinematics of the video"
    return ("<div style='position:fixed;left:8px;bottom:8px;z-index:10;background:rgba(255,255,255,0.85);"
            "font:12px sans-serif;padding:6px 8px;border-radius:4px;pointer-events:none'>"
            f"<b>drakecap replay</b>: {motion}" + "".join(items) + "</div>")


def _check_port(port: int) -> None:
    if not 1 <= port <= 65535:
        raise DrakecapError(f"port {port}: give 1-65535")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            raise DrakecapError(f"port {port} on 127.0.0.1 is in use (leave --port out for a free one)") from None


def serve(folder, port: int | None = None, log=print):
    """Serves the replay on 127.0.0.1 until Ctrl-C."""
    _paths(folder)                    # a folder without results: said before a server starts
    if port is not None:
        _check_port(port)
    # Meshcat's own "listening" notice would repeat the URL printed below.
    logging.getLogger("drake").setLevel(logging.WARNING)
    meshcat = Meshcat(MeshcatParams(host="127.0.0.1", port=port))
    duration = build_scene(folder, meshcat)
    log(f"drakecap view: {meshcat.web_url()} ({duration:.1f} s of motion; Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
