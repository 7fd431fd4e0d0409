"""opensim-core's C3D test walk (`mocap/c3d/walking2.c3d`) made into a trial that
`drakecap ik`, `dynamics` and `id` take: an overground walk with a whole stance
of each foot on a force plate (left on plate 2, then right on plate 1), so the
knee adduction moment's first peak gets two more stances to be scored on.

What the data needs first, all done here and nowhere in the package:
- Markers (drakecap.io.c3d) are cropped to the frames where all of them are
  seen. The anatomical ones are renamed to the LaiUhlrich2022
  markers on the same landmark (the lateral femoral condyle is the model's
  knee marker, the second metatarsal head its toe marker); clusters and the
  rest are added to their bodies and placed from the scaling frame, as scaling
  places every marker. The lab's hip centres are the model's.
- There is no static trial: scaling takes one frame of the walk, where the
  right foot is flat (its heel and toe markers both lowest). The
  standing-pose targets give way to what that frame is: the right foot flat
  on the floor (the ankle at the shank's forward tilt); the swinging left
  ankle at its angle in its own foot-flat frame, plus how much the shank-to-foot marker angle has changed
  since; subtalar angles 0. The static IK leaves the heel and toe markers
  out, so these targets, not the markers (this lab's heel marker sits higher
  on the heel than the model's: fitted, the feet stood 12 deg toe-down and
  rolled 25 deg), set the feet where every foot marker is then placed.
- Plates: ezc3d's force and moment about each plate's centre, less their
  unloaded offsets (13.8 and 20.2 N of vertical force), then the centre of
  pressure and free moment from them; zero where the plate carries under
  STANCE_LOAD. Written in the layout of gait2354's .mot, so its ExternalLoads
  .xml (first force on calcn_r, the "1_" one on calcn_l) applies.
- The subject's mass: the two stances' vertical impulse over the stride that
  holds them (left heel strike to left heel strike) / g.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np

from common import PreparedTrial
from drakecap.io.c3d import read_c3d
from drakecap.io.opensim_files import R_GW, MarkerData, TimeSeries, write_storage, write_trc
from drakecap.constants import GRAVITY
from drakecap.models.library import load_model
from drakecap.models.skeleton import Marker
from gait2354 import FOLDER as GAIT2354_FOLDER
from gait2354 import LOADS_FILE

FOLDER, FILE = "mocap/c3d", "walking2.c3d"
STANCE_LOAD = 20.0                             # N: a foot on its plate
PLATE_PREFIXES = ("", "1_")                    # plate 1 (right foot), plate 2 (left foot)


def _renamed() -> dict[str, str]:
    names = {"C7": "C7", "RHJC": "R_HJC", "LHJC": "L_HJC"}
    for side, foot in (("R", "r"), ("L", "L")):
        names.update({f"{side}ASI": f"{foot}.ASIS", f"{side}PSI": f"{foot}.PSIS", f"{side}LFC": f"{foot}_knee",
                      f"{side}MFC": f"{foot}_mknee", f"{side}LMAL": f"{foot}_ankle",
                      f"{side}MMAL": f"{foot}_mankle", f"{side}CAL": f"{foot}_calc", f"{side}MT2": f"{foot}_toe"})
    return names


def _added() -> dict[str, tuple[str, float]]:
    """Markers with no LaiUhlrich2022 twin -> (body, IK weight), weighted as
    the model's markers of the same kind."""
    added = {name: ("torso", 1.0) for name in ("T10", "STRN", "CLAV", "RFHD", "LFHD", "RBHD", "LBHD")}
    for side, s in (("R", "r"), ("L", "l")):
        for k in (1, 2, 3):
            added[f"{side}TH{k}"] = (f"femur_{s}", 4.0)
            added[f"{side}TB{k}"] = (f"tibia_{s}", 4.0)
        added[f"{side}MT1"] = (f"calcn_{s}", 7.0)
    return added


