"""What every activity shares: the image motion that detection reads, the simulated window
that outcomes read, and the windows of repetitions."""

from __future__ import annotations

import dataclasses

import numpy as np

from drakecap.filters import low_pass, true_runs
from drakecap.io.layout import ProcessFolder

MAX_DYNAMICS_S = 3.0            # longest window simulated (s): a repetition fits
MIN_REPETITION_S = 0.5          # a squat or a rise takes longer than this
DETECTION_FILTER_HZ = 6.0       # low-pass of the landmarks' image paths before their accelerations
# Image to metres for detection alone: shoulders to ankles are about 0.78 of a standing
# adult's stature, taken here as 1.7 m (10 % off moves an acceleration 10 %).
SHOULDERS_TO_ANKLES_M = 0.78 * 1.7
BALLISTIC_G = (0.6, 1.4)        # hips accelerating downwards at this share of g: nothing holds them up
FEET_OFF_M = 0.05               # both ankles this far above their lowest image level: off the floor


@dataclasses.dataclass(frozen=True)
class ImageMotion:
    """The 2D motion detection reads, over the usable frames of one view (the camera is
    static), in body heights (the landmark box's median height) unless said: the hips'
    horizontal travel and vertical drop, the ankles' horizontal travel, the share of frames
    with the hips low (within 30 % of their drop of the lowest), and the longest stretch (s)
    in which the hips fall ballistically with both ankles off the floor."""

    travel: float
    ankle_travel: float
    drop: float
    seated: float
    flight_s: float

    @classmethod
    def from_keypoints(cls, kp) -> "ImageMotion | None":
        """From a Keypoints; None with fewer than 10 usable frames."""
        from drakecap.activities.measures import falling

        px = kp.pixels[kp.usable][..., :2]
        if len(px) < 10:
            return None
        size = np.median(kp.box[kp.usable, 3] - kp.box[kp.usable, 1])
        hips = px[:, 23:25].mean(1)
        ankles = px[:, 27:29]
        drop = float(np.ptp(hips[:, 1])) / size
        low = hips[:, 1] / size > hips[:, 1].min() / size + 0.7 * drop
        rate = 1.0 / float(np.median(np.diff(kp.times[kp.usable])))
        flight = 0.0
        if len(px) > 15 and rate > 2.5 * DETECTION_FILTER_HZ:
            # Image y points down: the height is its negative.
            m_per_px = SHOULDERS_TO_ANKLES_M / np.median(np.linalg.norm(px[:, 11:13].mean(1) - ankles.mean(1), axis=1))
            fall = falling(-hips[:, 1] * m_per_px, rate, DETECTION_FILTER_HZ)
            ankle_y = low_pass(ankles[..., 1], DETECTION_FILTER_HZ, rate) * m_per_px
            off = (np.percentile(ankle_y, 95, axis=0) - ankle_y).min(axis=1) > FEET_OFF_M
            free = (fall > BALLISTIC_G[0]) & (fall < BALLISTIC_G[1]) & off
            flight = max((e - s for s, e in true_runs(free)), default=0) / rate
        return cls(float(np.ptp(hips[:, 0])) / size, float(np.ptp(ankles.mean(1)[:, 0])) / size, drop,
                   float(low.mean()), round(flight, 3))

    def evidence(self) -> str:
        return (f"hips travel {self.travel:.2f} and drop {self.drop:.2f} body heights, ankles travel "
                f"{self.ankle_travel:.2f}; hips low in {self.seated:.0%} of the frames; "
                f"in free fall with both feet off for {self.flight_s:.2f} s")


@dataclasses.dataclass
class Simulated:
    """What the dynamics hands an activity's outcomes, over one window: the plant (`sp`, a
    SkeletonPlant), time (K,) s, coordinates x and speeds xd (K, N) in the model's order
    (rad, m), each foot's ground reaction ("r", "l": force (K, 3) N and centre of pressure
    (K, 3) m in W, free moment (K,) Nm), joint moments (a Kinetics), and the whole simulated
    span (padding included) as another Simulated, or None where this is it."""

    sp: object
    time: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    feet: dict
    moments: object
    padded: "Simulated | None" = None

    def coordinate(self, name: str) -> np.ndarray:
        return self.x[:, self.sp.coordinate_names.index(name)]

    def speed(self, name: str) -> np.ndarray:
        return self.xd[:, self.sp.coordinate_names.index(name)]

    @property
    def whole(self) -> "Simulated":
        return self.padded or self


class Activity:
    """One activity: how to tell it from the image motion (`detect`, tried in
    `detection_order`), which windows of a processed clip to simulate (`windows`), what to
    measure in a simulated window (`outcomes`), and the bounds of its quality flags."""

    name = ""
    detection_order = 50
    flight_expected = False         # both feet off for long is no fault
    steady_load = True              # over a window the feet carry the body weight on average
    max_muscle_group_bw = 4.5       # a leg muscle group's plausible peak force (BW)

    def detect(self, motion: ImageMotion) -> bool:
        return False

    def windows(self, folder: ProcessFolder) -> list[list[float]]:
        """The deepest excursion of the pelvis: from its highest point before its lowest to its
        highest after; the whole clip where that is shorter than MIN_REPETITION_S."""
        times, pelvis = pelvis_height(folder)
        return [deepest(times, pelvis)]

    def outcomes(self, simulated: Simulated) -> dict:
        return {}


def pelvis_height(folder: ProcessFolder) -> tuple[np.ndarray, np.ndarray]:
    """The refined clip's times from its start (T,) s and pelvis height (T,) m."""
    refined = np.load(folder.refined)
    return refined["times"] - refined["times"][0], refined["root_position"][:, 2]


def deepest(times: np.ndarray, pelvis: np.ndarray) -> list[float]:
    bottom = int(np.argmin(pelvis))
    a = int(np.argmax(pelvis[:bottom + 1]))
    b = bottom + int(np.argmax(pelvis[bottom:]))
    if times[b] - times[a] < MIN_REPETITION_S:
        a, b = 0, len(times) - 1
    return capped_window(times, a, b)


def repetitions(times: np.ndarray, pelvis: np.ndarray, rise_only: bool = False) -> list[list[float]]:
    """[start, end] (s) of each repetition: each stretch where the pelvis (T,) is lower than
    the middle of its range, from its highest point since the last such stretch (`rise_only`:
    its lowest point in the stretch) to its highest before the next; shorter than
    MIN_REPETITION_S, or with the clip ending before the pelvis is back up, is no
    repetition."""
    low = pelvis < pelvis.min() + 0.5 * np.ptp(pelvis)
    stretches = true_runs(low)
    found = []
    for i, (s, e) in enumerate(stretches):
        if e == len(low):
            continue              # the clip ends low (seated): no rise after it
        previous = stretches[i - 1][1] if i else 0
        following = stretches[i + 1][0] if i + 1 < len(stretches) else len(low)
        a = (s + int(np.argmin(pelvis[s:e])) if rise_only
             else previous + int(np.argmax(pelvis[previous:s + 1])))
        b = e - 1 + int(np.argmax(pelvis[e - 1:following]))
        if times[b] - times[a] >= MIN_REPETITION_S:
            found.append(capped_window(times, a, b))
    return found


def capped_window(times, a: int, b: int) -> list[float]:
    start = float(times[a])
    return [round(start, 3), round(float(min(times[b], start + MAX_DYNAMICS_S)), 3)]

