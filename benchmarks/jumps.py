"""Drop jumps without force plates, against the plates: the lab-validation subject's DJ1 and
DJAsym1 (a drop from a box on no plate, a landing, a jump, a 0.4 s flight and the next landing).

    python benchmarks/jumps.py [--data ../shared/data] [--trials DJ1 DJAsym1]
                               [--conditions default "left 45" "noise 5 px"] [--no-video] [--config FILE]

Two routes per trial, each through `dynamics` with the jump's settings on the window `process`
would pick (`jump_window`: from just before the first landing to just after the flight's):
- from the mocap's kinematics (`ik` of the markers);
- from video: the `synthetic_monocular` phone under each condition -> `refine` (as a jump)
  -> `ik --static-on-floor`, as `process` runs them.
Scored against the plates (plate 1 under the right foot, plate 2 under the left): vertical GRF
MAE over the landing contact (per foot and both together, %BW), the landing's peak per foot
(% error), contact and flight time (ms), jump height from the flight time and from the centre of
mass (cm), the landing forces' asymmetry (its side), per leg the peak knee abduction moment (Nm),
the knee's peak valgus and its flexion at initial contact (deg); joint moments against `drakecap id` with the plates (mocap
route, MAE per joint, Nm). The plates' outcomes are the same measures (`jump_outcomes`) of
the plates' forces on the mocap's kinematics. `--config FILE`: the dynamics with a settings file
(as `drakecap dynamics --config`) instead of configs/jump.yaml.
"""

from __future__ import annotations

import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

from common import video_route_parser
from dynamics_labvalidation import JOINTS, LAB_PLATES, Plates
from synthetic_monocular import CONDITIONS, monocular_ik, reference_ik
from drakecap.activities.base import Simulated
from drakecap.activities.jump import jump_outcomes, jump_window
from drakecap.config import load_config
from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.filters import smooth_derivatives
from drakecap.io.kinematics_file import read_kinematics
from drakecap.io.layout import ProcessFolder
from drakecap.io.opensim_files import read_storage
from drakecap.kinetics import run_id
from drakecap.models.library import load_model
from drakecap.models.plant import build_plant
from drakecap.activities import get_activity
from drakecap.simulation import run_dynamics

TRIALS = ("DJ1", "DJAsym1")


def main() -> int:
    parser = video_route_parser(__doc__, TRIALS, list(CONDITIONS))
    parser.add_argument("--no-video", action="store_true", help="the mocap route only")
    parser.add_argument("--config", type=Path, help="dynamics settings instead of configs/jump.yaml")
    args = parser.parse_args()
    subject = args.data / "mocap" / "labvalidation_subject4"
    if not subject.is_dir():
        print(f"no lab-validation data at {subject}: nothing to benchmark")
        return 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="jumps_") as work:
        work = Path(work)
        for trial in args.trials:
            plates = Plates(subject / f"ID/{trial}_grf.mot", subject / f"ID/{trial}_external_forces.xml", LAB_PLATES)
            (work / trial).mkdir()
            reference = reference_ik(subject, trial, work / trial)
            mocap = work / trial / "mocap_ik"
            truth = plate_outcomes(plates, mocap)
            print(f"\n== {trial}: plates: " + _figures(truth), flush=True)
            routes = {"mocap": (mocap, _mocap_window(mocap))}
            if not args.no_video:
                for condition in args.conditions:
                    out = work / trial / condition.replace(" ", "_")
                    out.mkdir()
                    seed = [0, zlib.crc32(trial.encode()), zlib.crc32(condition.encode())]
                    monocular_ik(subject, trial, True, reference["height"], out, CONDITIONS[condition],
                                 np.random.default_rng(seed))
                    routes[f"video, {condition}"] = (out / "ik", get_activity("jump").windows(ProcessFolder(out))[0])
            for route, (ik, window) in routes.items():
                row = score(plates, truth, ik, window, work / trial / route.replace(" ", "_").replace(",", ""),
                            moments=route == "mocap", config=args.config)
                row.update(trial=trial, route=route)
                rows.append(row)
                print(f"{trial:8s} {route:22s} {window[0]:.2f}-{window[1]:.2f} s: "
                      + ", ".join(f"{k} {v}" for k, v in row.items() if k not in ("trial", "route")), flush=True)
    print("\nmeans over the trials:")
    for route in dict.fromkeys(r["route"] for r in rows):
        mine = [r for r in rows if r["route"] == route and r.get("converged")]
        if not mine:
            print(f"  {route}: none converged")
            continue
        keys = [k for k, v in mine[0].items() if isinstance(v, float)]
        print(f"  {route} ({len(mine)} of {sum(r['route'] == route for r in rows)} converged): "
              + ", ".join(f"{k} {np.mean([abs(r[k]) for r in mine if r.get(k) is not None]):.3g}" for k in keys))
    return 0


def _mocap_window(ik: Path) -> list[float]:
    skeleton = load_model(str(ik / "model"))
    time_s, x = read_kinematics(ik / "kinematics.mot", skeleton)
    return jump_window(time_s - time_s[0], x[:, [c.name for c in skeleton.coordinates].index("pelvis_ty")])


