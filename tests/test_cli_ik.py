"""`drakecap ik` end to end, and what it says about bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.io.opensim_files import write_trc
from drakecap.io.kinematics_file import read_kinematics
from drakecap.kinematics import KinematicsResult
from drakecap.models.plant import build_plant
from drakecap.solvers.scaling import scale_skeleton
from helpers import SUBJECT4, needs_shared, synthetic_markers, synthetic_motion


@pytest.fixture(scope="module")
def subject_trial(generic, tmp_path_factory):
    """A subject 10 % taller than the generic model, walking through 30 frames."""
    folder = tmp_path_factory.mktemp("trial")
    subject = scale_skeleton(generic, {b.name: [1.1] * 3 for b in generic.bodies}, mass=70.0)
    sp = build_plant(subject)
    motion = synthetic_motion(subject, 30, seed=1)
    write_trc(folder / "walk.trc", synthetic_markers(sp, motion, noise=0.001), units="mm")
    return folder / "walk.trc", motion


def test_ik_command_writes_model_kinematics_and_report(subject_trial, tmp_path, capsys):
    trc, motion = subject_trial
    out = tmp_path / "out"
    assert main(["ik", str(trc), "--mass", "70", "--height", "1.87", "-o", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["ik_report.json", "kinematics.mot", "model"]
    report = json.loads((out / "ik_report.json").read_text())
    assert report["marker_rms_m"]["mean"] < 0.003
    assert set(report["markers"]["r_knee"]) == {"weight", "rms_m", "max_m"}
    assert len(report["per_frame_rms_m"]) == 30
    result = KinematicsResult.load(out)
    assert result.skeleton.mass == pytest.approx(70.0)
    knee = result.solution.coordinate_names.index("knee_angle_r")
    assert np.abs(result.solution.coordinates[:, knee] - motion[:, knee]).max() < np.deg2rad(1.5)
    text = (out / "kinematics.mot").read_text()
    assert "inDegrees=yes" in text and "\tknee_angle_r\t" in text
    assert "marker RMS" in capsys.readouterr().out


def _fails(args, capsys, message):
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("drakecap: error:") and message in err
    return err


def test_bad_inputs_give_one_line_and_write_nothing(subject_trial, tmp_path, capsys):
    trc, _ = subject_trial
    out = tmp_path / "out"
    _fails(["ik", str(tmp_path / "missing.trc"), "--mass", "70", "--height", "1.8", "-o", str(out)],
           capsys, "no such file")
    _fails(["ik", str(trc), "--mass", "700", "--height", "1.8", "-o", str(out)], capsys, "mass")
    _fails(["ik", str(trc), "--mass", "70", "--height", "4", "-o", str(out)], capsys, "height")
    _fails(["ik", str(trc), "--mass", "70", "-o", str(out)], capsys, "height")
    bad = tmp_path / "bad.trc"
    bad.write_text(trc.read_text().replace("\tmm\t", "\tparsecs\t"))
    _fails(["ik", str(bad), "--mass", "70", "--height", "1.8", "-o", str(out)], capsys, "units")
    lines = trc.read_text().splitlines()
    bad.write_text("\n".join(lines[:3] + ["Frame#\tTime\tfoo\t\t\tbar\t\t\t"] + lines[4:]))
    _fails(["ik", str(bad), "--mass", "70", "--height", "1.8", "-o", str(out)], capsys, "markers")
    assert not out.exists()


def test_failure_leaves_earlier_results_untouched(subject_trial, tmp_path, capsys):
    trc, _ = subject_trial
    out = tmp_path / "out"
    assert main(["ik", str(trc), "--mass", "70", "--height", "1.87", "-o", str(out), "--quiet"]) == 0
    before = (out / "kinematics.mot").read_text()
    names = sorted(p.name for p in out.iterdir())
    other = tmp_path / "renamed.trc"
    other.write_text(trc.read_text().replace("r_knee", "x_knee").replace("L_knee", "y_knee")
                     .replace("C7", "zz").replace("r.ASIS", "a1").replace("L.ASIS", "a2"))
    text = other.read_text().splitlines()
    # Rename every marker: nothing in common with the model any more.
    header = text[3].split("\t")
    text[3] = "\t".join(h if i < 2 or not h else f"m{i}" for i, h in enumerate(header))
    other.write_text("\n".join(text) + "\n")
    _fails(["ik", str(other), "--mass", "70", "--height", "1.87", "-o", str(out)], capsys,
           "weighted markers")
    assert sorted(p.name for p in out.iterdir()) == names
    assert (out / "kinematics.mot").read_text() == before


def test_console_script_is_installed(tmp_path):
    done = subprocess.run([sys.executable, "-m", "drakecap.app.cli", "--version"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0 and done.stdout.startswith("drakecap ")


def test_lab_validation_walking_with_static_scaling(tmp_path):
    """Real mocap: the OpenCap lab-validation subject scaled on its static trial."""
    trial = needs_shared("mocap/labvalidation_subject4/MarkerData/walking1.trc")
    out = tmp_path / "walk"
    code = main(["ik", str(trial), "--static", str(SUBJECT4 / "MarkerData/static1.trc"),
                 "--mass", "60", "-o", str(out), "--quiet"])
    assert code == 0
    report = json.loads((out / "ik_report.json").read_text())
    assert report["marker_rms_m"]["mean"] < 0.015 and report["marker_rms_m"]["max"] < 0.02
    assert report["scaling"]["factors"]["femur_r"][1] == pytest.approx(0.958, abs=0.01)
    result = KinematicsResult.load(out)
    time, coordinates = read_kinematics(SUBJECT4 / "IK/walking1_ik.mot", result.skeleton)
    knee = result.solution.coordinate_names.index("knee_angle_r")
    # Against AddBiomechanics' own model and IK: same motion, offset by a few degrees
    # (OpenSim's IK on these markers differs from it by about 5 deg too).
    assert np.mean(np.abs(result.solution.coordinates[:, knee] - coordinates[:, knee])) < np.deg2rad(8)


def test_kinematics_file_loads_in_opensim(subject_trial, tmp_path):
    osim = pytest.importorskip("opensim")
    trc, _ = subject_trial
    out = tmp_path / "out"
    assert main(["ik", str(trc), "--mass", "70", "--height", "1.87", "-o", str(out), "--quiet"]) == 0
    table = osim.TimeSeriesTable(str(out / "kinematics.mot"))
    assert table.getNumRows() == 30 and "knee_angle_r" in list(table.getColumnLabels())
    assert table.getTableMetaDataAsString("inDegrees") == "yes"


def test_c3d_trials_are_read_and_their_marker_names_checked(tmp_path, capsys):
    c3d = needs_shared("mocap/c3d/walking2.c3d")
    # This lab's marker set (RTH1, LPSI ...) is not OpenCap's: IK must say so, not guess.
    assert main(["ik", str(c3d), "--mass", "70", "--height", "1.75", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "weighted markers with the model" in err and not (tmp_path / "out").exists()


def test_markers_never_placed_and_empty_frames_are_said(subject_trial, tmp_path, caplog):
    """Rows cut to their first columns, and a third of the frames without any marker: IK
    runs on what is there, warns with the counts and lists them in ik_report.json."""
    from drakecap.io.opensim_files import MarkerData, read_trc

    trc, _ = subject_trial
    trial = read_trc(trc)
    p_GM = trial.p_GM.copy()
    half = len(trial.names) // 2
    p_GM[:, half:] = np.nan
    p_GM[::3] = np.nan
    write_trc(tmp_path / "cut.trc", MarkerData(trial.time, trial.names, p_GM, trial.rate))
    out = tmp_path / "out"
    with caplog.at_level("WARNING", logger="drakecap"):
        assert main(["ik", str(tmp_path / "cut.trc"), "--mass", "70", "--height", "1.87", "-o", str(out),
                     "--quiet"]) == 0
    gaps = json.loads((out / "ik_report.json").read_text())["gaps"]
    assert gaps["frames_without_markers"] == len(range(0, len(trial.time), 3))
    assert set(gaps["markers_never_seen"]) <= set(trial.names[half:])
    assert len(gaps["markers_never_seen"]) > 0
    said = caplog.text
    assert f"{len(gaps['markers_never_seen'])} of the trial's {len(trial.names)} markers" in said
    assert f"{gaps['frames_without_markers']} of {len(trial.time)} frames have no marker" in said