RENAMED, ADDED = _renamed(), _added()


@dataclasses.dataclass
class Walking2(PreparedTrial):
    """The prepared trial, in LaiUhlrich2022's terms and OpenSim's frames."""

    stances: dict[str, tuple[float, float]]    # per foot ("r", "l"): on its plate, s

    def summary(self) -> str:
        return (f"overground, stances on the plates r {self.stances['r'][0]:.2f}-{self.stances['r'][1]:.2f} s, "
                f"l {self.stances['l'][0]:.2f}-{self.stances['l'][1]:.2f} s; mass {self.mass:.1f} kg from "
                f"their impulse over the stride")


def prepare(data: Path, work: Path) -> Walking2 | None:
    """Writes the trial's files under `work`; None if the data is absent."""
    path = data / FOLDER / FILE
    if not path.is_file():
        return None
    work.mkdir(parents=True, exist_ok=True)
    markers = _markers(path)
    plates = _plates(path, markers.time[[0, -1]])
    stances = {}
    for prefix, side in zip(PLATE_PREFIXES, "rl"):
        loaded = plates.time[plates.column(f"{prefix}ground_force_vy") > STANCE_LOAD]
        stances[side] = (float(loaded[0]), float(loaded[-1]))
    paths = Walking2(markers=work / "walking2.trc", static=work / "static.trc", model=work / "model",
                     grf=work / "walking2_grf.mot", loads=data / GAIT2354_FOLDER / LOADS_FILE,
                     mass=_mass(plates, markers, stances), stances=stances)
    write_trc(paths.markers, markers)
    right, left = (_foot_flat(markers, side, stances[side]) for side in "rl")
    write_trc(paths.static, MarkerData(np.arange(5) / markers.rate, markers.names,
                                       np.repeat(markers.p_GM[right:right + 1], 5, axis=0), markers.rate))
    write_storage(paths.grf, plates)
    _model_with_added_markers(_ankle_angle(markers, right, "r", right),
                              _ankle_angle(markers, right, "l", left)).save(paths.model)
    return paths


def _markers(path: Path) -> MarkerData:
    markers, _ = read_c3d(path)
    keep = [j for j, name in enumerate(markers.names) if name in RENAMED or name in ADDED]
    p_GM = markers.p_GM[:, keep]
    seen = np.flatnonzero(np.isfinite(p_GM).all(axis=(1, 2)))
    span = slice(seen[0], seen[-1] + 1)
    return MarkerData(markers.time[span], [RENAMED.get(markers.names[j], markers.names[j]) for j in keep],
                      p_GM[span], markers.rate)


def _plates(path: Path, span: np.ndarray) -> TimeSeries:
    """Both plates' force, centre of pressure and free moment in G (N, m, Nm)
    over the markers' time span, in the layout of gait2354's .mot. From
    ezc3d's wrench about each plate's centre rather than its centre of
    pressure (drakecap.io.c3d's), which it computes before the offsets are
    taken out: 14-20 N of vertical offset would move it by up to 6 mm."""
    import ezc3d

    c3d = ezc3d.c3d(str(path), extract_forceplat_data=True)
    rate = float(c3d["parameters"]["ANALOG"]["RATE"]["value"][0])
    columns, labels = [], []
    for prefix, plate in zip(PLATE_PREFIXES, c3d["data"]["platform"]):
        force, moment = plate["force"].T, plate["moment"].T / 1000.0          # (K, 3) N, Nm about the centre
        time_s = np.arange(len(force)) / rate
        unloaded = force[:, 2] < STANCE_LOAD
        force = force - force[unloaded].mean(0)
        moment = moment - moment[unloaded].mean(0)
        on = force[:, 2] > STANCE_LOAD
        fz = np.where(on, force[:, 2], 1.0)
        r = np.column_stack([-moment[:, 1] / fz, moment[:, 0] / fz, np.zeros(len(fz))])
        cop_W = plate["corners"].mean(axis=1) / 1000.0 + r
        free = moment[:, 2] - (r[:, 0] * force[:, 1] - r[:, 1] * force[:, 0])
        force, cop_W, free = force * on[:, None], cop_W * on[:, None], free * on
        torque_W = np.column_stack([np.zeros((len(free), 2)), free])
        columns += [force @ R_GW.T, cop_W @ R_GW.T, torque_W @ R_GW.T]
        labels += [f"{prefix}ground_force_v{a}" for a in "xyz"] + [f"{prefix}ground_force_p{a}" for a in "xyz"]
        labels += [f"{prefix}ground_torque_{a}" for a in "xyz"]
    inside = (time_s >= span[0]) & (time_s <= span[1])
    return TimeSeries(time_s[inside], labels, np.hstack(columns)[inside])


