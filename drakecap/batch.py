"""`drakecap batch`: a study's videos, each through `drakecap process` into OUT/<id>/.

The manifest (.csv or .yaml, one row per video) is checked whole before anything runs. Each
video is a `drakecap process` of its own, in a child process: a crash, a kill or a leak in one
video cannot take the batch down, and its Torch/BLAS threads are set before they load. The
stage stamps of `process` make the batch resumable: a video whose results are up to date is
not run again, and one that was stopped mid-stage resumes from the first stage without a
stamp. Videos run in a local pool of worker threads (each waiting on its child process), or
as Ray tasks (drakecap/cluster.py, with --ray).

A video that fails with drakecap's own error (bad input, a solver that gave up) is recorded
in OUT/<id>/failed.json; a re-run with the same inputs reports it again without running it.
A video whose process died (a signal, a crash) is "lost": what it left half-done is removed,
and it is retried up to `retry` times.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import yaml

from drakecap import __version__, threads as thread_settings
from drakecap.activities import NAMES as ACTIVITIES
from drakecap.config import STAGES
from drakecap.errors import DrakecapError
from drakecap.io.layout import ProcessFolder
from drakecap.io.outputs import check_output_folder, write_json, write_text
from drakecap.options import ProcessOptions
from drakecap.pipeline import STAMP, file_hash, pending_stage
from drakecap.solvers.scaling import check_subject

COLUMNS = ("id", "video", "height", "mass", "activity", "intrinsics", "device", "person", "window",
           "ignore_extrinsics", "calibration", "offsets", "sync", "refine_extrinsics")
# A yes/no column's words, either case.
YES, NO = ("yes", "true", "1"), ("no", "false", "0", "")
REQUIRED = COLUMNS[:4]
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
# Names the batch writes in OUT/ itself; no video's folder may take them.
RESERVED = {"batch_summary.csv", "batch_report.html"}
RUNNING = "running.json"            # OUT/<id>/running.json: the host and pid working on it now
FAILED = "failed.json"              # OUT/<id>/failed.json: drakecap's error, and for which inputs
LOG = "process.log"                 # OUT/<id>/process.log: the child's output

# What a video's run can end in (Result.status, less "not run": the batch stopped first).
FINISHED = ("done", "up to date", "failed", "failed before", "lost", "interrupted")
# The children running now, so that an interrupted batch can stop them and not retry them.
_CHILDREN: set = set()
_CHILDREN_LOCK = threading.Lock()
_STOP = threading.Event()


@dataclass(frozen=True)
class Task:
    """One manifest row: a video, or several of one take (their paths absolute), and how to
    process them (their calibration's path absolute)."""

    id: str
    videos: tuple[str, ...]
    options: ProcessOptions

    @property
    def video(self):
        """What `run_process` takes: the one video's path, or the list of several."""
        return self.videos[0] if len(self.videos) == 1 else list(self.videos)

    def for_batch(self, batch: "BatchOptions") -> ProcessOptions:
        """The row's options with the batch's stage selection."""
        return replace(self.options, last=batch.last, dynamics=batch.dynamics, muscles=batch.muscles)

    def command(self, folder: Path, batch: "BatchOptions") -> list[str]:
        return [sys.executable, "-m", "drakecap.app.cli", "process", *self.videos, *self.for_batch(batch).arguments(),
                "-o", str(folder), "--log-json"]


@dataclass(frozen=True)
class BatchOptions:
    """How each video is processed: `last` stage (None: all), `dynamics`, `muscles`, `threads` per video,
    `retry` times for a lost video, `rerun_failed`: run again a recorded failure of the same inputs."""

    last: str | None = None
    dynamics: bool = True
    muscles: bool = True
    threads: int = thread_settings.DEFAULT
    retry: int = 0
    rerun_failed: bool = False


@dataclass
class Result:
    """What became of one video. status: done, up to date, failed, failed before (not run again:
    same inputs as a recorded failure), lost (its process died, retries spent), interrupted, not run
    (the batch was stopped first)."""

    id: str
    status: str
    stage: str | None = None                  # the last stage with a stamp
    error: str | None = None
    wall_time_s: float = 0.0
    attempts: int = 0
    host: str = field(default_factory=socket.gethostname)

    def event(self) -> dict:
        """The log event that says what became of the video."""
        return {"event": self.status, "id": self.id, "stage": self.stage, "error": self.error,
                "wall_time_s": round(self.wall_time_s, 2), "attempts": self.attempts, "host": self.host}

    @property
    def failed(self) -> bool:
        return self.status not in ("done", "up to date", "not run")


def read_manifest(path) -> list[Task]:
    """The manifest's tasks; every problem in it is listed in one DrakecapError."""
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"{path}: no such manifest")
    rows, problems = _rows(path)
    tasks, seen = [], {}
    for where, row in rows:
        task, row_problems = _task(row, path.parent)
        problems += [f"{where}: {p}" for p in row_problems]
        if task is None:
            continue
        if task.id.lower() in seen:
            problems.append(f"{where}: id {task.id!r} is also {seen[task.id.lower()]}'s")
        seen.setdefault(task.id.lower(), where)
        tasks.append(task)
    if not rows and not problems:
        problems.append("no videos in it")
    if problems:
        raise DrakecapError(f"{path}: {len(problems)} problem{'s' * (len(problems) > 1)}, nothing was run:\n  "
                            + "\n  ".join(problems))
    return tasks


