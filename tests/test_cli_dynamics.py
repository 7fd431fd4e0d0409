"""`drakecap dynamics` end to end on real mocap, and its bad-input messages."""

import json

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.io.opensim_files import read_storage
from helpers import SUBJECT4, needs_shared

G = 9.80665


@pytest.fixture(scope="module")
def squat_kinematics(tmp_path_factory):
    trial = needs_shared("mocap/labvalidation_subject4/MarkerData/squats1.trc")
    out = tmp_path_factory.mktemp("squat")
    assert main(["ik", str(trial), "--static", str(SUBJECT4 / "MarkerData/static1.trc"),
                 "--mass", "60", "-o", str(out), "--quiet"]) == 0
    return out


def test_squat_simulation_finds_the_force_plates_weight(squat_kinematics, tmp_path):
    """Half a second of squatting, no plates given: the simulated feet carry
    what the plates measured, and the pelvis needs no residual force."""
    out = tmp_path / "dyn"
    assert main(["dynamics", str(squat_kinematics / "kinematics.mot"), "--model",
                 str(squat_kinematics / "model"), "--activity", "squats", "--start", "1.0",
                 "--end", "1.5", "-o", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "dynamics_report.json", "grf.mot", "joint_moments.sto", "kinematics_sim.mot", "settings.yaml"]
    report = json.loads((out / "dynamics_report.json").read_text())
    assert report["solver"]["converged"]
    assert report["pelvis_residual_max"]["force_N"] < 0.1
    simulated = read_storage(out / "grf.mot")
    plates = read_storage(SUBJECT4 / "ID/squats1_grf.mot")
    total = simulated.column("ground_force_r_vy") + simulated.column("ground_force_l_vy")
    measured = sum(np.interp(simulated.time, plates.time, plates.column(f"ground_force_{i}_vy"))
                   for i in (1, 2))
    assert np.mean(np.abs(total - measured)) / (60 * G) < 0.10


def test_dynamics_bad_inputs(squat_kinematics, tmp_path, capsys):
    base = ["dynamics", str(squat_kinematics / "kinematics.mot"), "--model",
            str(squat_kinematics / "model"), "-o", str(tmp_path / "out"), "--quiet"]
    assert main(base + ["--start", "50", "--end", "60"]) == 2
    assert "window" in capsys.readouterr().err
    missing = tmp_path / "missing.yaml"
    assert main(base + ["--config", str(missing)]) == 2
    assert "nor a settings file" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_dynamics_rejects_kinematics_out_of_range_or_off_the_floor(squat_kinematics, tmp_path, capsys):
    text = (squat_kinematics / "kinematics.mot").read_text().splitlines()
    header = text.index("endheader") + 1
    labels = text[header].split("\t")
    knee, height = labels.index("knee_angle_r"), labels.index("pelvis_ty")

    def variant(name, column, value):
        rows = [row.split("\t") for row in text[header + 1:]]
        for row in rows:
            row[column] = f"{value(float(row[column])):.6f}"
        path = tmp_path / name
        path.write_text("\n".join(text[:header + 1] + ["\t".join(row) for row in rows]) + "\n")
        return path

    straightening = variant("straightening.mot", height, lambda v: v + 1.0)
    lines = straightening.read_text().splitlines()
    for k in range(header + 1, len(lines)):
        cells = lines[k].split("\t")
        cells[knee] = "40.0" if float(cells[0]) > 1.1 else "0.0"
        lines[k] = "\t".join(cells)
    straightening.write_text("\n".join(lines) + "\n")
    # A knee that steps from straight (its limit) to 40 deg: the low-pass rings
    # below 0 deg, which is the filter's doing and no reason to refuse.
    for path, message in ((variant("bent.mot", knee, lambda v: 170.0), "knee_angle_r is 170.0 deg"),
                          (variant("flying.mot", height, lambda v: v + 1.0), "no foot comes within"),
                          (straightening, "no foot comes within")):
        assert main(["dynamics", str(path), "--model", str(squat_kinematics / "model"),
                     "--activity", "squats", "--start", "1.0", "--end", "1.2", "-o",
                     str(tmp_path / "out"), "--quiet"]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_run_that_does_not_converge_leaves_only_its_report(squat_kinematics, tmp_path, capsys):
    """Stopped after one iteration: a one-line error, the report saying so,
    and none of the result files."""
    import dataclasses

    from drakecap.config import load_config, write_settings

    one = tmp_path / "one_iteration.yaml"
    write_settings(one, "dynamics", dataclasses.replace(load_config("squats").dynamics, max_iterations=1))
    out = tmp_path / "out"
    assert main(["dynamics", str(squat_kinematics / "kinematics.mot"), "--model", str(squat_kinematics / "model"),
                 "--activity", "squats", "--config", str(one), "--start", "1.0", "--end", "1.5",
                 "-o", str(out), "--quiet"]) == 2
    assert "did not converge in 1 iterations" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["dynamics_report.json"]
    report = json.loads((out / "dynamics_report.json").read_text())
    assert report["solver"]["converged"] is False and report["solver"]["iterations"] == 1


def test_the_result_loads_as_it_was_written(squat_kinematics, tmp_path):
    from drakecap.models.skeleton import Skeleton
    from drakecap.simulation import DynamicsResult, run_dynamics

    out = tmp_path / "out"
    result = run_dynamics(kinematics_path=squat_kinematics / "kinematics.mot", model=str(squat_kinematics / "model"),
                          activity="squats", start=1.0, end=1.5, out_dir=out, quiet=True)
    loaded = DynamicsResult.load(out, Skeleton.load(squat_kinematics / "model"))
    np.testing.assert_allclose(loaded.kinetics.forces, result.kinetics.forces, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(loaded.coordinates, result.coordinates, atol=1e-5)
    assert loaded.grf.labels == result.grf.labels and loaded.report["solver"] == result.report["solver"]


def test_a_window_from_the_clips_start_is_inside_whatever_the_first_times_rounding(squat_kinematics,
                                                                                    tmp_path):
    """A window from 0 s of kinematics whose first time reads back a hair later (the grid of a
    .mot's six-decimal times: 6.5e-9 s seen) starts at the first frame, as does one a tenth of
    a frame before it; half a frame before is outside."""
    from drakecap.io.kinematics_file import read_kinematics
    from drakecap.models.skeleton import Skeleton

    time_s, _ = read_kinematics(squat_kinematics / "kinematics.mot", Skeleton.load(squat_kinematics / "model"))
    step = float(np.median(np.diff(time_s)))
    args = ["dynamics", str(squat_kinematics / "kinematics.mot"), "--model", str(squat_kinematics / "model"),
            "--activity", "squats", "--quiet"]
    out = tmp_path / "dyn"
    assert main(args + ["--start", f"{time_s[0] - 0.1 * step:.9f}", "--end", f"{time_s[0] + 0.4:.9f}",
                        "-o", str(out)]) == 0
    assert read_storage(out / "grf.mot").time[0] == pytest.approx(time_s[0], abs=1e-6)
    assert main(args + ["--start", f"{time_s[0] - 0.5 * step:.9f}", "--end", f"{time_s[0] + 0.4:.9f}",
                        "-o", str(tmp_path / "outside")]) == 2
