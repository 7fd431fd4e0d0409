"""`drakecap batch --ray`: the batch's videos as Ray tasks, one per video.

Imported only with --ray; Ray is the optional extra `drakecap[cluster]`. Each task runs
batch.run_with_retries on whichever node Ray places it, so OUT/ must be a path every node
sees the same (a shared filesystem: NFS, Lustre, a cloud file store mounted at one path);
object-store URIs are not supported. Ray retries a task whose worker or node is lost
(`max_retries`); the stage stamps in OUT/<id>/ make the retry resume, not start over.
"""

from __future__ import annotations

import os
import re
import socket
from pathlib import Path

from drakecap.batch import Result, run_with_retries
from drakecap.errors import DrakecapError

# What one `drakecap process` holds at its peak, with room to spare: 0.82-0.87 GB resident measured
# on the example's gait cycle (docs/scaling.md). Ray places tasks by it.
MEMORY_PER_TASK_BYTES = int(1.5 * 1024**3)
CONNECT_TIMEOUT_S = 5.0


def connect(address: str | None) -> None:
    """Joins the Ray cluster at `address` ("auto" or None: the one this node is part of);
    a cluster that does not answer is one line."""
    try:
        import ray
    except ImportError:
        raise DrakecapError("--ray needs Ray: pip install \"drakecap[cluster]\"") from None
    if ray.is_initialized():
        return
    address = address or "auto"
    if address not in ("auto", "local") and not address.startswith("ray://"):
        host, _, port = address.rpartition(":")
        try:
            socket.create_connection((host or address, int(port or 6379)), timeout=CONNECT_TIMEOUT_S).close()
        except (OSError, ValueError) as error:
            raise DrakecapError(f"no Ray cluster answers at {address} ({error})") from None
    if address == "local":
        # A Ray started here runs its workers at nice 15; the videos are this machine's work, and
        # beside any other busy process such workers get about 3 % of a core.
        os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        ray.init(address=address, log_to_driver=False, logging_level="ERROR")
    except Exception as error:                        # Ray's own types vary between versions
        raise DrakecapError(f"no Ray cluster at {address}: {str(error).splitlines()[0]}") from None


def run(tasks, out: Path, options, event):
    """Yields each task's batch.Result as it finishes; `event` hears the starts and results."""
    import ray

    remote = ray.remote(num_cpus=options.threads, memory=MEMORY_PER_TASK_BYTES,
                        max_retries=options.retry, retry_exceptions=False)(_task)
    pending = {}
    try:
        for task in tasks:
            pending[remote.remote(task, str(Path(out).resolve()), options)] = task
            event({"event": "queued", "id": task.id})
        yield from _results(ray, pending, event)
    except BaseException:
        # Ctrl-C: the cluster stops too. A video cut off leaves an unstamped stage, which its
        # next run replaces.
        for ref in pending:
            ray.cancel(ref, force=True)
        raise


def _results(ray, pending: dict, event):
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        task = pending.pop(done[0])
        try:
            result = ray.get(done[0])
        except ray.exceptions.RayError as error:     # lost past its retries, or not placeable
            # Ray's message is a coloured traceback; its last line says what happened.
            lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip() for line in str(error).splitlines()]
            result = Result(id=task.id, status="lost", error=f"Ray: {[line for line in lines if line][-1]}")
        event(result.event())
        yield result


def _task(task, out: str, options):
    return run_with_retries(task, Path(out), options, lambda event: None)
