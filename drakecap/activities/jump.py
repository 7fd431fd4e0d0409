"""Jumps and landings (a drop jump, a countermovement or vertical jump): from the first
landing through the jump to the end of its flight; the drop-jump screening outcomes."""

from __future__ import annotations

import numpy as np

from drakecap.activities.base import (
    MAX_DYNAMICS_S, Activity, ImageMotion, Simulated, deepest, pelvis_height)
from drakecap.activities.measures import (
    STANCE_FORCE, centre_of_mass_height, flight_phases, knee_adduction_moment, knee_frontal_angle,
    loaded_bouts)
from drakecap.constants import GRAVITY
from drakecap.io.layout import ProcessFolder

MIN_FLIGHT_S = 0.1              # in the image, a free fall with both feet off this long is a jump
BEFORE_LANDING_S = 0.15         # the window starts this long before the first landing, in the air
AFTER_FLIGHT_S = 0.1            # and ends this long after the flight's landing


class Jump(Activity):
    name = "jump"
    detection_order = 10            # a free fall with both feet off is like nothing else here
    flight_expected = True
    steady_load = False             # the window starts and ends in the air
    max_muscle_group_bw = 6.0       # landings load the quadriceps to 5-6 BW

    def detect(self, motion: ImageMotion) -> bool:
        return motion.flight_s >= MIN_FLIGHT_S

    def windows(self, folder: ProcessFolder) -> list[list[float]]:
        """From just before the first landing (the end of the first flight, a drop from a
        box or a jump) to just after the next flight's landing, or the clip's end; at most
        MAX_DYNAMICS_S. Without a flight in the refined pelvis: its deepest excursion."""
        return [jump_window(*pelvis_height(folder))]

    def outcomes(self, simulated: Simulated) -> dict:
        return jump_outcomes(simulated)


def jump_window(times: np.ndarray, pelvis: np.ndarray) -> list[float]:
    """[start, end] (s) of the jump's window from the pelvis's height (T,) m at times (T,) s
    (see Jump.windows)."""
    flights = flight_phases(times, pelvis)
    if not flights:
        return deepest(times, pelvis)
    start = max(float(times[0]), flights[0][1] - BEFORE_LANDING_S)
    end = flights[1][1] + AFTER_FLIGHT_S if len(flights) > 1 else float(times[-1])
    return [round(start, 3), round(min(end, float(times[-1]), start + MAX_DYNAMICS_S), 3)]


def jump_outcomes(sim: Simulated) -> dict:
    """The landing (the first loaded bout after the window's airborne start) and the jump off
    it: contact time, flight time to the next landing, jump height from the flight time
    (g T^2 / 8) and from the centre of mass's take-off speed (v^2 / 2 g), the reactive
    strength index (jump height / contact time), and per foot over the landing (initial
    contact to the centre of mass's lowest point): peak vertical GRF (BW), its mean loading
    rate to the peak (BW/s), knee flexion at the foot's initial contact and its peak over the
    contact (deg), the knee's peak valgus (frontal plane projection angle, deg) and peak
    external abduction moment (Nm); the peaks' asymmetry (%, positive: the right larger)."""
    t = sim.time
    weight = sim.sp.skeleton.mass * GRAVITY
    vertical = {side: sim.feet[side][0][:, 2] for side in ("r", "l")}
    bouts = [b for b in loaded_bouts(vertical["r"] + vertical["l"], t) if b[0] > 0]
    if not bouts:
        return {"landing_s": None}
    contact = bouts[0]
    ic, off = int(contact[0]), int(contact[-1])
    com = centre_of_mass_height(sim.sp, sim.x)
    # The next landing: the first load after the take-off, however short (the window ends soon
    # after it).
    later = np.flatnonzero(vertical["r"][off + 1:] + vertical["l"][off + 1:] > STANCE_FORCE)
    landing = off + 1 + int(later[0]) if len(later) else None
    take_off_speed = _take_off_speed(t, com, off, landing or len(t))
    flight = float(t[landing] - t[off]) if landing else None
    contact_s = float(t[off] - t[ic])
    height_flight = GRAVITY * flight ** 2 / 8 if flight else None
    height_com = take_off_speed ** 2 / (2 * GRAVITY) if take_off_speed is not None else None
    lowest = ic + int(np.argmin(com[ic:off + 1]))
    outcomes = {"landing_s": [float(t[ic]), float(t[off])], "contact_time_s": contact_s,
                "flight_time_s": flight, "jump_height_flight_m": height_flight,
                "jump_height_com_m": height_com,
                "reactive_strength_index_m_per_s": ((height_flight if flight else height_com) or 0.0) / contact_s}
    peaks, rate, ic_flexion, peak_flexion, valgus, abduction = {}, {}, {}, {}, {}, {}
    for side in ("r", "l"):
        force, cop, free = sim.feet[side]
        # This foot's loaded knots of the contact: an unloaded foot's centre of pressure is undefined.
        loaded = ic + np.flatnonzero(vertical[side][ic:off + 1] > STANCE_FORCE)
        if not len(loaded):
            peaks[side] = rate[side] = ic_flexion[side] = peak_flexion[side] = valgus[side] = None
            abduction[side] = None
            continue
        first = int(loaded[0])
        k_peak = first + int(np.argmax(vertical[side][first:max(lowest, first) + 1]))
        peaks[side] = float(vertical[side][k_peak] / weight)
        rate[side] = peaks[side] / float(t[k_peak] - t[first]) if k_peak > first else None
        knee = np.degrees(sim.coordinate(f"knee_angle_{side}"))
        ic_flexion[side] = float(knee[first])
        peak_flexion[side] = float(knee[first:off + 1].max())
        valgus[side] = float(np.degrees(knee_frontal_angle(sim.sp, sim.x[first:off + 1], side)).max())
        kam = knee_adduction_moment(sim.sp, sim.x[loaded], force[loaded], cop[loaded], free[loaded], side)
        abduction[side] = float((-kam).max() * weight * sim.sp.skeleton.height / 100.0)
    both = peaks["r"] is not None and peaks["l"] is not None
    outcomes.update({
        "landing_peak_vertical_grf_bw": peaks, "landing_loading_rate_bw_per_s": rate,
        "landing_force_asymmetry_pct": (100.0 * (peaks["r"] - peaks["l"]) / max(peaks["r"], peaks["l"])
                                        if both else None),
        "knee_flexion_initial_contact_deg": ic_flexion, "knee_flexion_peak_deg": peak_flexion,
        "knee_valgus_peak_deg": valgus, "knee_abduction_moment_peak_Nm": abduction})
    return outcomes


def _take_off_speed(t: np.ndarray, com: np.ndarray, off: int, landing: int) -> float | None:
    """The centre of mass's upward speed (m/s) as it leaves the floor at knot `off`: the
    linear term of a parabola with gravity's curvature fitted to its height over the flight
    (knots off + 1 to `landing`), where nothing but gravity acts; None with fewer than 3
    such knots."""
    flight = slice(off + 1, landing)
    tau = t[flight] - t[off]
    if len(tau) < 3:
        return None
    ballistic = com[flight] + GRAVITY * tau ** 2 / 2
    speed = np.polyfit(tau, ballistic, 1)[0]
    return max(float(speed), 0.0)


ACTIVITY = Jump()