def _rows(path: Path) -> tuple[list[tuple[str, dict]], list[str]]:
    """(where, row) pairs, and the problems of the file's layout."""
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            data = yaml.safe_load(path.read_text())
            if isinstance(data, dict):
                data = data.get("videos")
            if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
                return [], ["a YAML manifest is a list of videos (mappings), or has one under 'videos:'"]
            rows = [(f"video {k}", {str(key): value for key, value in r.items()}) for k, r in enumerate(data, 1)]
        else:
            with open(path, newline="", encoding="utf-8-sig") as f:
                reader = csv.DictReader(f, skipinitialspace=True)
                rows = [(f"line {reader.line_num}", row) for row in reader
                        if any((v or "").strip() for v in row.values() if isinstance(v, str))]
    except (yaml.YAMLError, csv.Error, UnicodeDecodeError) as error:
        return [], [f"not a CSV or YAML manifest ({str(error).splitlines()[0]})"]
    problems = []
    columns = {key for _, row in rows for key in row}
    if None in columns:
        problems.append("a row has more values than the header has columns")
    unknown = sorted(str(c) for c in columns - set(COLUMNS) - {None})
    if unknown:
        problems.append(f"unknown column{'s' * (len(unknown) > 1)} {', '.join(unknown)} "
                        f"(columns: {', '.join(COLUMNS)})")
    missing = [c for c in REQUIRED if c not in columns]
    if rows and missing:
        problems.append(f"missing column{'s' * (len(missing) > 1)} {', '.join(missing)}")
    return rows, problems


