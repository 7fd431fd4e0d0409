"""Squats: every repetition, from standing to standing."""

from __future__ import annotations

from drakecap.activities.base import Activity, ImageMotion, pelvis_height, repetitions
from drakecap.io.layout import ProcessFolder


class Squats(Activity):
    name = "squats"
    detection_order = 40
    max_muscle_group_bw = 4.5       # the vasti carry 3-4 BW in a deep squat

    def detect(self, motion: ImageMotion) -> bool:
        # The hips go down and up with the ankles still (and no seated phase: sit-to-stand).
        return motion.drop > 0.15 and motion.ankle_travel < 0.3

    def windows(self, folder: ProcessFolder) -> list[list[float]]:
        """Every repetition (`repetitions`); else the deepest excursion of the pelvis."""
        return repetitions(*pelvis_height(folder)) or super().windows(folder)


ACTIVITY = Squats()