def _mass(plates: TimeSeries, markers: MarkerData, stances: dict) -> float:
    """Vertical impulse of both stances / (g * the stride from the left heel
    strike to the next): a periodic walk carries its weight over a stride."""
    heel = markers.p_GM[:, markers.names.index("L_calc"), 1]
    low = heel < heel.min() + 0.02
    strikes = markers.time[np.flatnonzero(low[1:] & ~low[:-1]) + 1]
    stride = float(strikes[strikes > stances["l"][0] + 0.2][0] - stances["l"][0])
    vertical = sum(plates.column(f"{prefix}ground_force_vy") for prefix in PLATE_PREFIXES)
    return float(np.trapezoid(vertical, plates.time) / (GRAVITY * stride))


def _foot_flat(markers: MarkerData, side: str, stance: tuple[float, float]) -> int:
    """The frame of a stance where heel and toe markers are both lowest (the
    foot flat: this subject's heel rises from a third of the stance)."""
    prefix = "r" if side == "r" else "L"
    inside = np.flatnonzero((markers.time >= stance[0]) & (markers.time <= stance[1]))
    heights = [markers.p_GM[inside, markers.names.index(f"{prefix}_{n}"), 1] for n in ("calc", "toe")]
    return int(inside[np.argmin(sum(h - h.min() for h in heights))])


def _ankle_angle(markers: MarkerData, frame: int, side: str, flat: int) -> float:
    """The ankle's angle (rad, dorsiflexion +) in `frame`: the shank's forward
    tilt from vertical in `flat`, a frame with the foot flat on the floor, plus
    how much the angle between shank and heel-toe line has closed since."""
    prefix = "r" if side == "r" else "L"
    p = {n: markers.p_GM[:, markers.names.index(f"{prefix}_{n}")] for n in ("knee", "mknee", "ankle", "mankle",
                                                                             "calc", "toe")}
    shank = 0.5 * (p["knee"] + p["mknee"]) - 0.5 * (p["ankle"] + p["mankle"])     # (T, 3) in G, y up
    foot = p["toe"] - p["calc"]
    between = np.arccos(np.clip(np.sum(shank * foot, 1) / np.linalg.norm(shank, axis=1) / np.linalg.norm(foot, axis=1),
                              -1.0, 1.0))
    return float(np.arctan2(shank[flat, 0], shank[flat, 1]) + between[flat] - between[frame])


def _model_with_added_markers(ankle_r: float, ankle_l: float):
    skeleton = copy.deepcopy(load_model("LaiUhlrich2022"))
    for name, (body, weight) in ADDED.items():
        skeleton.markers.append(Marker(name, body, [0.0, 0.0, 0.0], weight))
    static = skeleton.static_pose
    static.coordinate_targets = {"ankle_angle_r": [ankle_r, 1.0], "ankle_angle_l": [ankle_l, 1.0],
                                 "subtalar_angle_r": [0.0, 1.0], "subtalar_angle_l": [0.0, 1.0]}
    for name in ("r_calc", "r_toe", "L_calc", "L_toe"):
        static.marker_weights[name] = 0.0
    return skeleton