def _task(row: dict, folder: Path) -> tuple[Task | None, list[str]]:
    values = {key: (str(value).strip() if value is not None else "") for key, value in row.items() if key}
    if isinstance(row.get("person"), list):
        points = row["person"] if row["person"] and isinstance(row["person"][0], list) else [row["person"]]
        values["person"] = ";".join(",".join(str(v) for v in point) for point in points)
    for name, joint in (("window", " "), ("video", ";"), ("offsets", " ")):
        if isinstance(row.get(name), list):
            values[name] = joint.join(str(v) for v in row[name])
    if values.get("calibration") and values.get("intrinsics"):
        problems = ["give intrinsics or calibration, not both"]
    else:
        problems = []
    values["intrinsics"] = values.get("intrinsics") or values.get("calibration", "")
    problems += [f"no {name}" for name in REQUIRED if not values.get(name)]
    identifier = values.get("id", "")
    if identifier and (not ID_PATTERN.fullmatch(identifier) or identifier in RESERVED):
        problems.append(f"id {identifier!r} cannot name a folder (letters, digits, '.', '_', '-')")
    def existing(name: str, given: str) -> str:
        file = (folder / given).resolve()
        if not file.is_file():
            problems.append(f"{name} {given}: no such file")
        return str(file)

    # Several videos of one take: their paths separated by ';' (a list in YAML).
    videos = [existing("video", given) for given in re.split(r"\s*;\s*", values["video"])] \
        if values.get("video") else []
    calibration = existing("intrinsics", values["intrinsics"]) if values.get("intrinsics") else None
    if len(videos) > 1 and not values.get("intrinsics"):
        problems.append(f"{len(videos)} videos need a calibration (with every camera)")
    offsets = re.split(r"[\s;,]+", values["offsets"]) if values.get("offsets") else None
    if offsets is not None and len(offsets) != len(videos):
        problems.append(f"offsets {values['offsets']!r}: give one per video")
    if values.get("sync", "") not in ("", "auto"):
        problems.append(f"sync {values['sync']!r}: the only estimate is auto")
    numbers = {}
    for name in ("height", "mass"):
        try:
            numbers[name] = float(values[name]) if values.get(name) else None
        except ValueError:
            problems.append(f"{name} {values[name]!r} is not a number")
    if numbers.get("mass") is not None and numbers.get("height") is not None:
        try:
            check_subject(numbers["mass"], numbers["height"])
        except DrakecapError as error:
            problems.append(str(error))
    activity = values.get("activity") or None
    if activity is not None and activity not in ACTIVITIES:
        problems.append(f"unknown activity {activity!r} (choose from {', '.join(ACTIVITIES)})")
    person = window = None
    if values.get("person"):
        try:
            pixels = [float(v) for v in re.split(r"[,;\s]+", values["person"])]
            assert len(pixels) == 2 * len(videos)
            person = tuple(zip(pixels[::2], pixels[1::2]))
        except (ValueError, AssertionError):
            problems.append(f"person {values['person']!r}: give X,Y in pixels (for several videos, "
                            "X,Y for each, separated by ';')")
    if values.get("window"):
        try:
            window = tuple(float(v) for v in re.split(r"[\s;]+|(?<=\d)-(?=\d|\.)", values["window"]))
            assert len(window) == 2 and 0 <= window[0] < window[1]
        except (ValueError, AssertionError):
            problems.append(f"window {values['window']!r}: give START-END in seconds, END after START")
    flags = {}
    for name in ("ignore_extrinsics", "refine_extrinsics"):
        flags[name] = values.get(name, "").lower()
        if flags[name] not in YES + NO:
            problems.append(f"{name} {values[name]!r}: give yes or no")
    if problems:
        return None, problems
    try:
        options = ProcessOptions(
            height=numbers["height"], mass=numbers["mass"], activity=activity, calibration=calibration,
            device=values.get("device") or None, person=person, window=window,
            extrinsics=flags["ignore_extrinsics"] not in YES, offsets=tuple(offsets) if offsets else None,
            sync_auto=values.get("sync") == "auto", refine_extrinsics=flags["refine_extrinsics"] in YES)
    except DrakecapError as error:
        return None, [str(error)]
    return Task(id=identifier, videos=tuple(videos), options=options), []


