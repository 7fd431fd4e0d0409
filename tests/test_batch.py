"""`drakecap batch`: a manifest checked whole, videos that fail or are killed recorded and
resumed, a re-run that does nothing new; locally and on a local Ray."""

import csv
import json
import os
import re
import signal
import threading
import time

import pytest

from drakecap.app.cli import main
from drakecap.errors import DrakecapError
from drakecap.io.layout import ProcessFolder
from helpers import needs_blazepose


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Three 1.5 s clips cut from the example video (the walking woman), at half size."""
    import cv2

    from drakecap.examples import example_video

    needs_blazepose()
    if not example_video().is_file():
        pytest.skip(f"the example video is not in {example_video().parent}: run `drakecap setup`")
    folder = tmp_path_factory.mktemp("clips")
    capture = cv2.VideoCapture(str(example_video()))
    frames = []
    while len(frames) < 165:
        ok, frame = capture.read()
        assert ok
        frames.append(cv2.resize(frame, (frame.shape[1] // 2, frame.shape[0] // 2)))
    for name, first in (("a", 0), ("b", 60), ("c", 120)):
        height, width = frames[0].shape[:2]
        writer = cv2.VideoWriter(str(folder / f"{name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0,
                                 (width, height))
        for frame in frames[first:first + 45]:
            writer.write(frame)
        writer.release()
    (folder / "broken.mp4").write_bytes(b"not a video")
    return folder


def _manifest(folder, rows, name="study.csv"):
    path = folder / name
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["id", "video", "height", "mass", "activity"])
        writer.writerows(rows)
    return path


def _summary(out):
    with open(out / "batch_summary.csv", newline="") as f:
        return {row["id"]: row for row in csv.DictReader(f)}


def _stamps(out):
    return {p.relative_to(out): p.stat().st_mtime_ns for p in out.rglob("stage.json")}


def test_a_manifest_with_problems_lists_them_all_and_runs_nothing(tmp_path, capsys):
    (tmp_path / "v.mp4").write_bytes(b"x")
    manifest = _manifest(tmp_path, [["a", "v.mp4", "1.7", "60", "walking"],
                                    ["a", "v.mp4", "1.7", "60", ""],
                                    ["b", "missing.mp4", "1.7", "60", ""],
                                    ["c", "v.mp4", "4.0", "60", ""],
                                    ["d", "v.mp4", "1.7", "sixty", ""],
                                    ["e/f", "v.mp4", "1.7", "60", "jumping"]])
    assert main(["batch", str(manifest), "-o", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    for expected in ("6 problems, nothing was run", "line 3: id 'a' is also line 2's",
                     "line 4: video missing.mp4: no such file", "line 5: height 4 m is outside",
                     "line 6: mass 'sixty' is not a number", "line 7: id 'e/f' cannot name a folder",
                     "line 7: unknown activity 'jumping'"):
        assert expected in error, error
    assert not (tmp_path / "out").exists()
    # The layout itself, and the options: one line each.
    (tmp_path / "cols.csv").write_text("id,video,weight\na,v.mp4,60\n")
    (tmp_path / "list.yaml").write_text("videos: {a: 1}\n")
    for args, expected in (([str(tmp_path / "cols.csv")], "unknown column weight"),
                           ([str(tmp_path / "list.yaml")], "a YAML manifest is a list"),
                           ([str(tmp_path / "none.csv")], "no such manifest"),
                           ([str(manifest), "--workers", "0"], None),
                           ([str(manifest), "-o", str(tmp_path / "no" / "such" / "out")], "no such folder")):
        out = [] if "-o" in args else ["-o", str(tmp_path / "out")]
        assert main(["batch", *args, *out]) == 2
        error = capsys.readouterr().err
        assert expected is None or expected in error, error
    assert not (tmp_path / "out").exists() and not (tmp_path / "no").exists()


def test_a_yaml_manifest_reads_as_the_csv_does(tmp_path):
    from drakecap.batch import read_manifest

    (tmp_path / "v.mp4").write_bytes(b"x")
    (tmp_path / "study.yaml").write_text("videos:\n  - {id: s1, video: v.mp4, height: 1.7, mass: 60,\n"
                                         "     person: [400, 300], window: [1.5, 3]}\n")
    (tmp_path / "study.csv").write_text('id,video,height,mass,person,window\ns1,v.mp4,1.7,60,"400,300",1.5-3\n')
    tasks = read_manifest(tmp_path / "study.yaml")
    assert tasks == read_manifest(tmp_path / "study.csv")
    assert tasks[0].options.person == ((400.0, 300.0),) and tasks[0].options.window == (1.5, 3.0)
    assert tasks[0].video == str((tmp_path / "v.mp4").resolve())


def test_a_row_of_several_cameras_is_their_process(tmp_path):
    """Several videos of one take in a row (';' in a CSV, a list in YAML), with their calibration,
    offsets, people and sync, reach the child's command line whole."""
    from dataclasses import replace

    from drakecap.app.cli import _parser, process_options
    from drakecap.batch import BatchOptions, read_manifest

    for name in ("a.mp4", "b.mp4", "calib.toml"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "study.csv").write_text(
        "id,video,height,mass,calibration,offsets,person,refine_extrinsics\n"
        'take,a.mp4;b.mp4,1.7,60,calib.toml,0 12,"400,300;500,310",yes\n')
    (tmp_path / "study.yaml").write_text(
        "- {id: take, video: [a.mp4, b.mp4], height: 1.7, mass: 60, calibration: calib.toml,\n"
        "   offsets: [0, 12], person: [[400, 300], [500, 310]], refine_extrinsics: yes}\n")
    task, = read_manifest(tmp_path / "study.csv")
    assert read_manifest(tmp_path / "study.yaml") == [task]
    assert task.videos == tuple(str((tmp_path / n).resolve()) for n in ("a.mp4", "b.mp4"))
    assert task.options.offsets == ("0", "12") and task.options.refine_extrinsics
    assert task.options.person == ((400.0, 300.0), (500.0, 310.0))
    command = task.command(tmp_path / "out", BatchOptions())
    args = _parser().parse_args(command[command.index("process"):])
    assert args.video == list(task.videos) and process_options(args) == replace(task.options, last=None)
    (tmp_path / "bad.csv").write_text("id,video,height,mass,offsets,sync\ntake,a.mp4;b.mp4,1.7,60,0,maybe\n")
    with pytest.raises(DrakecapError) as error:
        read_manifest(tmp_path / "bad.csv")
    for problem in ("2 videos need a calibration", "offsets '0': give one per video", "sync 'maybe'"):
        assert problem in str(error.value)


