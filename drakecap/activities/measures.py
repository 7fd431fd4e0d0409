"""Measures that activities' outcomes (and the benchmarks) are made of: the knee's frontal
plane moment and angle, stance peaks, the rising phase, the body's centre of mass, and the
contact bouts of a ground reaction."""

from __future__ import annotations

import numpy as np

from drakecap.constants import GRAVITY
from drakecap.filters import low_pass, true_runs

STANCE_FORCE = 20.0          # N of vertical force that counts as a foot on the floor
MIN_STANCE_S = 0.1           # shorter loaded bouts are touches, not stances (seen: 0.06 s in a swing)
MIN_SWING_S = 0.1            # unloaded before and after a stance that a simulation holds whole


def knee_adduction_moment(sp, x: np.ndarray, force_W: np.ndarray, cop_W: np.ndarray,
                          free: np.ndarray, side: str) -> np.ndarray:
    """External knee adduction moment (K,) in %BW*ht: the foot's ground
    reaction (force_W, cop_W (K, 3), free moment (K,)) about the knee centre
    (tibia origin) on the tibia's anterior axis, with coordinates x (K, N).
    Segment inertia below the knee is left out, as is usual for the KAM; its
    negative is the external knee abduction (valgus) moment of landings."""
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    tibia = sp.body_frame(f"tibia_{side}")
    kam = np.zeros(len(x))
    for k, values in enumerate(x):
        plant.SetPositions(context, sp.q_from_coordinates(values))
        X_WT = tibia.CalcPoseInWorld(context)
        moment_W = np.cross(cop_W[k] - X_WT.translation(), force_W[k]) + np.array([0, 0, free[k]])
        # Adduction turns the distal tibia medially: +x for the right leg, -x for the left.
        kam[k] = (1.0 if side == "r" else -1.0) * moment_W @ X_WT.rotation().matrix()[:, 0]
    skeleton = sp.skeleton
    return kam * 100.0 / (skeleton.mass * GRAVITY * skeleton.height)


def knee_frontal_angle(sp, x: np.ndarray, side: str) -> np.ndarray:
    """The knee's frontal plane projection angle (K,) rad, positive in valgus (the knee
    medial of the hip-ankle line): the angle between thigh (hip centre to knee centre) and
    shank (knee to ankle centre) projected onto the pelvis's frontal plane (its left-right
    axis and the vertical), as a camera facing the subject measures it in a drop jump
    screening. The model's knee has no abduction coordinate, so this is the valgus measure."""
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    frames = [sp.body_frame(f"{body}_{side}") for body in ("femur", "tibia", "talus")]
    pelvis = sp.body_frame("pelvis")
    up = np.array([0.0, 0.0, 1.0])
    angle = np.zeros(len(x))
    for k, values in enumerate(x):
        plant.SetPositions(context, sp.q_from_coordinates(values))
        hip, knee, ankle = (f.CalcPoseInWorld(context).translation() for f in frames)
        right = pelvis.CalcPoseInWorld(context).rotation().matrix()[:, 2]     # OpenSim's +z: right
        right = right - (right @ up) * up
        right /= np.linalg.norm(right)
        thigh = np.array([(knee - hip) @ right, (knee - hip) @ up])
        shank = np.array([(ankle - knee) @ right, (ankle - knee) @ up])
        turn = np.arctan2(thigh[0] * shank[1] - thigh[1] * shank[0], thigh @ shank)
        # In (right, up): a right knee in valgus (towards -right) turns the shank from the
        # thigh towards +right, a positive turn; a left knee's valgus turns it negative.
        angle[k] = turn if side == "r" else -turn
    return angle


def centre_of_mass_height(sp, x: np.ndarray) -> np.ndarray:
    """The whole body's centre of mass height above the floor (K,) m, coordinates x (K, N)."""
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    height = np.zeros(len(x))
    for k, values in enumerate(x):
        plant.SetPositions(context, sp.q_from_coordinates(values))
        height[k] = plant.CalcCenterOfMassPositionInWorld(context)[2]
    return height