def run_batch(manifest, out_dir, *, workers: int | None = None, options: BatchOptions = BatchOptions(),
              ray_address: str | None = None, use_ray: bool = False,
              progress: bool = True, log=None) -> list[Result]:
    """Processes every video of `manifest` into out_dir/<id>/; writes out_dir/batch_summary.csv and
    batch_report.html; -> a Result per video, in the manifest's order. `log(event: dict)` hears
    every event (start, stage, retry, and each video's result)."""
    from drakecap.report import write_batch_report
    from drakecap.quality import cohort_row

    out = Path(out_dir)
    if not out.parent.is_dir():
        raise DrakecapError(f"{out.parent}: no such folder (the output folder's parent must exist)")
    check_output_folder(out)
    tasks = read_manifest(manifest)
    if workers is not None and not 1 <= workers <= 1024:
        raise DrakecapError(f"--workers {workers}: give 1-1024")
    if not 0 <= options.retry <= 100:
        raise DrakecapError(f"--retry {options.retry}: give 0-100")
    cluster = None
    if use_ray:
        from drakecap import cluster

        cluster.connect(ray_address)
    out.mkdir(exist_ok=True)
    log = log or (lambda event: None)
    lock = threading.Lock()
    results: dict[str, Result] = {}
    bar = _Bar(len(tasks), progress)

    def event(item: dict) -> None:
        with lock:
            log(item)
            bar.update(item)

    _STOP.clear()
    try:
        if cluster is not None:
            for result in cluster.run(tasks, out, options, event):
                results[result.id] = result
        else:
            workers = workers or max(1, _cores() // options.threads)
            pool = ThreadPoolExecutor(max_workers=workers)
            running = []
            try:
                running = [pool.submit(run_with_retries, task, out, options, event) for task in tasks]
                for future in as_completed(running):
                    result = future.result()
                    results[result.id] = result
            except BaseException:
                _stop_children()
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
                for future in running:           # those that finished while the batch was stopped
                    if future.done() and not future.cancelled() and future.exception() is None:
                        results[future.result().id] = future.result()
    finally:
        bar.close()
        ordered = [results.get(t.id) or Result(id=t.id, status="not run") for t in tasks]
        rows = [{"id": r.id, "status": r.status, "stage": r.stage, "wall_time_s": round(r.wall_time_s, 1),
                 "attempts": r.attempts, "error": r.error, **cohort_row(ProcessFolder(out / r.id))} for r in ordered]
        _write_csv(out / "batch_summary.csv", rows)
        write_batch_report(out, rows)
    return ordered


def run_with_retries(task: Task, out: Path, options: BatchOptions, event) -> Result:
    """One video: nothing where it needs no run (see _skipped), else run, and run again while its
    process is lost, `options.retry` times at most. Where the video's folder is, which on a
    cluster is the node that runs it: the checks read its files there."""
    if _STOP.is_set():
        return Result(id=task.id, status="not run")
    result = _skipped(task, out / task.id, options)
    if result is not None:
        event(result.event())
        return result
    for attempt in range(1, options.retry + 2):
        result = run_task(task, out, options, event)
        result.attempts = attempt
        if result.status != "lost" or attempt > options.retry or _STOP.is_set():
            break
        event({"event": "retry", "id": task.id, "attempt": attempt + 1, "error": result.error})
    event(result.event())
    return result


def run_task(task: Task, out: Path, options: BatchOptions, event) -> Result:
    """`drakecap process` of one video in a child process, its output in OUT/<id>/process.log;
    runs wherever OUT/ is (a local worker, a Ray node on shared storage)."""
    folder = (out / task.id).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / FAILED).unlink(missing_ok=True)
    # A process killed with the worker that ran it (a lost Ray node) left no one to clean up.
    _remove_partial(folder)
    start = time.monotonic()
    # Set before the child loads anything: its BLAS, unlike Torch, cannot be resized once loaded.
    environment = {**os.environ, **thread_settings.environment(options.threads)}
    with open(folder / LOG, "w") as log:
        child = subprocess.Popen(task.command(folder, options), stdout=subprocess.PIPE, stderr=log, text=True,
                                 env=environment, cwd=folder, preexec_fn=_die_with_parent)
        with _CHILDREN_LOCK:
            _CHILDREN.add(child)
        write_json(folder / RUNNING, {"host": socket.gethostname(), "pid": child.pid, "started": time.time()})
        event({"event": "start", "id": task.id, "pid": child.pid, "host": socket.gethostname()})
        for line in child.stdout:
            log.write(line)
            log.flush()
            try:
                message = json.loads(line)["message"]
            except (ValueError, KeyError, TypeError):
                continue
            event({"event": "stage", "id": task.id, "message": message})
        code = child.wait()
        with _CHILDREN_LOCK:
            _CHILDREN.discard(child)
    (folder / RUNNING).unlink(missing_ok=True)
    result = Result(id=task.id, status="done", wall_time_s=time.monotonic() - start)
    if code == 0:
        (folder / FAILED).unlink(missing_ok=True)
    elif code == 130 or _STOP.is_set():
        result.status, result.error = "interrupted", "interrupted; finished stages are kept"
    elif code == 2:
        result.status, result.error = "failed", _error_line(folder / LOG)
        write_json(folder / FAILED, {"signature": _signature(task, options), "error": result.error,
                                     "stage": _reached(folder)})
    else:
        _remove_partial(folder)
        why = f"killed by signal {-code} ({signal.Signals(-code).name})" if code < 0 else f"exit status {code}"
        result.status = "lost"
        result.error = f"process {why}; see {folder / LOG}" if code > 0 else f"process {why}"
    result.stage = _reached(folder)
    return result