def test_a_row_is_the_options_its_process_is_given(tmp_path):
    """A manifest row's options (ignore_extrinsics too) reach the child's command line whole: the
    command, parsed as `process` parses it, gives them back with the batch's stage selection."""
    from dataclasses import replace

    from drakecap.app.cli import _parser, process_options
    from drakecap.batch import BatchOptions, read_manifest

    (tmp_path / "a.mp4").write_bytes(b"")
    (tmp_path / "calib.toml").write_text("")
    (tmp_path / "study.csv").write_text(
        "id,video,height,mass,activity,intrinsics,person,window,ignore_extrinsics\n"
        'a,a.mp4,1.655,61.3,sts,calib.toml,"812.5,400",1.25-3.5,yes\n')
    task, = read_manifest(tmp_path / "study.csv")
    assert not task.options.extrinsics and task.options.person == ((812.5, 400.0),)
    batch = BatchOptions(last="ik", muscles=False)
    command = task.command(tmp_path / "out", batch)
    args = _parser().parse_args(command[command.index("process"):])
    assert process_options(args) == replace(task.options, last="ik", muscles=False)
    (tmp_path / "study.csv").write_text("id,video,height,mass,ignore_extrinsics\na,a.mp4,1.7,60,maybe\n")
    with pytest.raises(DrakecapError, match="ignore_extrinsics 'maybe': give yes or no"):
        read_manifest(tmp_path / "study.csv")


