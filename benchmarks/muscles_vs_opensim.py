"""Muscle forces against OpenSim 4.6's StaticOptimization, from the lab's force plates.

    python benchmarks/muscles_vs_opensim.py [--data ../shared/data] [--trials STS1 squats1 walking1]

Both start from the same IK (drakecap ik of the markers, LaiUhlrich2022 scaled on static1;
OpenSim's model scaled by the same factors and to the same mass), filtered once at 6 Hz, and
the same force plates (plate 1 on calcn_r, plate 2 on calcn_l). drakecap: `drakecap id` then
`drakecap muscles` (rigid-tendon De Groote muscles, activation dynamics). OpenSim: StaticOptimization (sum of squared activations, every
frame apart, inextensible tendons) of the model with its muscles made DeGrooteFregly2016Muscles
by OpenSim's own replaceMuscles (the curves drakecap uses), and, for comparison, with the
model's own Millard2012 muscles, whose LaiUhlrich2022 curves are wider; the same reserves
(1 Nm per unit control on every muscle-actuated coordinate) and free actuators on the pelvis,
trunk and arms, which our problem leaves out. The windows: STS1's first rise (the pelvis
from 20 % to 95 % of its rise), squats1's first squat (standing to standing) and the whole
walking1 (1.3 s: the left stance whole). Printed: how far the net moments StaticOptimization
met are from drakecap id's (the two problems' inputs); per muscle group and side, the correlation
of force over time, the peaks, their difference; the reserves' share; the wall times; and
drakecap's static problem with OpenSim's two departures put in (its gastrocnemius lengths, its
active force without cos(pennation)), which leaves the two implementations' own difference.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import lab_validation_arguments  # noqa: E402
from muscle_paths import _opensim_model  # noqa: E402

from drakecap.filters import smooth_derivatives  # noqa: E402
from drakecap.io.kinematics_file import read_kinematics, write_kinematics  # noqa: E402
from drakecap.io.layout import FORCES_FILE, MOMENTS_FILE  # noqa: E402
from drakecap.io.moments_file import Kinetics  # noqa: E402
from drakecap.io.opensim_files import TimeSeries, read_storage  # noqa: E402
from drakecap.kinematics import run_ik  # noqa: E402
from drakecap.kinetics import run_id  # noqa: E402
from drakecap.models.skeleton import Skeleton  # noqa: E402
from drakecap.models.muscle_model import MUSCLE_GROUPS  # noqa: E402
from drakecap.muscles import run_muscles  # noqa: E402

MASS = 60.0
CUTOFF_HZ = 6.0
PLATES = {"ForcePlate1": "calcn_r", "ForcePlate2": "calcn_l"}
END_PAD_S = 0.1


def _window(trial: str, time_s: np.ndarray, pelvis_y: np.ndarray) -> tuple[float, float]:
    low, high = np.percentile(pelvis_y, 2), np.percentile(pelvis_y, 98)
    level = (pelvis_y - low) / (high - low)
    if trial.startswith("STS"):
        start = np.flatnonzero(level > 0.2)[0]
        end = start + np.flatnonzero(level[start:] > 0.95)[0]
    elif trial.startswith("squat"):
        down = np.flatnonzero(level < 0.9)[0]
        start = np.flatnonzero(level[:down] > 0.95)[-1]
        bottom = down + np.argmin(level[down:down + int(3 / np.median(np.diff(time_s)))])
        end = bottom + np.flatnonzero(level[bottom:] > 0.95)[0]
    else:
        start, end = 5, len(time_s) - 6
    return float(time_s[start]), float(time_s[end])


def _loads_xml(path: Path, grf: Path) -> None:
    forces = "".join(
        f"""<ExternalForce name="{name}"><applied_to_body>{body}</applied_to_body>
