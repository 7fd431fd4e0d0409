"""Walking: a gait cycle from a heel strike; the knee adduction moment's peaks per stance."""

from __future__ import annotations

import numpy as np

from drakecap.activities.base import Activity, ImageMotion, Simulated, pelvis_height
from drakecap.activities.measures import MIN_SWING_S, knee_adduction_moment, stance_peaks
from drakecap.io.layout import ProcessFolder

MAX_GAIT_CYCLE_S = 1.5          # a longer "cycle" means missed heel strikes: simulate this much
MIN_GAIT_CYCLE_S = 0.7          # heel strikes of one foot closer than this are one strike


class Walking(Activity):
    name = "walking"
    detection_order = 20
    max_muscle_group_bw = 3.0       # the soleus carries 2-3 BW at push-off

    def detect(self, motion: ImageMotion) -> bool:
        # A walker's hips travel across the image while the ankles alternate.
        return motion.travel > 0.8 and motion.ankle_travel > 0.8

    def windows(self, folder: ProcessFolder) -> list[list[float]]:
        """One gait cycle: right heel strike to the next, from the contact bouts (the left
        heel where the right never strikes), at most MAX_GAIT_CYCLE_S; else the deepest
        excursion of the pelvis."""
        times, _ = pelvis_height(folder)
        contact = np.loadtxt(folder.contacts, delimiter=",", skiprows=1)
        for heel in (contact[:, 5], contact[:, 7]):              # right heel, else left heel
            strikes = times[np.nonzero(np.diff(heel) > 0)[0] + 1]
            # A heel bout that breaks for a few frames is no new step: the
            # cycle is the first pair of strikes a plausible stride apart.
            for i, first in enumerate(strikes):
                later = strikes[i + 1:]
                stride = later[(later - first >= MIN_GAIT_CYCLE_S) & (later - first <= MAX_GAIT_CYCLE_S)]
                if len(stride):
                    return [[round(float(first), 3), round(float(stride[0]), 3)]]
            if len(strikes):
                return [[round(float(strikes[0]), 3),
                         round(float(min(times[-1], strikes[0] + MAX_GAIT_CYCLE_S)), 3)]]
        return super().windows(folder)

    def outcomes(self, simulated: Simulated) -> dict:
        return {"knee_adduction_moment_pct_bw_ht": {side: _kam_peaks(simulated, side) for side in ("r", "l")}}


def _kam_peaks(simulated: Simulated, side: str) -> dict:
    """A stance that the padded span holds whole; else the window's longest
    cut one (the padding's own transients kept out of it)."""
    def peaks(sim: Simulated, window=None, unloaded_s=0.0):
        force, cop, free = sim.feet[side]
        kam = knee_adduction_moment(sim.sp, sim.x, force, cop, free, side)
        return stance_peaks(kam, force[:, 2], sim.time, window, unloaded_s)

    # A foot that the free first state leaves unloaded for a few knots fakes a
    # heel strike (seen: the Sports2D demo's left, "whole" from 0.03 s into
    # the padding, a 0.13 s stance), so a whole stance needs a swing around it.
    whole = peaks(simulated.whole, (simulated.time[0], simulated.time[-1]), MIN_SWING_S)
    return whole if whole["whole_stance"] else peaks(simulated)


ACTIVITY = Walking()
