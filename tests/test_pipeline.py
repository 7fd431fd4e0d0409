"""`drakecap process`: the stages in order, skipping what is up to date, and its bad input."""

import base64
import json
import re
import struct

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.pipeline import _selected
from drakecap.errors import DrakecapError
from drakecap.io.layout import ProcessFolder
from helpers import needs_blazepose, needs_shared


def test_process_runs_the_stages_then_skips_them(tmp_path, capsys):
    video = needs_shared("video", "pose2sim_single_person", "videos", "cam01.mp4")
    calibration = needs_shared("video", "pose2sim_single_person", "calibration", "Calib.qca.txt")
    needs_blazepose()
    out = tmp_path / "out"
    args = ["process", str(video), "--intrinsics", str(calibration), "--height", "1.63", "--mass", "70",
            "--no-dynamics", "--activity", "other", "-o", str(out), "--log-json"]
    assert main(args) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["message"].split(":")[0] for line in lines] == ["keypoints", "activity", "refine", "ik",
                                                                 "report", "activity other; quality flags"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["stages"]) == {"keypoints", "refine", "ik"}
    assert summary["activity"] == {"name": "other", "evidence": "given with --activity"}
    assert (out / "ik" / "kinematics.mot").is_file() and (out / "keypoints" / "overlay.webm").is_file()
    # The height given is the scaled model's stature, which the %BW*ht outcomes divide by.
    assert json.loads((out / "ik" / "ik_report.json").read_text())["scaling"]["height_m"] == 1.63
    report = (out / "report.html").read_text()
    assert "Joint angles" in report and "overlay.webm" in report and "viz.html" in report
    assert (out / "viz.html").stat().st_size > 100_000
    assert all(isinstance(flag["flag"], str) for flag in summary["flags"])
    # Nothing changed: every stage is skipped. --from refine reruns refine and what follows.
    assert main(args) == 0
    assert all("up to date" in json.loads(line)["message"] for line in capsys.readouterr().out.splitlines()[:3]
               if "activity" not in line)
    assert main(args + ["--from", "refine"]) == 0
    messages = [json.loads(line)["message"] for line in capsys.readouterr().out.splitlines()]
    assert messages[0].startswith("activity") and messages[1].startswith("refine: done")
    assert messages[2].startswith("ik: done")
    # A window past the clip's end: one line before any stage runs, the folder as it was.
    before = (out / "summary.json").read_text()
    simulate = [a for a in args if a != "--no-dynamics"] + ["--from", "dynamics", "--window", "50", "60"]
    assert main(simulate) == 2
    error = capsys.readouterr().err.strip()
    assert "window 50-60 s ends after the video" in error and len(error.splitlines()) == 1
    assert (out / "summary.json").read_text() == before and not (out / "dynamics").exists()
    # Stopping after the keypoints or the refinement: a summary and a report of those stages
    # alone, no flag or plot of the later stages an earlier run left.
    for last, stopped in (("keypoints", "refine"), ("refine", "ik")):
        assert main(args + ["--to", last]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["stages"][stopped] == {"skipped": "after --to"}
        assert not any(flag["flag"] == "IK marker error large" for flag in summary["flags"])
        assert "Joint angles" not in (out / "report.html").read_text()
    capsys.readouterr()
    # Stopping before the dynamics is a success: no failure, no flag, no kinetics.
    assert main([a for a in args if a != "--no-dynamics"] + ["--to", "ik"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"]["dynamics"] == {"skipped": "after --to"}
    assert not any(flag["flag"] == "dynamics failed" for flag in summary["flags"])


def test_stage_selection():
    assert _selected(None, None, True) == ["keypoints", "refine", "ik", "dynamics", "muscles"]
    assert _selected(None, None, True, muscles=False) == ["keypoints", "refine", "ik", "dynamics"]
    assert _selected("refine", "ik", True) == ["refine", "ik"]
    assert _selected(None, None, False) == ["keypoints", "refine", "ik"]
    with pytest.raises(DrakecapError, match="unknown stage"):
        _selected("muscles", None, True, muscles=False)
    with pytest.raises(DrakecapError, match="comes after"):
        _selected("ik", "refine", True)
    with pytest.raises(DrakecapError, match="unknown stage"):
        _selected("dynamics", None, False)


@pytest.mark.parametrize("args,message", [
    (["missing.mp4", "--height", "1.7", "--mass", "60"], "no such file"),
    (["VIDEO", "--height", "1.7", "--mass", "60", "--to", "ik", "--from", "dynamics"], "comes after"),
    (["VIDEO", "--height", "1.7", "--mass", "60", "--window", "2", "1"], "end after it starts"),
    # Checked before the first stage reads the video (which is not one): the subject, the output.
    (["VIDEO", "--height", "0", "--mass", "60"], "height 0 m"),
    (["VIDEO", "--height", "7", "--mass", "60"], "height 7 m"),
    (["VIDEO", "--height", "1.7", "--mass", "-3"], "mass -3 kg"),
    (["VIDEO", "--height", "1.7", "--mass", "60", "-o", "VIDEO"], "is a file, not a folder"),
    (["VIDEO", "--height", "1.7", "--mass", "60"], "not a video"),
])
def test_process_bad_input_is_one_line(tmp_path, capsys, args, message):
    """One line, exit 2, and no output folder left behind."""
    (tmp_path / "clip.mp4").write_bytes(b"not a video")
    args = [a.replace("VIDEO", str(tmp_path / "clip.mp4")) for a in args]
    out = ["-o", str(tmp_path / "out")] if "-o" not in args else []
    assert main(["process", *args, *out, "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    assert (tmp_path / "clip.mp4").read_bytes() == b"not a video"


def test_an_interrupted_run_keeps_finished_stages_and_no_partial_files(tmp_path):
    """Ctrl-C (SIGINT) during the refinement: keypoints stay whole, nothing half-written."""
    import signal
    import subprocess
    import sys
    import time

    video = needs_shared("video", "pose2sim_single_person", "videos", "cam01.mp4")
    needs_blazepose()
    out = tmp_path / "out"
    command = [sys.executable, "-m", "drakecap.app.cli", "process", str(video), "--height", "1.63",
               "--mass", "70", "--no-dynamics", "--activity", "other", "-o", str(out), "--log-json"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=tmp_path)
    for line in process.stdout:                        # wait for the first stage to finish
        if json.loads(line)["message"].startswith("keypoints: done"):
            break
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    _, error = process.communicate(timeout=120)
    assert process.returncode == 130 and "interrupted" in error, (process.returncode, error[-3000:])
    assert (out / "keypoints" / "stage.json").is_file() and (out / "keypoints" / "keypoints.npz").is_file()
    leftovers = [p for p in out.rglob("*") if p.name.startswith(".staging") or p.suffix == ".part"]
    assert leftovers == [] and not (out / "ik").exists() and not (out / "summary.json").exists()


def test_a_write_cut_off_leaves_the_old_file_whole(tmp_path):
    """A stage's stamp (or any result file) cut off mid-write, as by a killed process, must not
    be left truncated for a re-run to read: it is written whole or not at all."""
    from drakecap.io.outputs import write_json, write_text

    stamp = tmp_path / "stage.json"
    write_json(stamp, {"signature": "a"})
    # Encoding fails only at the end, after the first megabyte has gone to the file.
    with pytest.raises(UnicodeEncodeError):
        write_text(stamp, "x" * (1 << 20) + "\ud800")
    assert json.loads(stamp.read_text()) == {"signature": "a"}
    assert [p.name for p in tmp_path.iterdir()] == ["stage.json"]


def test_quality_flags_name_what_should_not_be_trusted(tmp_path):
    """A folder whose results are poor in every way the summary checks; each flag says what
    it means."""
    import numpy as np

    from drakecap.io.keypoints_file import Keypoints
    from drakecap.io.opensim_files import TimeSeries, write_storage
    from drakecap.io.outputs import write_json
    from drakecap.activities import ACTIVITIES
    from drakecap.quality import MEANINGS, quality_flags

    every = {"refine", "ik", "dynamics"}
    for stage in ("refine", "ik", "dynamics"):
        (tmp_path / stage).mkdir()
    write_json(tmp_path / "refine" / "refine_report.json",
               {"final": {"reprojection_px": {"mean": 22.0}}, "usable_frames": 50, "frames": 100,
                "sides_swapped_frames": {"upper_body": 0, "legs": 12},
                "views": [{"camera": "a", "against_the_others": {"median_px": 4.0, "offset_px": [1, 0]}},
                          {"camera": "b", "against_the_others": {"median_px": 25.0, "offset_px": [-19, -3]}},
                          {"camera": "c", "against_the_others": None}]})
    (tmp_path / "refine" / "contacts.csv").write_text("h\n" + "0,0,0,0,0,0,0,0,0\n" * 3)
    write_json(tmp_path / "ik" / "ik_report.json", {"marker_rms_m": {"mean": 0.05}})
    kam = {"r": {"first_peak": 2.9, "second_peak": 5.4}, "l": {"first_peak": -0.4, "second_peak": 2.0}}
    write_json(tmp_path / "dynamics" / "dynamics_report.json",
               {"solver": {"converged": True, "iterations": 20}, "pelvis_residual_max": {"force_N": 5.0},
                "outcomes": {"knee_adduction_moment_pct_bw_ht": kam}})
    t = np.linspace(0, 1, 11)
    labels = [f"ground_force_{s}_v{a}" for s in "rl" for a in "xyz"]
    values = np.zeros((11, 6))
    values[:, [1, 4]] = 0.25 * 60 * 9.81                  # half the body weight in all
    values[3:6, [1, 4]] = 0.0                              # and 0.2 s off the floor
    write_storage(tmp_path / "dynamics" / "grf.mot", TimeSeries(t, labels, values, name="GRF"))
    # 90 Nm (1.5 Nm/kg) at the right knee while that foot is off the floor; 30 Nm in stance.
    moment_labels = [f"{j}_{s}_moment" for j in ("hip_flexion", "knee_angle") for s in "rl"]
    moments = np.zeros((11, 4))
    moments[:, 2] = 30.0
    moments[4, 2] = -90.0
    write_storage(tmp_path / "dynamics" / "joint_moments.sto", TimeSeries(t, moment_labels, moments, name="m"))
    flags = quality_flags(ProcessFolder(tmp_path), every, 60.0, ACTIVITIES["walking"])
    assert {f["flag"] for f in flags} == {
        "large reprojection error", "person unusable in many of the frames they are in view",
        "detector turned the person round: left and right put back", "a view disagrees with the others",
        "no foot contact found: feet unseen or always moving", "IK marker error large",
        "pelvis residual force large", "implausible ground reaction force", "simulated body in flight",
        "knee adduction moment outside the physiological range", "joint moment in swing implausible"}
    found = {f["flag"]: f for f in flags}
    assert all(f["meaning"] == MEANINGS[f["flag"]] for f in flags)
    assert found["simulated body in flight"]["longest_s"] == pytest.approx(0.2)
    assert [f["camera"] for f in flags if f["flag"] == "a view disagrees with the others"] == ["b"]
    assert found["knee adduction moment outside the physiological range"]["peaks_pct_bw_ht"] == {
        "r second": 5.4, "l first": -0.4}
    assert found["joint moment in swing implausible"]["peak_nm_per_kg"] == {"knee_angle_r": 1.5}
    # A jump flies and lands: neither its flight nor its mean load is a fault.
    jump = {f["flag"] for f in quality_flags(ProcessFolder(tmp_path), every, 60.0, ACTIVITIES["jump"])}
    assert jump == {f["flag"] for f in flags} - {"simulated body in flight", "implausible ground reaction force"}
    # Out of view for 45 of the 100 frames (walking through the picture), usable in 50 of 55:
    # not unusable, but not seen for 1.5 s.
    (tmp_path / "keypoints").mkdir()
    write_json(tmp_path / "keypoints" / "keypoints_report.json", {"person": {"frames_in_view": 55}})
    T = 100
    usable = np.ones(T, bool)
    usable[:45] = False
    Keypoints(np.arange(T) / 30, np.arange(T), np.zeros((T, 33, 5)), np.zeros((T, 33, 4)), np.zeros((T, 4)),
              np.ones(T), usable, np.where(usable, 0, 1)).save(tmp_path / "keypoints" / "keypoints.npz")
    found = {f["flag"]: f for f in quality_flags(ProcessFolder(tmp_path), every, 60.0, ACTIVITIES["walking"])}
    assert "person unusable in many of the frames they are in view" not in found
    assert found["person not seen in part of the clip"]["spans_s"] == [[0.0, 1.5]]
    # The stages not of this run (a run stopped by --to) are not judged.
    assert not quality_flags(ProcessFolder(tmp_path), {"keypoints"}, 60.0, ACTIVITIES["walking"])
    assert "IK marker error large" not in {f["flag"] for f in quality_flags(ProcessFolder(tmp_path), {"refine"}, 60.0, ACTIVITIES["walking"])}


def test_muscle_flags_bound_the_group_forces_by_activity(tmp_path):
    from drakecap.io.outputs import write_json
    from drakecap.activities import ACTIVITIES
    from drakecap.quality import muscle_flags

    (tmp_path / "muscles").mkdir()
    write_json(tmp_path / "muscles" / "muscles_report.json", {
        "peak_forces_bw": {"soleus_r": 3.6, "vasti_r": 2.0}, "reserve_flag": 0.05, "solver": {"converged": True},
        "flags": [{"flag": "reserves", "coordinate": "mtp_angle_r", "share": 0.89}]})
    walking = {f["flag"]: f for f in muscle_flags(ProcessFolder(tmp_path), ACTIVITIES["walking"])}
    assert walking["muscle force implausible"]["peak_bw"] == {"soleus_r": 3.6}
    assert walking["muscles need reserves"] == {**walking["muscles need reserves"], "limit": 0.05,
                                                "share_of_peak_moment": {"mtp_angle_r": 0.89}}
    assert "muscle force implausible" not in {f["flag"] for f in muscle_flags(ProcessFolder(tmp_path), ACTIVITIES["squats"])}


def test_the_report_plots_the_dynamics_outputs(tmp_path):
    """GRF and joint moment panels appear from the files `dynamics` writes (their column names)."""
    from drakecap.io.opensim_files import TimeSeries, write_storage
    from drakecap.report import write_report

    (tmp_path / "dynamics").mkdir()
    t = np.linspace(0, 1, 11)
    grf_labels = [f"ground_force_{s}_v{a}" for s in "rl" for a in "xyz"]
    write_storage(tmp_path / "dynamics" / "grf.mot", TimeSeries(t, grf_labels, np.ones((11, 6)), name="GRF"))
    moment_labels = [f"{j}_{s}_moment" for j in ("hip_flexion", "knee_angle", "ankle_angle") for s in "rl"]
    write_storage(tmp_path / "dynamics" / "joint_moments.sto",
                  TimeSeries(t, moment_labels, np.ones((11, 6)), name="moments"))
    summary = {"inputs": {"video": "v.mp4", "mass_kg": 60.0}, "activity": {"name": "walking", "evidence": "-"},
               "stages": {"dynamics": {"signature": "s"}}, "flags": [],
               "outcomes": {"knee_adduction_moment_pct_bw_ht": {"r": {"first_peak": 2.5, "whole_stance": True}}}}
    report = write_report(tmp_path, summary).read_text()
    assert "Vertical ground reaction force" in report
    assert "knee adduction moment (%BW*ht), right</th><td>first peak: 2.5; whole stance: yes" in report
    assert report.count("<img") == 2 and "Joint moments" in report
    # A jump's outcomes, each named with its unit, per leg where they are.
    summary["outcomes"] = {"landing_s": [1.42, 2.16], "reactive_strength_index_m_per_s": 0.28,
                           "landing_loading_rate_bw_per_s": {"r": 31.3, "l": 35.9},
                           "landing_force_asymmetry_pct": -13.1}
    jump = write_report(tmp_path, summary).read_text()
    for row in ("landing (s)</th><td>1.42-2.16", "reactive strength index (m/s)</th><td>0.28",
                "landing loading rate (BW/s), left</th><td>35.9", "landing force asymmetry (%)</th><td>-13.1"):
        assert row in jump, row
    # Each plot fits the page (1100 px, read at 1280) and is titled with its unit.
    widths = [struct.unpack(">I", base64.b64decode(data)[16:20])[0]
              for data in re.findall(r"data:image/png;base64,([^']+)", report)]
    assert widths and max(widths) <= 1100
    assert all(re.search(r"\(.+\)", title) for title in re.findall(r"<h2>([^<]*)</h2><img", report))
    # A run stopped before the dynamics (--to ik) does not show an earlier run's.
    summary["stages"]["dynamics"] = {"skipped": "after --to"}
    assert "<img" not in write_report(tmp_path, summary).read_text()


def test_frames_without_the_person_are_hatched_and_not_drawn():
    """Joint angles over a clip whose first second has nobody in it: no curve there, a hatched
    span named in the legend; the plot's sign convention applied."""
    from drakecap.io.opensim_files import TimeSeries
    from drakecap.report import MOMENTS, plot

    t = np.linspace(0, 3, 31)
    series = TimeSeries(t, ["knee_angle_r_moment", "knee_angle_l_moment"], np.column_stack([t, -t]), name="m")
    figure = plot(series, MOMENTS, "Nm", unseen=[[0.0, 1.0]])
    axis = figure.axes[0]
    assert axis.get_title().startswith("knee extension (+)")
    right = axis.get_lines()[0].get_ydata()
    assert np.isnan(right[t <= 1.0]).all() and np.allclose(right[t > 1.0], -t[t > 1.0])
    assert any(patch.get_hatch() == "//" for patch in axis.patches)
    assert "person not seen" in [text.get_text() for text in figure.legends[0].get_texts()]


def test_every_squat_is_a_window():
    """Three squats (the pelvis dips 0.4 m), the first begun before the clip: a window per dip,
    from the highest point before it to the highest after."""
    from drakecap.activities.base import repetitions

    times = np.arange(0, 9.0, 0.01)
    pelvis = 0.95 - 0.2 * (1 - np.cos(2 * np.pi * (times + 0.6) / 3.0))
    windows = repetitions(times, pelvis)
    assert len(windows) == 3
    assert windows[0][0] == 0.0                       # the clip starts on the way down
    tops = [2.4, 5.4, 8.4]                            # the pelvis's highest points
    for (start, end), top in zip(windows[1:], tops):
        assert start == pytest.approx(top, abs=0.02)
    for (start, end), top in zip(windows, tops):
        assert end == pytest.approx(top, abs=0.02)
    assert repetitions(times, np.full_like(times, 0.95)) == []
    # Sit-to-stand: the rises, from the lowest point (seated) up.
    rises = repetitions(times, pelvis, rise_only=True)
    assert [start for start, _ in rises] == pytest.approx([0.9, 3.9, 6.9], abs=0.02)
    assert [end for _, end in rises] == pytest.approx(tops, abs=0.02)
    # A clip that ends seated (seen: STS1's last 1.2 s) has no fourth rise.
    longer = np.arange(0, 10.5, 0.01)
    seated_end = 0.95 - 0.2 * (1 - np.cos(2 * np.pi * (longer + 0.6) / 3.0))
    assert len(repetitions(longer, seated_end, rise_only=True)) == 3
    assert len(repetitions(longer, seated_end)) == 3


def test_each_repetition_reports_its_outcome_or_what_became_of_it(tmp_path):
    from drakecap.quality import repetition_outcomes
    from drakecap.report import write_report

    dynamics = tmp_path / "dynamics"
    (dynamics / "repetition_2").mkdir(parents=True)
    rise = {"knee_extension_moment_mean_Nm": {"r": 40.0, "l": 38.0}}
    (dynamics / "dynamics_report.json").write_text(json.dumps(
        {"solver": {"converged": True, "iterations": 9}, "outcomes": rise}))
    (dynamics / "repetition_2" / "dynamics_report.json").write_text(json.dumps(
        {"solver": {"converged": False, "iterations": 80}, "outcomes": {}}))
    windows = [[0.5, 2.0], [3.0, 4.5], [6.0, 7.5]]
    rows = repetition_outcomes(ProcessFolder(tmp_path), windows)
    assert [row["window_s"] for row in rows] == windows
    assert rows[0]["outcomes"] == rise
    assert "did not converge in 80" in rows[1]["error"] and "no result" in rows[2]["error"]
    summary = {"inputs": {"video": "v.mp4", "mass_kg": 60.0}, "activity": {"name": "sts", "evidence": "-"},
               "stages": {}, "flags": [], "outcomes": rise, "repetitions": rows}
    report = write_report(tmp_path, summary).read_text()
    assert "Repetitions" in report and "3-4.5 s" in report and "did not converge" in report


def test_process_takes_the_example_video_through_the_muscles(tmp_path, capsys):
    """Every stage on the example video (the walking woman): a gait cycle simulated, its
    muscles solved, their outcomes in the summary and the report; a re-run does nothing."""
    from drakecap.examples import example_video

    needs_blazepose()
    if not example_video().is_file():
        pytest.skip(f"the example video is not in {example_video().parent}: run `drakecap setup`")
    out = tmp_path / "out"
    args = ["process", str(example_video()), "--height", "1.65", "--mass", "60", "-o", str(out), "--log-json"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "signature" in summary["stages"]["muscles"]
    report = json.loads((out / "muscles" / "muscles_report.json").read_text())
    assert report["solver"]["converged"] and report["muscles"] == 80
    assert report["window_s"] == pytest.approx(summary["dynamics_window_s"], abs=0.02)
    peaks = summary["muscles"]["peak_forces_bw"]
    assert set(peaks) == {f"{g}_{s}" for g in ("vasti", "rectus_femoris", "hamstrings", "gluteus_maximus",
                                              "soleus", "gastrocnemius", "tibialis_anterior", "iliopsoas")
                          for s in "rl"}
    # Walking: the plantarflexors carry more than a body weight at push-off; the reserves a small share.
    assert peaks["soleus_r"] + peaks["gastrocnemius_r"] > 1.0 and peaks["soleus_l"] + peaks["gastrocnemius_l"] > 1.0
    assert summary["muscles"]["reserves_share"] < 0.1
    page = (out / "report.html").read_text()
    assert "Muscle activations" in page and "Muscle group forces" in page
    capsys.readouterr()
    assert main(args) == 0
    messages = [json.loads(line)["message"] for line in capsys.readouterr().out.splitlines()]
    assert "muscles: up to date, skipped" in messages
    # Without the muscles nothing reruns, and the summary says nothing of them.
    assert main(args + ["--no-muscles"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "muscles" not in summary["stages"] and "muscles" not in summary
    assert summary["stages"]["dynamics"]["skipped"] == "inputs unchanged"


def test_a_stage_replaced_interrupted_or_failed(tmp_path):
    """An earlier run's stage folder and pages stay until the new folder is whole: Ctrl-C, or
    a stage that stops on bad input, leaves both as they were (consistent with each other);
    a failure that this run's summary will report takes its stale results and the pages."""
    from drakecap.pipeline import PAGES, replace_stage

    def earlier_run():
        (tmp_path / "dynamics").mkdir(exist_ok=True)
        (tmp_path / "dynamics" / "grf.mot").write_text("earlier")
        for page in PAGES:
            (tmp_path / page).write_text("earlier")

    def as_before():
        return (tmp_path / "dynamics" / "grf.mot").read_text() == "earlier" and all(
            (tmp_path / page).read_text() == "earlier" for page in PAGES)

    def retire_pages():
        for page in PAGES:
            (tmp_path / page).unlink(missing_ok=True)

    def interrupted(folder):
        (folder / "grf.mot").write_text("half")
        raise KeyboardInterrupt

    def failed(folder):
        raise DrakecapError("did not converge")

    def finished(folder):
        (folder / "grf.mot").write_text("new")

    earlier_run()
    with pytest.raises(KeyboardInterrupt):
        replace_stage(tmp_path, "dynamics", interrupted, retire_pages, reported=True)
    assert as_before()
    with pytest.raises(DrakecapError):
        replace_stage(tmp_path, "dynamics", failed, retire_pages)
    assert as_before()
    with pytest.raises(DrakecapError):
        replace_stage(tmp_path, "dynamics", failed, retire_pages, reported=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    earlier_run()
    replace_stage(tmp_path, "dynamics", finished, retire_pages)
    assert (tmp_path / "dynamics" / "grf.mot").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dynamics"]