<force_expressed_in_body>ground</force_expressed_in_body><point_expressed_in_body>ground</point_expressed_in_body>
<force_identifier>ground_force_{i}_v</force_identifier><point_identifier>ground_force_{i}_p</point_identifier>
<torque_identifier>ground_force_{i}_m</torque_identifier></ExternalForce>"""
        for i, (name, body) in enumerate(PLATES.items(), 1))
    path.write_text(f"""<?xml version="1.0"?><OpenSimDocument Version="40000"><ExternalLoads name="plates">
<objects>{forces}</objects><datafile>{grf}</datafile></ExternalLoads></OpenSimDocument>""")


def _opensim_so(model, state, actuated: list[str], kinematics: Path, loads: Path, work: Path,
                t0: float, t1: float, de_groote: bool):
    """StaticOptimization of `model` with reserves: 1 Nm on `actuated`, 1e4 elsewhere; its
    muscles replaced by DeGrooteFregly2016Muscles (as OpenSim converts them) if `de_groote`;
    -> its forces over t0-t1, and its wall time."""
    import opensim as osim

    # Its last frame is its coordinate spline's end, where the moments it meets are 1-1.6 Nm
    # off at the knees: it runs on past t1 where the trial allows.
    end = min(t1 + END_PAD_S, float(read_storage(kinematics).time[-1]))

    tag = "dgf" if de_groote else "millard"
    if de_groote:
        osim.DeGrooteFregly2016Muscle.replaceMuscles(model)
        for muscle in model.getMuscles():
            muscle.set_ignore_tendon_compliance(True)
        state = model.initSystem()
    free = [c.getName() for c in model.getCoordinateSet() if not (c.get_locked() or c.isConstrained(state))]
    forces = model.updForceSet()
    for i in reversed(range(forces.getSize())):
        if forces.get(i).getConcreteClassName() == "CoordinateActuator":
            forces.remove(i)
    for name in free:
        actuator = osim.CoordinateActuator(name)
        actuator.setName(f"{name}_reserve")
        actuator.setOptimalForce(1.0 if name in actuated else 1e4)
        actuator.setMinControl(-np.inf)
        actuator.setMaxControl(np.inf)
        model.addForce(actuator)
    model.finalizeConnections()
    model_path = work / f"so_{tag}.osim"
    model.printToXML(str(model_path))
    setup = work / f"so_{tag}.xml"
    setup.write_text(f"""<?xml version="1.0"?><OpenSimDocument Version="40000"><AnalyzeTool name="so_{tag}">
<model_file>{model_path}</model_file><replace_force_set>false</replace_force_set>
<results_directory>{work}</results_directory><initial_time>{t0}</initial_time><final_time>{end}</final_time>
<solve_for_equilibrium_for_auxiliary_states>false</solve_for_equilibrium_for_auxiliary_states>
<AnalysisSet><objects><StaticOptimization name="StaticOptimization"><on>true</on>
<start_time>{t0}</start_time><end_time>{end}</end_time><step_interval>1</step_interval>
<use_model_force_set>true</use_model_force_set><activation_exponent>2</activation_exponent>
<use_muscle_physiology>true</use_muscle_physiology><optimizer_convergence_criterion>0.0001</optimizer_convergence_criterion>
<optimizer_max_iterations>200</optimizer_max_iterations></StaticOptimization></objects></AnalysisSet>
<external_loads_file>{loads}</external_loads_file><coordinates_file>{kinematics}</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>-1</lowpass_cutoff_frequency_for_coordinates>
</AnalyzeTool></OpenSimDocument>""")
    begin = time.perf_counter()
    osim.AnalyzeTool(str(setup)).run()
    wall = time.perf_counter() - begin
    forces = read_storage(work / f"so_{tag}_StaticOptimization_force.sto")
    kept = forces.time <= t1 + 1e-6
    return TimeSeries(forces.time[kept], forces.labels, forces.values[kept], forces.name), wall


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a, b)[0, 1]) if a.std() > 1e-9 and b.std() > 1e-9 else float("nan")


def _total_share(peer, actuated: list[str], moments: Kinetics) -> float:
    """OpenSim's reserves summed over time and coordinates, over the joint moments'."""
    total = sum(np.abs(np.interp(moments.time, peer.time, peer.column(f"{c}_reserve"))).sum() for c in actuated)
    return float(total / max(sum(np.abs(moments.column(c)).sum() for c in actuated), 1e-9))


def _paths(out: Path):
    """drakecap's inputs of OUT/id and its muscle paths over them."""
    from drakecap.models.muscle_paths import MusclePaths
    from drakecap.models.plant import build_plant
    from drakecap.muscles import muscle_inputs

    inputs = muscle_inputs(out / "id")
    sp = build_plant(inputs.skeleton)
    return inputs, sp, MusclePaths(sp).evaluate(inputs.coordinates)


