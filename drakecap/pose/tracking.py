"""Which person to follow: detections linked into tracks over the clip, one track chosen.

BlazePose follows one person. With several in view, the subject is the one who
moves through the clip (a walker crossing the view rather than a bystander), or
the one nearest a point the user names. The detector runs on a sparse scan of the
clip first; the chosen track then guides every re-detection of the landmark pass.
Positions are the detector's hip centre, sizes its region size (pixels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drakecap.pose.blazepose import Detection, ROI_SCALE

# A person moves a fraction of their size between scanned frames (0.2 s apart);
# another person is at least about a body width away.
LINK_GATE = 0.5          # x region size
FOLLOW_GATE = 0.5        # x region size, around the track during the landmark pass
EXPIRE_S = 1.0           # a track unseen this long has left


@dataclass
class Track:
    """One person's detections over the scanned frames (pixels)."""

    id: int
    every: int = 1                   # frames between scanned frames
    frames: list[int] = field(default_factory=list)
    centres: list[np.ndarray] = field(default_factory=list)
    sizes: list[float] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def add(self, frame: int, time: float, detection: Detection):
        self.frames.append(frame)
        self.times.append(time)
        self.centres.append(detection.keypoints[0].copy())
        self.sizes.append(_size(detection))

    @property
    def size(self) -> float:
        return float(np.median(self.sizes))

    @property
    def extent(self) -> float:
        """How far the person travels across the image (pixels)."""
        centres = np.array(self.centres)
        return float(np.hypot(*np.ptp(centres, axis=0)))

    def position(self, frame: int) -> np.ndarray | None:
        """The hip centre at `frame`, interpolated; None outside the track's span."""
        if not self.frames or frame < self.frames[0] or frame > self.frames[-1]:
            return None
        centres = np.array(self.centres)
        return np.array([np.interp(frame, self.frames, centres[:, k]) for k in (0, 1)])

    def summary(self, scanned: int) -> dict:
        return {"track": self.id, "detections": len(self.frames), "scanned_frames": scanned,
                "first_frame": self.frames[0], "last_frame": self.frames[-1],
                "start_xy_px": np.round(self.centres[0], 1).tolist(),
                "travel_px": round(self.extent, 1), "size_px": round(self.size, 1)}


def _size(detection: Detection) -> float:
    """The landmark region's size (pixels) this detection would give."""
    return float(2 * np.linalg.norm(detection.keypoints[1] - detection.keypoints[0]) * ROI_SCALE)


def distinct(detections: list[Detection]) -> list[Detection]:
    """The detections less those of a person already found (best first): the detector
    sometimes answers twice for one person with boxes that its suppression keeps apart."""
    kept: list[Detection] = []
    for detection in detections:
        if all(np.linalg.norm(detection.keypoints[0] - other.keypoints[0])
               > LINK_GATE * min(_size(detection), _size(other)) for other in kept):
            kept.append(detection)
    return kept


def others_in_view(detections: list[Detection], followed: np.ndarray | None) -> int:
    """How many of a frame's distinct detections are people other than the one whose hip
    centre is `followed` (None: nobody is followed yet, and one of them may become it)."""
    if followed is None:
        return max(0, len(detections) - 1)
    return sum(np.linalg.norm(d.keypoints[0] - followed) > LINK_GATE * _size(d) for d in detections)


def link_tracks(scan: list[tuple[int, float, list[Detection]]], every: int = 1) -> list[Track]:
    """Greedy nearest-neighbour linking of the detections of frames scanned `every` frames."""
    tracks: list[Track] = []
    for frame, time, detections in scan:
        active = [t for t in tracks if time - t.times[-1] <= EXPIRE_S]
        # Distances in the smaller of the two sizes: a spurious oversized detection must not
        # be able to capture its neighbours.
        pairs = sorted(
            (np.linalg.norm(d.keypoints[0] - t.centres[-1]) / min(t.size, _size(d)), i, j)
            for i, d in enumerate(detections) for j, t in enumerate(active))
        used_d, used_t = set(), set()
        for distance, i, j in pairs:
            if distance <= LINK_GATE and i not in used_d and j not in used_t:
                active[j].add(frame, time, detections[i])
                used_d.add(i)
                used_t.add(j)
        for i, d in enumerate(detections):
            if i not in used_d:
                track = Track(len(tracks), every)
                track.add(frame, time, d)
                tracks.append(track)
    return tracks


def choose_track(tracks: list[Track], scanned: int, hint: tuple[float, float] | None = None):
    """(track, reason): the track nearest `hint`, else the one that moves most through the clip.

    Motion is the travel across the image in body sizes, weighted by the share of the
    scan the track is seen in, so that a passer-by seen briefly does not win.
    """
    if not tracks:
        return None, "no person detected"
    if hint is not None:
        point = np.asarray(hint, float)
        track = min(tracks, key=lambda t: min(np.linalg.norm(c - point) for c in t.centres))
        return track, f"nearest to --person {hint[0]:g},{hint[1]:g}"
    if len(tracks) == 1:
        return tracks[0], "the only person detected"

    def score(track: Track) -> float:
        return len(track.frames) / scanned * (0.1 + track.extent / track.size)

    track = max(tracks, key=score)
    return track, (f"moved most through the clip ({track.extent / track.size:.1f} body sizes, "
                   f"seen in {len(track.frames)} of {scanned} scanned frames)")


def pick_detection(detections: list[Detection], track: Track | None, frame: int,
                   last_centre: np.ndarray | None) -> Detection | None:
    """The detection that continues the chosen person at `frame`, or None."""
    if not detections:
        return None
    if track is None:
        return detections[0]
    expected = track.position(frame)
    if expected is None:
        expected = last_centre
    if expected is None:
        # Before the track starts or with no history: nearest to where it starts or ends.
        expected = track.centres[0] if frame < track.frames[0] else track.centres[-1]
    best = min(detections, key=lambda d: np.linalg.norm(d.keypoints[0] - expected))
    if np.linalg.norm(best.keypoints[0] - expected) > FOLLOW_GATE * track.size * 2:
        return None
    return best


def is_following(centre: np.ndarray, track: Track | None, frame: int) -> bool:
    """False where the landmark pass has drifted onto someone else."""
    if track is None:
        return True
    expected = track.position(frame)
    return expected is None or np.linalg.norm(centre - expected) <= FOLLOW_GATE * track.size
