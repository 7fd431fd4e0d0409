"""Sit-to-stand: every rise, from seated to standing; the knee extension moment over it."""

from __future__ import annotations

from drakecap.activities.base import Activity, ImageMotion, Simulated, pelvis_height, repetitions
from drakecap.activities.measures import rising_phase
from drakecap.io.layout import ProcessFolder

SEATED_SHARE = 0.3              # hips low in more of the frames than this: a seated phase


class SitToStand(Activity):
    name = "sts"
    detection_order = 30
    max_muscle_group_bw = 4.5       # the vasti carry 3-4 BW rising from a low chair

    def detect(self, motion: ImageMotion) -> bool:
        return motion.drop > 0.15 and motion.ankle_travel < 0.3 and motion.seated > SEATED_SHARE

    def windows(self, folder: ProcessFolder) -> list[list[float]]:
        """Every rise, from the seated low point up: seated, the chair (which the model lacks)
        carries the body. Else the deepest excursion of the pelvis."""
        return repetitions(*pelvis_height(folder), rise_only=True) or super().windows(folder)

    def outcomes(self, simulated: Simulated) -> dict:
        rise = rising_phase(simulated.speed("pelvis_ty"))
        if not rise.any():
            return {"rising_phase_s": None, "knee_extension_moment_mean_Nm": {"r": None, "l": None}}
        return {"rising_phase_s": [float(simulated.time[rise][0]), float(simulated.time[rise][-1])],
                "knee_extension_moment_mean_Nm": {
                    side: float(-simulated.moments.column(f"knee_angle_{side}")[rise].mean())
                    for side in ("r", "l")}}


ACTIVITY = SitToStand()