def _moment_check(inputs, sp, state, theirs, actuated: list[str]) -> tuple[float, str]:
    """The net moments StaticOptimization met (its forces through drakecap's moment arms, plus
    its reserves) against drakecap id's: the two problems' inputs agree where this is small.
    -> the largest difference (Nm) and its coordinate."""
    forces = np.stack([np.interp(inputs.time, theirs.time, theirs.column(m.name)) for m in inputs.skeleton.muscles], 1)
    worst = (0.0, "")
    for name in actuated:
        j = sp.coordinate_names.index(name)
        met = (forces * state.moment_arms[:, :, j]).sum(1) + np.interp(inputs.time, theirs.time,
                                                                       theirs.column(f"{name}_reserve"))
        worst = max(worst, (float(np.abs(met - inputs.moments.forces[:, j]).max()), name))
    return worst


def _as_opensim_computes_it(data: Path, inputs, sp, state, theirs, weight: float) -> list[tuple[float, float]]:
    """drakecap's static problem with OpenSim's two departures put in: its gastrocnemius lengths,
    which carry its stale wrap points (benchmarks/muscle_paths.py), and the active force it uses,
    DeGrooteFregly2016Muscle::calcInextensibleTendonActiveFiberForce, which is along the fibre (no
    cos(pennation)) though StaticOptimization applies it along the tendon. What remains is the two
    implementations'. Prints each group's peaks; -> (|peak difference|, correlation) per group."""
    import opensim as osim

    from drakecap.models.muscle_model import fiber_state
    from drakecap.solvers.muscle_redundancy import RedundancyGoals, RedundancyProblem, solve_redundancy

    skeleton = inputs.skeleton
    names = [m.name for m in skeleton.muscles]
    gastrocnemii = [names.index(f"{m}_{s}") for s in "rl" for m in ("gasmed", "gaslat")]
    model, osim_state = _opensim_model(data / "models/LaiUhlrich2022.osim", skeleton)
    handles = [model.getCoordinateSet().get(n) for n in sp.coordinate_names]
    lengths = state.lengths.copy()
    for k, values in enumerate(inputs.coordinates):
        for handle, value in zip(handles, values):
            handle.setValue(osim_state, float(value), False)
        model.assemble(osim_state)
        model.realizePosition(osim_state)
        for j in gastrocnemii:
            lengths[k, j] = osim.Muscle.safeDownCast(model.getMuscles().get(names[j])).getLength(osim_state)
    reach = np.abs(state.moment_arms).max(axis=(0, 1))
    actuated = [i for i, n in enumerate(sp.coordinate_names) if reach[i] > 1e-3 and not n.startswith("pelvis_")]
    fibers = fiber_state(skeleton.muscles, lengths, state.lengthening_speeds(inputs.speeds))
    fibers.passive[:] = 0.0
    fibers.active = fibers.active / np.maximum(fibers.cos_pennation, 1e-6)
    solution = solve_redundancy(RedundancyProblem(inputs.time, state.moment_arms[:, :, actuated], fibers.active,
                                                  fibers.passive, inputs.moments.forces[:, actuated],
                                                  RedundancyGoals(), dynamics=False))
    rows = []
    print(f"as OpenSim computes it (its gastrocnemius lengths, up to {1e3 * np.abs(lengths - state.lengths).max():.1f} "
          "mm shorter; its active force without cos(pennation)): r, peaks drakecap / OpenSim (BW)")
    line = []
    for group, members in MUSCLE_GROUPS.items():
        for side in "rl":
            a = sum(solution.forces[:, names.index(f"{m}_{side}")] for m in members)
            b = np.interp(inputs.time, theirs.time, sum(theirs.column(f"{m}_{side}") for m in members))
            rows.append((abs(a.max() - b.max()) / max(b.max(), 1e-9), _correlation(a, b)))
            line.append(f"{group}_{side} {rows[-1][1]:.3f} {a.max() / weight:.2f}/{b.max() / weight:.2f}")
    for i in range(0, len(line), 4):
        print("  " + ";  ".join(line[i:i + 4]))
    return rows


