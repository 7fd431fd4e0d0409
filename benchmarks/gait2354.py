"""The OpenSim gait example (`mocap/gait2354_subject01`) made into a trial
that `drakecap ik` and `dynamics` take: a whole stance of each foot, which
walking1 of the lab-validation subject lacks on the right.

What the data needs first, all done here and nowhere in the package:
- Its markers (a gait-lab set: thigh and shank clusters, no knee or ankle
  markers while walking) go onto LaiUhlrich2022: the anatomical ones are
  renamed to the model's markers at the same landmark, the rest are added to
  their body and placed from the static trial as scaling places every
  marker. Arm markers are left out: the static trial is a T-pose, which the
  static IK (started from the arms down) does not find, and arms placed in a
  wrong pose pull the torso off in every walking frame. The hip joint centres
  for scaling come from Harrington et al. (2007)'s regression on the pelvis
  markers.
- It was recorded on an instrumented treadmill: the pelvis stays put while
  the feet are carried back. In a frame moving with the belt (constant
  speed, so Newton's laws hold there unchanged) the floor is still and the
  subject walks over it: markers and centres of pressure get `- v t` along
  the belt. The belt speed is the feet's median speed while their plate
  carries them.
- The subject's mass is the mean total vertical force over a gait cycle / g.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np

from common import PreparedTrial
from drakecap.io.opensim_files import MarkerData, read_storage, read_trc, write_storage, write_trc
from drakecap.constants import GRAVITY
from drakecap.models.library import load_model
from drakecap.models.skeleton import Marker

FOLDER = "mocap/gait2354_subject01"
LOADS_FILE = "subject01_walk1_grf.xml"
BELT_AXIS = 0                                 # x in OpenSim's ground
PLATE_PREFIXES = ("", "1_")                   # right foot, left foot (the .xml's identifiers)
STANCE_LOAD = 200.0                           # N: a foot firmly on its plate


def _renamed() -> dict[str, str]:
    """Gait-lab marker -> the LaiUhlrich2022 marker on the same landmark."""
    names = {}
    for side, foot, upper in (("R", "r", "R"), ("L", "L", "L")):
        names.update({f"{side}.ASIS": f"{foot}.ASIS", f"{side}.Knee.Lat": f"{foot}_knee",
                      f"{side}.Knee.Med": f"{foot}_mknee", f"{side}.Ankle.Lat": f"{foot}_ankle",
                      f"{side}.Ankle.Med": f"{foot}_mankle", f"{side}.Heel": f"{foot}_calc",
                      f"{side}.Toe.Med": f"{foot}_toe", f"{side}.Toe.Tip": f"{foot}_bigtoe",
                      f"{side}.Acromium": f"{upper}_Shoulder"})
    return names


def _added() -> dict[str, tuple[str, float]]:
    """Gait-lab markers with no LaiUhlrich2022 twin -> (body, IK weight);
    weights as the model's markers of the same kind."""
    added = {"V.Sacral": ("pelvis", 25.0), "Sternum": ("torso", 5.0), "R.Temple": ("torso", 1.0),
             "L.Temple": ("torso", 1.0), "Top.Head": ("torso", 1.0)}
    for side, s in (("R", "r"), ("L", "l")):
        for part in ("Upper", "Front", "Rear"):
            added[f"{side}.Thigh.{part}"] = (f"femur_{s}", 4.0)
            added[f"{side}.Shank.{part}"] = (f"tibia_{s}", 4.0)
        for name in ("Midfoot.Sup", "Midfoot.Lat", "Toe.Lat"):
            added[f"{side}.{name}"] = (f"calcn_{s}", 7.0)
    return added


RENAMED, ADDED = _renamed(), _added()


@dataclasses.dataclass
class Gait2354(PreparedTrial):
    """The prepared trial: files in LaiUhlrich2022's terms, in the belt's frame."""

    belt_speed: float

    def summary(self) -> str:
        return (f"treadmill belt {self.belt_speed:+.2f} m/s (markers and centres of pressure moved with it), "
                f"mass {self.mass:.1f} kg from the plates")


def prepare(data: Path, work: Path) -> Gait2354 | None:
    """Writes the trial's files under `work`; None if the data is absent."""
    folder = data / FOLDER
    if not folder.is_dir():
        return None
    work.mkdir(parents=True, exist_ok=True)
    walk = read_trc(folder / "subject01_walk1.trc")
    grf = read_storage(folder / "subject01_walk1_grf.mot")
    speed = _belt_speed(walk, grf)
    markers = _mapped(walk)
    markers.p_GM[:, :, BELT_AXIS] -= speed * markers.time[:, None]
    values = grf.values.copy()
    for prefix in PLATE_PREFIXES:
        values[:, grf.labels.index(f"{prefix}ground_force_px")] -= speed * grf.time
    paths = Gait2354(markers=work / "walk1.trc", static=work / "static.trc", model=work / "model",
                     grf=work / "walk1_grf.mot", loads=folder / LOADS_FILE, mass=_mass(grf),
                     belt_speed=speed)
    write_trc(paths.markers, markers)
    write_trc(paths.static, _mapped(read_trc(folder / "subject01_static.trc"), hip_centres=True))
    write_storage(paths.grf, dataclasses.replace(grf, values=values))
    _model_with_added_markers().save(paths.model)
    return paths


