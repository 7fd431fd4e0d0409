"""The folder `drakecap process` writes, by name, in one place: the stages write their files
under these names, and what reads a processed folder (the flags, the report, the replay, the
activity's windows) finds them through `ProcessFolder`."""

from __future__ import annotations

import json
from pathlib import Path

KEYPOINTS_FILE, CAMERA_FILE = "keypoints.npz", "camera.yaml"
KEYPOINTS_REPORT, OVERLAY_FILE = "keypoints_report.json", "overlay.webm"
VIEWS_FILE = "views.json"             # several videos: keypoints/<view>/ each, in the order this lists
REFINED_FILE, MARKERS_FILE, STATIC_FILE = "refined.npz", "markers.trc", "static.trc"
CONTACTS_FILE, REFINE_REPORT = "contacts.csv", "refine_report.json"
MODEL_DIR, KINEMATICS_FILE, IK_REPORT = "model", "kinematics.mot", "ik_report.json"
GRF_FILE, MOMENTS_FILE = "grf.mot", "joint_moments.sto"
SIMULATED_KINEMATICS_FILE, DYNAMICS_REPORT = "kinematics_sim.mot", "dynamics_report.json"
ACTIVATIONS_FILE, FORCES_FILE, RESERVES_FILE = "activations.sto", "muscle_forces.sto", "reserves.sto"
MUSCLES_REPORT = "muscles_report.json"
ID_REPORT = "id_report.json"                              # drakecap id's folder (no stage of process)
SUMMARY_FILE, REPORT_PAGE, REPLAY_PAGE = "summary.json", "report.html", "viz.html"
PAGES = (SUMMARY_FILE, REPORT_PAGE, REPLAY_PAGE)          # what `process` writes last, from the stages


class ProcessFolder:
    """OUT/ of `drakecap process`: where each result is, whether or not it is there yet.
    `repetition` (1, 2, ...) picks a window's dynamics or muscles: the first window's are the
    stage folder itself, the others its repetition_K/."""

    def __init__(self, root, repetition: int = 1):
        self.root = Path(root)
        self.repetition = repetition

    def stage(self, name: str) -> Path:
        folder = self.root / name
        if name in ("dynamics", "muscles") and self.repetition > 1:
            return folder / f"repetition_{self.repetition}"
        return folder

    def window(self, repetition: int) -> "ProcessFolder":
        return ProcessFolder(self.root, repetition)

    # keypoints/: one video's files, or keypoints/<view>/ for each of several videos
    @property
    def views(self) -> list[Path]:
        """Each video's keypoints folder, in the order of the videos."""
        folder = self.stage("keypoints")
        listed = folder / VIEWS_FILE
        if listed.is_file():
            return [folder / name for name in json.loads(listed.read_text())]
        return [folder]

    @property
    def view_keypoints(self) -> list[Path]:
        return [view / KEYPOINTS_FILE for view in self.views]

    @property
    def view_cameras(self) -> list[Path]:
        return [view / CAMERA_FILE for view in self.views]

    # The first (or only) video's: what the activity, the flags and the report look at.
    @property
    def keypoints(self) -> Path:
        return self.views[0] / KEYPOINTS_FILE

    @property
    def keypoints_report(self) -> Path:
        return self.views[0] / KEYPOINTS_REPORT

    @property
    def camera(self) -> Path:
        return self.views[0] / CAMERA_FILE

    @property
    def overlay(self) -> Path:
        return self.views[0] / OVERLAY_FILE

    # refine/
    @property
    def refined(self) -> Path:
        return self.stage("refine") / REFINED_FILE

    @property
    def markers(self) -> Path:
        return self.stage("refine") / MARKERS_FILE

    @property
    def static(self) -> Path:
        return self.stage("refine") / STATIC_FILE

    @property
    def contacts(self) -> Path:
        return self.stage("refine") / CONTACTS_FILE

    @property
    def refine_report(self) -> Path:
        return self.stage("refine") / REFINE_REPORT

    # ik/
    @property
    def model(self) -> Path:
        return self.stage("ik") / MODEL_DIR

    @property
    def kinematics(self) -> Path:
        return self.stage("ik") / KINEMATICS_FILE

    @property
    def ik_report(self) -> Path:
        return self.stage("ik") / IK_REPORT

    # dynamics/ (this window's)
    @property
    def grf(self) -> Path:
        return self.stage("dynamics") / GRF_FILE

    @property
    def moments(self) -> Path:
        return self.stage("dynamics") / MOMENTS_FILE

    @property
    def simulated_kinematics(self) -> Path:
        return self.stage("dynamics") / SIMULATED_KINEMATICS_FILE

    @property
    def dynamics_report(self) -> Path:
        return self.stage("dynamics") / DYNAMICS_REPORT

    # muscles/ (this window's)
    @property
    def activations(self) -> Path:
        return self.stage("muscles") / ACTIVATIONS_FILE

    @property
    def muscle_forces(self) -> Path:
        return self.stage("muscles") / FORCES_FILE

    @property
    def muscles_report(self) -> Path:
        return self.stage("muscles") / MUSCLES_REPORT

    # OUT/ itself
    @property
    def summary(self) -> Path:
        return self.root / SUMMARY_FILE

    @property
    def report(self) -> Path:
        return self.root / REPORT_PAGE

    @property
    def replay(self) -> Path:
        return self.root / REPLAY_PAGE