def plate_outcomes(plates: Plates, ik: Path) -> dict:
    """`jump_outcomes` of the plates' forces (at their own samples) on the mocap's kinematics
    (low-passed as the jump's dynamics low-passes them), over the window `process` picks."""
    skeleton = load_model(str(ik / "model"))
    sp = build_plant(skeleton)
    time_s, x = read_kinematics(ik / "kinematics.mot", skeleton)
    x, xd, _ = smooth_derivatives(time_s, x, load_config("jump").dynamics.filter_hz)
    window = _mocap_window(ik)
    samples = read_storage(plates.grf).time
    t = samples[(samples >= window[0] - 1e-9) & (samples <= window[1] + 1e-9)]
    on = lambda values: np.column_stack([np.interp(t, time_s, c) for c in values.T])  # noqa: E731
    return jump_outcomes(Simulated(sp, t, on(x), on(xd), plates.feet(t), None))


def score(plates: Plates, truth: dict, ik: Path, window, out: Path, moments: bool, config: Path | None) -> dict:
    """One route's window through `dynamics` (as a jump; `config`: with these settings), scored
    against the plates."""
    began = time.perf_counter()
    try:
        result = run_dynamics(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"), activity="jump",
                              out_dir=out / "dynamics", start=window[0], end=window[1], quiet=True,
                              config_path=config)
    except DrakecapError as error:
        return {"converged": False, "error": str(error).split(";")[0]}
    row = {"converged": True, "iterations": result.report["solver"]["iterations"],
           "wall_s": round(time.perf_counter() - began, 1)}
    found = result.report["outcomes"]
    weight = result.skeleton.mass * GRAVITY
    grf = read_storage(out / "dynamics" / "grf.mot")
    t = grf.time
    feet = plates.feet(t)
    landing = truth.get("landing_s")
    contact = (t >= landing[0]) & (t <= landing[1]) if landing else np.zeros(len(t), bool)
    both_sim, both_plate = np.zeros(len(t)), np.zeros(len(t))
    for side in ("r", "l"):
        simulated, measured = grf.column(f"ground_force_{side}_vy"), feet[side][0][:, 2]
        both_sim += simulated
        both_plate += measured
        if contact.any():
            row[f"vGRF_MAE_{side}_pct"] = round(float(100 * np.abs(simulated - measured)[contact].mean() / weight), 1)
        ours, theirs = (found.get("landing_peak_vertical_grf_bw") or {}).get(side), \
            (truth.get("landing_peak_vertical_grf_bw") or {}).get(side)
        if ours is not None and theirs:
            row[f"peak_{side}_err_pct"] = round(100 * (ours - theirs) / theirs, 1)
    if contact.any():
        row["vGRF_MAE_both_pct"] = round(float(100 * np.abs(both_sim - both_plate)[contact].mean() / weight), 1)
    for name, key, scale in (("contact_err_ms", "contact_time_s", 1000), ("flight_err_ms", "flight_time_s", 1000),
                             ("height_flight_err_cm", "jump_height_flight_m", 100),
                             ("height_com_err_cm", "jump_height_com_m", 100)):
        if found.get(key) is not None and truth.get(key) is not None:
            row[name] = round(float(scale * (found[key] - truth[key])), 1)
    for name, key in (("knee_abduction_err_{}_Nm", "knee_abduction_moment_peak_Nm"),
                      ("valgus_err_{}_deg", "knee_valgus_peak_deg"),
                      ("knee_flexion_ic_err_{}_deg", "knee_flexion_initial_contact_deg")):
        for side in ("r", "l"):
            ours, theirs = (found.get(key) or {}).get(side), (truth.get(key) or {}).get(side)
            if ours is not None and theirs is not None:
                row[name.format(side)] = round(float(ours - theirs), 1)
    if found.get("landing_force_asymmetry_pct") is not None and truth.get("landing_force_asymmetry_pct") is not None:
        row["asymmetry_pct"] = f"{found['landing_force_asymmetry_pct']:+.0f} vs {truth['landing_force_asymmetry_pct']:+.0f}"
    if moments:
        reference = run_id(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"), grf_path=plates.grf,
                           external_forces_path=plates.loads, out_dir=out / "id", start=window[0], end=window[1],
                           quiet=True, bodies=plates.bodies)
        simulated = read_storage(out / "dynamics" / "joint_moments.sto")
        for joint in JOINTS:
            errors = [np.abs(simulated.column(f"{joint}_{side}_moment")
                             - np.interp(simulated.time, reference.time, reference.column(f"{joint}_{side}")))[
                (simulated.time >= landing[0]) & (simulated.time <= landing[1])].mean() for side in "rl"]
            row[f"{joint}_MAE_Nm"] = round(float(np.mean(errors)), 1)
    return row


def _figures(outcomes: dict) -> str:
    def plain(v):
        if isinstance(v, dict):
            return "/".join(plain(x) for x in v.values())
        if isinstance(v, list):
            return "-".join(plain(x) for x in v)
        return "-" if v is None else f"{v:.3g}"
    return ", ".join(f"{k} {plain(v)}" for k, v in outcomes.items())


if __name__ == "__main__":
    raise SystemExit(main())