def _mapped(markers: MarkerData, hip_centres: bool = False) -> MarkerData:
    keep = [j for j, name in enumerate(markers.names) if name in RENAMED or name in ADDED]
    names = [RENAMED.get(markers.names[j], markers.names[j]) for j in keep]
    p_GM = markers.p_GM[:, keep]
    if hip_centres:
        right, left = _harrington_hip_centres(markers)
        names += ["R_HJC", "L_HJC"]
        p_GM = np.concatenate([p_GM, right[:, None], left[:, None]], axis=1)
    return MarkerData(markers.time, names, p_GM, markers.rate)


def _harrington_hip_centres(markers: MarkerData) -> tuple[np.ndarray, np.ndarray]:
    """Right and left hip centres (T, 3) in G from the ASIS and the sacral
    marker (Harrington et al. 2007: pelvis width PW and depth PD, offsets
    from the mid-ASIS point along anterior, superior, lateral axes)."""
    r_asis, l_asis, sacral = (markers.p_GM[:, markers.names.index(n)]
                              for n in ("R.ASIS", "L.ASIS", "V.Sacral"))
    mid = 0.5 * (r_asis + l_asis)
    lateral = r_asis - l_asis
    width = np.linalg.norm(lateral, axis=1, keepdims=True)
    lateral /= width
    anterior = mid - sacral
    depth = np.linalg.norm(anterior, axis=1, keepdims=True)
    anterior -= np.sum(anterior * lateral, axis=1, keepdims=True) * lateral
    anterior /= np.linalg.norm(anterior, axis=1, keepdims=True)
    superior = np.cross(lateral, anterior)
    offset = (-0.24 * depth - 0.0099) * anterior + (-0.30 * width - 0.0109) * superior
    side = (0.33 * width + 0.0073) * lateral
    return mid + offset + side, mid + offset - side


def _belt_speed(walk: MarkerData, grf) -> float:
    """The belt's velocity along x (m/s): the midfoot markers' median speed
    while their plate carries the foot."""
    speeds = []
    for prefix, marker in zip(PLATE_PREFIXES, ("R.Midfoot.Sup", "L.Midfoot.Sup")):
        speed = np.gradient(walk.p_GM[:, walk.names.index(marker), BELT_AXIS], walk.time)
        load = np.interp(walk.time, grf.time, grf.column(f"{prefix}ground_force_vy"))
        speeds.append(speed[load > STANCE_LOAD])
    return float(np.median(np.concatenate(speeds)))


def _mass(grf) -> float:
    """Mean total vertical force over the whole gait cycles in the trial / g:
    from the first right heel strike to the last."""
    vertical = sum(grf.column(f"{prefix}ground_force_vy") for prefix in PLATE_PREFIXES)
    right = grf.column(f"{PLATE_PREFIXES[0]}ground_force_vy") > STANCE_LOAD / 10
    strikes = np.flatnonzero(right[1:] & ~right[:-1]) + 1
    return float(vertical[strikes[0]:strikes[-1]].mean() / GRAVITY)


def _model_with_added_markers():
    skeleton = copy.deepcopy(load_model("LaiUhlrich2022"))
    # The sacral marker sits between the PSIS; the static IK uses it to tilt
    # the pelvis, so it starts there. The others are placed from the static
    # trial wherever they start.
    p_PS = 0.5 * (np.array(skeleton.marker("r.PSIS").p_BM) + np.array(skeleton.marker("L.PSIS").p_BM))
    for name, (body, weight) in ADDED.items():
        p_BM = p_PS.tolist() if name == "V.Sacral" else [0.0, 0.0, 0.0]
        skeleton.markers.append(Marker(name, body, p_BM, weight))
    skeleton.static_pose.marker_weights["V.Sacral"] = 10.0
    # The subject stands with the feet flat. Left free, the static subtalar
    # angles come out 16 and 24 deg (the heel and first-metatarsal markers
    # fitted to the model's toe marker, on the second metatarsal) and every
    # walking frame inherits the roll. Measured: free, KAM first-peak errors
    # -0.11 r / -0.98 l %BW*ht; held at 0 (the feet then stand 3-4 deg off
    # flat, the legs being apart), +0.35 / -0.88; at the angles that stand
    # them flat (5.6 / 4.6 deg), +0.25 / -0.97.
    for side in "rl":
        skeleton.static_pose.coordinate_targets[f"subtalar_angle_{side}"] = [0.0, 1.0]
    return skeleton