def _skipped(task: Task, folder: Path, options: BatchOptions) -> Result | None:
    """The result of a video that needs no run: up to date, or a recorded failure of the same
    inputs; else None."""
    if not folder.is_dir():
        return None
    failed = folder / FAILED
    if failed.is_file() and not options.rerun_failed:
        record = json.loads(failed.read_text())
        if record.get("signature") == _signature(task, options):
            return Result(id=task.id, status="failed before", stage=record.get("stage"), error=record["error"])
    try:
        pending = pending_stage(task.video, folder, task.for_batch(options))
    except DrakecapError:
        return None
    return None if pending else Result(id=task.id, status="up to date", stage=_reached(folder))


def _signature(task: Task, options: BatchOptions) -> str:
    """Of everything a video's result depends on: the row, its files' contents, the version."""
    inputs = [__version__, asdict(task), [file_hash(v) for v in task.videos], file_hash(task.options.calibration),
              options.last, options.dynamics, options.muscles]
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def _reached(folder: Path) -> str | None:
    stamped = [name for name in STAGES if (folder / name / STAMP).is_file()]
    return stamped[-1] if stamped else None


def _remove_partial(folder: Path) -> None:
    """What a killed process left half-done: stage folders without a stamp, staging folders."""
    for name in STAGES:
        stage = folder / name
        if stage.is_dir() and not (stage / STAMP).is_file():
            shutil.rmtree(stage, ignore_errors=True)
    for staging in folder.rglob(".staging-*"):
        shutil.rmtree(staging, ignore_errors=True)
    for partial in folder.rglob("*.part"):
        partial.unlink(missing_ok=True)


def _error_line(log: Path) -> str:
    lines = [line for line in log.read_text().splitlines() if line.startswith("drakecap: error: ")]
    return lines[-1][len("drakecap: error: "):] if lines else f"failed; see {log}"


def _stop_children() -> None:
    """Ctrl-C or an error in the batch: no new videos, no retries, and the running ones
    interrupted as `process` is by Ctrl-C (finished stages kept, nothing partial)."""
    _STOP.set()
    with _CHILDREN_LOCK:
        children = list(_CHILDREN)
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)


def _die_with_parent() -> None:
    """The child is killed with its parent (Linux): a batch stopped, or a Ray worker lost, leaves
    no orphan writing into OUT/."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)     # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _write_csv(path: Path, rows: list[dict]) -> None:
    columns = list(dict.fromkeys(key for row in rows for key in row)) or ["id", "status"]
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=columns)
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(v) for k, v in row.items()})
    write_text(path, text.getvalue())


def _cell(value) -> str:
    """A CSV cell: floats to 4 significant digits (the outcomes are not known better), None empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return value


class _Bar:
    """One progress bar for the batch: videos finished, with done / failed / running."""

    def __init__(self, total: int, shown: bool):
        self.bar = None
        self.failed, self.running = 0, set()
        if shown:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="video", desc="batch", file=sys.stderr)
            self._postfix()

    def update(self, event: dict) -> None:
        if self.bar is None:
            return
        kind = event["event"]
        if kind in ("start", "queued"):            # queued: handed to Ray, which places it
            self.running.add(event["id"])
            self._postfix()
        elif kind in FINISHED:
            self.running.discard(event["id"])
            self.failed += kind not in ("done", "up to date")
            self._postfix(finished=1)

    def _postfix(self, finished: int = 0) -> None:
        self.bar.set_postfix_str(f"{self.bar.n + finished - self.failed} done, {self.failed} failed, "
                                 f"{len(self.running)} running", refresh=not finished)
        if finished:
            self.bar.update(finished)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