def test_the_batch_runs_records_a_failure_and_a_rerun_does_nothing_new(clips, tmp_path, capsys):
    manifest = _manifest(clips, [["a", "a.mp4", "1.65", "60", "walking"], ["b", "b.mp4", "1.65", "60", ""],
                                 ["bad", "broken.mp4", "1.7", "70", ""], ["c", "c.mp4", "1.7", "65", "other"]])
    out = tmp_path / "study"
    args = ["batch", str(manifest), "-o", str(out), "--to", "ik", "--workers", "2", "--log-json"]
    assert main(args) == 1                                     # one video failed, the batch finished
    captured = capsys.readouterr()
    assert "bad: failed: " in captured.err and "not a video" in captured.err
    rows = _summary(out)
    assert [rows[k]["status"] for k in ("a", "b", "c", "bad")] == ["done", "done", "done", "failed"]
    assert all(rows[k]["stage"] == "ik" for k in "abc") and "not a video" in rows["bad"]["error"]
    assert rows["a"]["activity"] == "walking" and float(rows["a"]["knee_angle_r_range_deg"]) > 5
    # Numbers to 4 significant digits; the kinetics' columns, empty in a study stopped at IK, are
    # in the CSV (its columns stay fixed) but not in the report's table.
    numbers = [value for value in rows["a"].values() if re.fullmatch(r"-?[0-9.]+(e[-+]?[0-9]+)?", value)]
    assert numbers and all(float(value) == float(f"{float(value):.4g}") for value in numbers)
    assert "kam_first_peak_r_pct_bw_ht" in rows["a"] and rows["a"]["kam_first_peak_r_pct_bw_ht"] == ""
    report = (out / "batch_report.html").read_text()
    assert "href='a/report.html'" in report and "<img" in report and "kam first peak" not in report
    # Again: nothing runs, nothing is rewritten; the failure is reported from its record.
    stamps = _stamps(out)
    assert main(args) == 1
    events = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert not any(e["event"] == "start" for e in events)
    assert {e["id"]: e["event"] for e in events if "id" in e} == {
        "a": "up to date", "b": "up to date", "c": "up to date", "bad": "failed before"}
    assert _stamps(out) == stamps


def _kill_after_keypoints(folder, killed, parent=False):
    """Waits for the video's keypoints stage to finish, then SIGKILLs its process (`parent`: the
    process that started it, a Ray worker); `killed` gets the keypoints stamp's time then."""
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        running = folder / "running.json"
        if (folder / "keypoints" / "stage.json").is_file() and running.is_file():
            try:
                pid = json.loads(running.read_text())["pid"]
                if parent:
                    pid = int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
                os.kill(pid, signal.SIGKILL)
            except (ValueError, KeyError, OSError):         # written, or gone, meanwhile
                continue
            killed.append((folder / "keypoints" / "stage.json").stat().st_mtime_ns)
            return
        time.sleep(0.02)


def _no_partial_stage(folder):
    for stage in ("keypoints", "refine", "ik", "dynamics"):
        assert not (folder / stage).exists() or (folder / stage / "stage.json").is_file(), stage
    assert not list(folder.rglob(".staging-*")) and not list(folder.rglob("*.part"))


def test_a_killed_worker_leaves_no_partial_stage_and_the_rerun_completes_it(clips, tmp_path, capsys):
    manifest = _manifest(clips, [["a", "a.mp4", "1.65", "60", "walking"], ["c", "c.mp4", "1.7", "65", "other"]])
    out = tmp_path / "study"
    killed = []
    killer = threading.Thread(target=_kill_after_keypoints, args=(out / "a", killed))
    killer.start()
    assert main(["batch", str(manifest), "-o", str(out), "--to", "ik", "--quiet"]) == 1
    killer.join()
    assert killed and "a: lost: process killed by signal 9" in capsys.readouterr().err
    rows = _summary(out)
    assert rows["a"]["status"] == "lost" and rows["a"]["stage"] == "keypoints" and rows["c"]["status"] == "done"
    _no_partial_stage(out / "a")
    keypoints = (out / "a" / "keypoints" / "stage.json").stat().st_mtime_ns
    assert keypoints == killed[0]
    assert main(["batch", str(manifest), "-o", str(out), "--to", "ik", "--quiet"]) == 0
    rows = _summary(out)
    assert rows["a"]["status"] == "done" and rows["c"]["status"] == "up to date"
    # It resumed: the keypoints it had finished were not computed again.
    assert (out / "a" / "keypoints" / "stage.json").stat().st_mtime_ns == keypoints
    assert (out / "a" / "ik" / "stage.json").is_file()