def prepare_trial(subject: Path, trial: str, out: Path) -> tuple[Skeleton, float, float]:
    """IK of the trial's markers (OUT/ik), its kinematics filtered once (OUT/filtered.mot), the
    force plates (OUT/loads.xml) and `drakecap id` over the trial's window (OUT/id) -> the
    scaled model and the window (s)."""
    run_ik(markers_path=subject / f"MarkerData/{trial}.trc", static_path=subject / "MarkerData/static1.trc",
           mass=MASS, out_dir=out / "ik", quiet=True)
    skeleton = Skeleton.load(out / "ik/model")
    kinematics = read_storage(out / "ik/kinematics.mot")
    t0, t1 = _window(trial, kinematics.time, kinematics.column("pelvis_ty"))
    _loads_xml(out / "loads.xml", subject / f"ID/{trial}_grf.mot")
    # Both filter the kinematics the same way once (6 Hz, ours), and neither again: the
    # moments then differ only by the two inverse dynamics (0.1 Nm, id_vs_opensim.py).
    time_s, values = read_kinematics(out / "ik/kinematics.mot", skeleton)
    write_kinematics(out / "filtered.mot", skeleton, time_s, smooth_derivatives(time_s, values, CUTOFF_HZ)[0])
    run_id(kinematics_path=out / "filtered.mot", model=str(out / "ik/model"),
           grf_path=subject / f"ID/{trial}_grf.mot", external_forces_path=out / "loads.xml", out_dir=out / "id",
           cutoff_hz=None, start=t0, end=t1, quiet=True)
    return skeleton, t0, t1


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0], opensim=True)
    if subject is None:
        return 1
    trials = args.trials if args.trials != ["walking1", "squats1", "STS1"] else ["STS1", "squats1", "walking1"]
    work = Path(tempfile.mkdtemp(prefix="muscles_bench_"))
    all_r, all_peak, as_opensim = [], [], []
    for trial in trials:
        out = work / trial
        skeleton, t0, t1 = prepare_trial(subject, trial, out)
        loads = out / "loads.xml"
        # StaticOptimization leaves the fibres' passive forces out (it overrides each muscle's
        # force with activation x active force) and solves every frame apart: the same problem
        # is drakecap's with passive_forces and activation_dynamics off. Then drakecap's
        # default, activation dynamics on, still without and then with the passive forces.
        variants = {}
        for label, settings in (("static", "  passive_forces: false\n  activation_dynamics: false\n"),
                                ("dynamic", "  passive_forces: false\n"), ("passive", "  passive_forces: true\n")):
            config = work / f"{label}.yaml"
            config.write_text(f"muscles:\n{settings}")
            begin = time.perf_counter()
            report = run_muscles(out / "id", out / f"muscles_{label}", config_path=config, quiet=True).report
            variants[label] = (report, read_storage(out / f"muscles_{label}" / FORCES_FILE),
                               time.perf_counter() - begin)
        report, ours, our_wall = variants["static"]
        peers = {}
        for de_groote in (True, False):
            model, state = _opensim_model(args.data / "models/LaiUhlrich2022.osim", skeleton)
            peers[de_groote] = _opensim_so(model, state, report["actuated_coordinates"], out / "filtered.mot",
                                           loads, out, t0, t1, de_groote)
        theirs, their_wall = peers[True]
        paths = _paths(out)
        print(f"\n== {trial}: {t0:.2f}-{t1:.2f} s, {report['knots']} knots; drakecap muscles {our_wall:.1f} s "
              f"static, {variants['dynamic'][2]:.1f} s with activation dynamics "
              f"({variants['dynamic'][0]['solver']['qps']} QPs); OpenSim StaticOptimization {their_wall:.1f} s")
        actuated = report["actuated_coordinates"]
        print("net moments OpenSim met against drakecap id's: largest difference %.2f Nm (%s)"
              % _moment_check(*paths, theirs, actuated))
        peak_moments = np.array([report["reserves"][c]["peak_moment_Nm"] for c in actuated])
        share = (np.array([np.abs(theirs.column(f"{c}_reserve")).max() for c in actuated])
                 / np.maximum(peak_moments, 1e-9))
        print("reserves, % of the moments (largest share of a coordinate's peak): OpenSim "
              f"{100 * _total_share(theirs, actuated, Kinetics.load(out / 'id' / MOMENTS_FILE, skeleton)):.1f} ({share.max():.2f}), "
              + ", ".join(f"drakecap {label} {100 * v[0]['reserves_share']:.1f} "
                          f"({max(r['share_of_peak_moment'] for r in v[0]['reserves'].values()):.2f})"
                          for label, v in variants.items()))
        print(f"{'group':22s} {'r':>6s} {'static':>7s} {'OpenSim':>8s} {'diff':>7s} | {'r':>6s} {'dynamic':>8s} | "
              f"{'passive':>8s} | {'Millard':>8s}  (peaks in BW; r: correlation over time with OpenSim)")
        weight = skeleton.mass * 9.80665
        millard = peers[False][0]
        for group, members in MUSCLE_GROUPS.items():
            for side in ("r", "l"):
                names = [f"{m}_{side}" for m in members]
                b = np.interp(ours.time, theirs.time, sum(theirs.column(n) for n in names))
                peaks = {label: sum(v[1].column(n) for n in names) for label, v in variants.items()}
                a = peaks["static"]
                r = _correlation(a, b)
                difference = (a.max() - b.max()) / max(b.max(), 1e-9)
                all_r.append(r)
                all_peak.append(abs(difference))
                peak_m = sum(millard.column(n) for n in names).max()
                print(f"{group + '_' + side:22s} {r:6.3f} {a.max() / weight:7.2f} {b.max() / weight:8.2f} "
                      f"{100 * difference:6.1f}% | {_correlation(peaks['dynamic'], b):6.3f} "
                      f"{peaks['dynamic'].max() / weight:8.2f} | {peaks['passive'].max() / weight:8.2f} | "
                      f"{peak_m / weight:8.2f}")
        as_opensim += _as_opensim_computes_it(args.data, *paths, peers[True][0], weight)
    for label, rows in (("drakecap static", list(zip(all_peak, all_r))), ("as OpenSim computes it", as_opensim)):
        peak, r = np.array(rows).T
        print(f"\n{label}: correlation median {np.nanmedian(r):.3f}, min {np.nanmin(r):.3f}; peak difference "
              f"median {100 * np.median(peak):.1f} %, max {100 * peak.max():.1f} %; correlation >= 0.9 and peak "
              f"within 15 %: {int(((r >= 0.9) & (peak <= 0.15)).sum())} of {len(rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