def loaded_bouts(vertical_force: np.ndarray, time_s: np.ndarray) -> list[np.ndarray]:
    """The knots (index arrays) of each bout with the vertical force above STANCE_FORCE,
    at least 4 knots and MIN_STANCE_S long."""
    loaded = np.flatnonzero(vertical_force > STANCE_FORCE)
    return [b for b in np.split(loaded, np.flatnonzero(np.diff(loaded) > 1) + 1)
            if len(b) >= 4 and time_s[b[-1]] - time_s[b[0]] >= MIN_STANCE_S]


def stance_peaks(series: np.ndarray, vertical_force: np.ndarray, time_s: np.ndarray,
                 window: tuple[float, float] | None = None, unloaded_s: float = 0.0) -> dict:
    """Largest values in the first and second halves of one stance, among
    those that reach into `window` (default: all of time_s): the longest that
    time_s holds whole (begins and ends inside it, with the foot unloaded for
    `unloaded_s` before and after), else the longest cut one, flagged, whose
    "first half" may be anything."""
    window = window or (time_s[0], time_s[-1])
    bouts = [b for b in loaded_bouts(vertical_force, time_s)
             if time_s[b[-1]] >= window[0] and time_s[b[0]] <= window[1]]
    if not bouts:
        return {"first_peak": None, "second_peak": None, "stance_s": None, "whole_stance": False}
    whole = [b for b in bouts if b[0] > 0 and b[-1] < len(series) - 1
             and time_s[b[0]] - time_s[0] >= unloaded_s and time_s[-1] - time_s[b[-1]] >= unloaded_s]
    stance = max(whole or bouts, key=len)
    half = len(stance) // 2
    return {"first_peak": float(series[stance[:half]].max()),
            "second_peak": float(series[stance[half:]].max()),
            "stance_s": [float(time_s[stance[0]]), float(time_s[stance[-1]])],
            "whole_stance": bool(whole)}


def rising_phase(pelvis_speed: np.ndarray) -> np.ndarray:
    """The frames around the fastest rise where the pelvis rises faster than
    10 % of its peak upward speed."""
    peak = int(np.argmax(pelvis_speed))
    if pelvis_speed[peak] <= 0:
        return np.zeros(len(pelvis_speed), dtype=bool)
    fast = pelvis_speed > 0.1 * pelvis_speed[peak]
    first, last = peak, peak
    while first > 0 and fast[first - 1]:
        first -= 1
    while last < len(fast) - 1 and fast[last + 1]:
        last += 1
    phase = np.zeros(len(pelvis_speed), dtype=bool)
    phase[first:last + 1] = True
    return phase


def falling(height: np.ndarray, rate: float, filter_hz: float = 6.0) -> np.ndarray:
    """(T,) how fast a point's height (T,) m, sampled at `rate` (Hz) and low-passed at
    `filter_hz`, accelerates downwards, in g: 1 where nothing but gravity acts on it."""
    return -np.gradient(np.gradient(low_pass(height, filter_hz, rate))) * rate ** 2 / GRAVITY


def flight_phases(time_s: np.ndarray, height: np.ndarray, filter_hz: float = 6.0,
                  band_g: tuple[float, float] = (0.6, 1.4), min_s: float = 0.1) -> list[tuple[float, float]]:
    """[start, end] (s) of each stretch, at least `min_s` long, in which a body point's height
    (T,) m, low-passed at `filter_hz`, falls with an acceleration within `band_g` of g:
    nothing but gravity acts on it; stretches less than `min_s` apart are one (a noisy apex
    breaks a flight). The low-pass ends a stretch a few hundredths of a second before the
    landing's impact."""
    rate = 1.0 / float(np.median(np.diff(time_s)))
    if len(time_s) <= 15 or rate <= 2.5 * filter_hz:
        return []
    fall = falling(height, rate, filter_hz)
    stretches = []
    for s, e in true_runs((fall > band_g[0]) & (fall < band_g[1])):
        if stretches and time_s[s] - stretches[-1][1] < min_s:
            stretches[-1][1] = float(time_s[e - 1])
        else:
            stretches.append([float(time_s[s]), float(time_s[e - 1])])
    return [(a, b) for a, b in stretches if b - a >= min_s]