@pytest.fixture
def local_ray(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install \"drakecap[cluster]\")")
    # Ray's workers start where the driver stands; in the repository's root its drakecap/
    # folder would hide the installed package.
    monkeypatch.chdir(tmp_path)
    # Ray runs its workers at nice 15: beside a busy process at the usual 0 they get about 3 %
    # of a core (seen: the test 30x slower). The videos are the work here.
    monkeypatch.setenv("RAY_worker_niceness", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_on_ray_a_lost_worker_is_retried_and_a_rerun_does_nothing_new(clips, tmp_path, local_ray, capsys):
    """The Ray worker running a video is killed mid-task (as a lost node would take it): its
    video's process dies with it, Ray runs the task again, and it resumes from the stamps."""
    if not os.path.exists("/proc/self/stat"):
        pytest.skip("needs /proc to find the Ray worker of a video's process")
    manifest = _manifest(clips, [["a", "a.mp4", "1.65", "60", "walking"], ["b", "b.mp4", "1.65", "60", ""],
                                 ["bad", "broken.mp4", "1.7", "70", ""]])
    out = tmp_path / "study"
    killed = []
    killer = threading.Thread(target=_kill_after_keypoints, args=(out / "a", killed, True))
    killer.start()
    args = ["batch", str(manifest), "-o", str(out), "--to", "ik", "--ray", "--retry", "1", "--quiet"]
    assert main(args) == 1
    killer.join()
    assert killed
    rows = _summary(out)
    # Ray ran the task again (the batch's own count starts again in the new task), and it
    # resumed: the keypoints it had finished were not computed again.
    assert rows["a"]["status"] == "done" and (out / "a" / "ik" / "stage.json").is_file()
    assert (out / "a" / "keypoints" / "stage.json").stat().st_mtime_ns == killed[0]
    assert rows["b"]["status"] == "done" and rows["bad"]["status"] == "failed"
    _no_partial_stage(out / "a")
    stamps = _stamps(out)
    capsys.readouterr()
    assert main(args) == 1
    assert {k: r["status"] for k, r in _summary(out).items()} == {
        "a": "up to date", "b": "up to date", "bad": "failed before"}
    assert _stamps(out) == stamps


def test_without_ray_or_a_cluster_ray_is_one_line(tmp_path, capsys):
    from drakecap import cluster

    try:
        import ray
    except ImportError:
        with pytest.raises(DrakecapError, match=r"drakecap\[cluster\]"):
            cluster.connect(None)
        return
    assert not ray.is_initialized()
    with pytest.raises(DrakecapError, match="no Ray cluster answers at 127.0.0.1:9"):
        cluster.connect("127.0.0.1:9")             # the discard port: nothing listens
    # From the command line: one line, exit 2, checked after the manifest, before any output.
    (tmp_path / "v.mp4").write_bytes(b"x")
    manifest = _manifest(tmp_path, [["a", "v.mp4", "1.7", "60", ""]])
    assert main(["batch", str(manifest), "-o", str(tmp_path / "out"), "--ray", "127.0.0.1:9"]) == 2
    error = capsys.readouterr().err.strip()
    assert "no Ray cluster answers at 127.0.0.1:9" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    try:
        cluster.connect("auto")
    except DrakecapError as error:
        assert "no Ray cluster at auto" in str(error)
    else:
        ray.shutdown()
        pytest.skip("a Ray cluster runs on this machine: `auto` found it")


def test_ctrl_c_stops_the_running_videos_and_the_summary_says_so(clips, tmp_path):
    import subprocess
    import sys

    manifest = _manifest(clips, [["a", "a.mp4", "1.65", "60", "walking"], ["b", "b.mp4", "1.65", "60", ""]])
    out = tmp_path / "study"
    batch = subprocess.Popen([sys.executable, "-m", "drakecap.app.cli", "batch", str(manifest), "-o", str(out),
                              "--to", "ik", "--workers", "1", "--log-json"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    pid = None
    for line in batch.stdout:
        event = json.loads(line)
        pid = event.get("pid", pid)
        if event.get("message", "").startswith("keypoints: done"):
            break
    batch.send_signal(signal.SIGINT)
    _, error = batch.communicate(timeout=120)
    assert batch.returncode == 130 and "interrupted" in error, error[-2000:]
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)                                    # the video's process is gone
    rows = _summary(out)
    assert (rows["a"]["status"], rows["a"]["stage"]) == ("interrupted", "keypoints")
    assert rows["b"]["status"] == "not run"
    _no_partial_stage(out / "a")


def test_a_cohort_row_reads_the_outcomes_of_this_run_only(tmp_path):
    import numpy as np

    from drakecap.constants import GRAVITY
    from drakecap.io.opensim_files import TimeSeries, write_storage
    from drakecap.io.outputs import write_json
    from drakecap.quality import cohort_row

    for stage in ("ik", "dynamics"):
        (tmp_path / stage).mkdir()
    t = np.linspace(0, 1, 11)
    weight = 60.0 * GRAVITY
    grf = np.zeros((11, 6))
    grf[:, 1], grf[5, 4] = 0.5 * weight, 1.2 * weight          # right 0.5 BW throughout, left peaks at 1.2
    write_storage(tmp_path / "dynamics" / "grf.mot", TimeSeries(
        t, [f"ground_force_{s}_v{a}" for s in "rl" for a in "xyz"], grf, name="GRF"))
    moments = np.zeros((11, 2))
    moments[3] = (-90.0, 30.0)                                    # extension is the negative flexion moment
    write_storage(tmp_path / "dynamics" / "joint_moments.sto", TimeSeries(
        t, ["knee_angle_r_moment", "knee_angle_l_moment"], moments, name="moments"))
    write_storage(tmp_path / "ik" / "kinematics.mot", TimeSeries(
        t, ["knee_angle_r", "knee_angle_l"], np.column_stack([60 * t, 10 + 0 * t]), name="IK"))
    summary = {"inputs": {"mass_kg": 60.0}, "activity": {"name": "walking"}, "flags": [{"flag": "f1"}],
               "stages": {"dynamics": {"signature": "s"}},
               "outcomes": {"knee_adduction_moment_pct_bw_ht": {"r": {"first_peak": 2.5, "second_peak": 2.0}}},
               "muscles": {"peak_forces_bw": {"soleus_r": 2.4, "vasti_l": 1.1}, "reserves_share": 0.02}}
    write_json(tmp_path / "summary.json", summary)
    row = cohort_row(ProcessFolder(tmp_path))
    assert row["soleus_peak_r_bw"] == 2.4 and row["vasti_peak_l_bw"] == 1.1 and row["muscle_reserves_share"] == 0.02
    assert row["soleus_peak_l_bw"] is None and "iliopsoas_peak_r_bw" in row
    assert row["activity"] == "walking" and row["flags"] == "f1"
    assert row["kam_first_peak_r_pct_bw_ht"] == 2.5 and row["kam_first_peak_l_pct_bw_ht"] is None
    assert row["vertical_grf_peak_r_bw"] == pytest.approx(0.5) and row["vertical_grf_peak_l_bw"] == pytest.approx(1.2)
    assert row["knee_extension_moment_peak_r_nm_per_kg"] == pytest.approx(1.5)
    assert row["knee_extension_moment_peak_l_nm_per_kg"] == pytest.approx(0.0)
    assert row["knee_angle_r_range_deg"] == pytest.approx(60.0) and row["knee_angle_l_range_deg"] == pytest.approx(0.0)
    assert row["hip_flexion_r_range_deg"] is None
    assert "jump_height_flight_m" not in row
    # A jump's outcomes, per leg where they are.
    summary["outcomes"] = {"jump_height_flight_m": 0.3, "landing_peak_vertical_grf_bw": {"r": 1.6, "l": 1.8},
                           "knee_abduction_moment_peak_Nm": {"r": 20.0, "l": None}}
    write_json(tmp_path / "summary.json", summary)
    row = cohort_row(ProcessFolder(tmp_path))
    assert row["jump_height_flight_m"] == 0.3 and row["landing_peak_vertical_grf_l_bw"] == 1.8
    assert row["knee_abduction_moment_peak_r_Nm"] == 20.0 and row["knee_abduction_moment_peak_l_Nm"] is None
    # A run stopped before the dynamics: the files an earlier run left there are not its outcomes.
    summary["stages"]["dynamics"] = {"skipped": "after --to"}
    write_json(tmp_path / "summary.json", summary)
    assert cohort_row(ProcessFolder(tmp_path))["vertical_grf_peak_r_bw"] is None
