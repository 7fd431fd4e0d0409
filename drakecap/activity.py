"""Which activity a clip shows, and which parts of it the dynamics simulates.

From the stages' own outputs: the keypoints' 2D motion for the activity, the refined
body's pelvis and heel contacts for the windows (gait cycles, squats, rises).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drakecap.io.layout import ProcessFolder

MAX_DYNAMICS_S = 3.0            # longest window simulated (s): a repetition fits
MIN_REPETITION_S = 0.5          # a squat or a rise takes longer than this
MAX_GAIT_CYCLE_S = 1.5          # a longer "cycle" means missed heel strikes: simulate this much
MIN_GAIT_CYCLE_S = 0.7          # heel strikes of one foot closer than this are one strike


def detect_activity(keypoints: Path, given: str | None) -> tuple[str, str]:
    """The activity, from the motion of BlazePose's hips and ankles (the keypoints file at
    `keypoints`) unless the user named it.

    Measured in body heights, from the 2D landmarks (the camera is static): a walker's hips
    travel across the image while the ankles alternate; in squats and sit-to-stand the hips go
    down and up with the ankles still, and a seated phase (hips low, still) marks sit-to-stand.
    """
    if given is not None:
        return given, "given with --activity"
    from drakecap.io.keypoints_file import Keypoints

    kp = Keypoints.load(keypoints)
    px = kp.pixels[kp.usable]
    if len(px) < 10:
        return "other", "too few usable frames to tell"
    size = np.median(kp.box[kp.usable, 3] - kp.box[kp.usable, 1])
    hips = px[:, 23:25, :2].mean(1) / size
    ankles = px[:, 27:29, :2].mean(1) / size
    travel = float(np.ptp(hips[:, 0]))
    ankle_travel = float(np.ptp(ankles[:, 0]))
    drop = float(np.ptp(hips[:, 1]))
    low = hips[:, 1] > hips[:, 1].min() + 0.7 * drop
    seated = float(low.mean())
    evidence = (f"hips travel {travel:.2f} and drop {drop:.2f} body heights, ankles travel "
                f"{ankle_travel:.2f}; hips low in {seated:.0%} of the frames")
    if travel > 0.8 and ankle_travel > 0.8:
        return "walking", evidence
    if drop > 0.15 and ankle_travel < 0.3:
        return ("sts" if seated > 0.3 else "squats"), evidence
    return "other", evidence


def dynamics_windows(folder: ProcessFolder, activity: str) -> list[list[float]]:
    """Which parts of the trial to simulate: for walking, one gait cycle (right heel strike to
    the next, from the contact bouts; the left heel where the right never strikes); for squats
    and sit-to-stand every repetition (`repetitions`); otherwise the deepest one (the pelvis from
    its highest before its lowest point to its highest after); each at most MAX_GAIT_CYCLE_S
    and MAX_DYNAMICS_S."""
    refined = np.load(folder.refined)
    times = refined["times"] - refined["times"][0]
    if activity == "walking":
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
    pelvis = refined["root_position"][:, 2]
    if activity in ("squats", "sts"):
        # A sit-to-stand's repetition is its rise: seated, the chair (which the model lacks)
        # carries the body.
        found = repetitions(times, pelvis, rise_only=activity == "sts")
        if found:
            return found
    bottom = int(np.argmin(pelvis))
    a = int(np.argmax(pelvis[:bottom + 1]))
    b = bottom + int(np.argmax(pelvis[bottom:]))
    if times[b] - times[a] < MIN_REPETITION_S:
        a, b = 0, len(times) - 1
    return [capped_window(times, a, b)]


def repetitions(times: np.ndarray, pelvis: np.ndarray, rise_only: bool = False) -> list[list[float]]:
    """[start, end] (s) of each repetition: each stretch where the pelvis (T,) is lower than
    the middle of its range, from its highest point since the last such stretch (`rise_only`:
    its lowest point in the stretch) to its highest before the next; shorter than
    MIN_REPETITION_S, or with the clip ending before the pelvis is back up, is no
    repetition."""
    low = pelvis < pelvis.min() + 0.5 * np.ptp(pelvis)
    edges = np.diff(np.concatenate([[0], low.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)     # stretches [s, e)
    found = []
    for i, (s, e) in enumerate(zip(starts, ends)):
        if e == len(low):
            continue              # the clip ends low (seated): no rise after it
        previous = ends[i - 1] if i else 0
        following = starts[i + 1] if i + 1 < len(starts) else len(low)
        a = (s + int(np.argmin(pelvis[s:e])) if rise_only
             else previous + int(np.argmax(pelvis[previous:s + 1])))
        b = e - 1 + int(np.argmax(pelvis[e - 1:following]))
        if times[b] - times[a] >= MIN_REPETITION_S:
            found.append(capped_window(times, a, b))
    return found


def capped_window(times, a: int, b: int) -> list[float]:
    start = float(times[a])
    return [round(start, 3), round(float(min(times[b], start + MAX_DYNAMICS_S)), 3)]
