"""Running a sweep's jobs: `execute` runs one; the backends run many (process pool or Ray).

Each job is `hwm_zoo.train.run_job` (locked, resumable, skipped when finished) in a process of
its own. A job that raises leaves `error.txt` (its traceback) in its folder and the sweep goes
on; `execute` never raises, so both backends see the same outcomes.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import queue as queue_module
import socket
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any

from hwm_agents.common.checkpoint import atomic_write_text
from hwm_zoo.leaderboard.config import Job, LeaderboardError

Outcome = dict[str, Any]  # {"job": key, "status": "finished" | "failed", "error", "wall_s"}
_REPORT: Any = None  # the pool worker's message queue (set by _init_worker)


def _outcome(job: Job, status: str, started: float, error: str | None = None) -> Outcome:
    return {
        "job": job.key,
        "status": status,
        "error": error,
        "wall_s": round(time.time() - started, 1),
    }


def execute(job: Job) -> Outcome:
    """Run `job` in this process; a failure is written to its `error.txt` and returned."""
    from hwm_agents.common.checkpoint import RunLockedError
    from hwm_zoo.train import record_video, run_job

    def report(message: Any) -> None:
        if _REPORT is not None:  # a pool worker: the sweep's progress display shows it
            _REPORT.put((job.key, message))
        else:  # a Ray task: Ray forwards the line to the driver
            print(f"[{job.key}] {message}", flush=True)

    started = time.time()
    report("started")
    try:
        run_job(
            job.agent,
            job.env_id,
            job.steps,
            job.folder,
            overrides=job.overrides,
            seed=job.seed,
            eval_every=job.eval_every,
            eval_episodes=job.eval_episodes,
            final_eval_episodes=job.final_eval_episodes,
            checkpoint_every=job.checkpoint_every,
            log=report,
        )
    except RunLockedError as err:  # another process runs this job: leave its folder alone
        return _outcome(job, "failed", started, str(err))
    except Exception as err:
        atomic_write_text(job.folder / "error.txt", traceback.format_exc())
        return _outcome(job, "failed", started, f"{type(err).__name__}: {err}")
    (job.folder / "error.txt").unlink(missing_ok=True)
    if job.video:  # a video that fails (no EGL, say) does not fail the training it shows
        try:
            record_video(job.agent, job.env_id, job.folder)
        except Exception as err:
            atomic_write_text(job.folder / "video_error.txt", traceback.format_exc())
            error = f"no video ({type(err).__name__}: {err}; a rerun records it)"
            return _outcome(job, "finished", started, error)
        (job.folder / "video_error.txt").unlink(missing_ok=True)
    return _outcome(job, "finished", started)


def _init_worker(report: Any, threads: int) -> None:
    """Pool worker setup, before torch is imported: its thread count and the message queue."""
    global _REPORT
    _REPORT = report
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = str(threads)


def run_local(
    jobs: list[Job], workers: int, on_message: Callable[[str, Any], None]
) -> Iterator[Outcome]:
    """The jobs in a pool of `workers` spawned processes (spawn: safe with torch's threads),
    yielding each outcome as it finishes; worker messages go to `on_message(key, message)`.

    A worker that dies (killed, out of memory) breaks the pool: the jobs running then fail (a
    rerun resumes them from their checkpoints), those not started go to a fresh pool. On
    Ctrl-C the workers are stopped at once: every job keeps its last checkpoint.
    """
    context = multiprocessing.get_context("spawn")
    messages = context.Queue()
    started: set[str] = set()

    def drain() -> None:
        while True:
            try:
                key, message = messages.get_nowait()
            except queue_module.Empty:
                return
            if message == "started":
                started.add(key)
            on_message(key, message)

    while jobs:
        pool = cf.ProcessPoolExecutor(
            min(workers, len(jobs)),
            mp_context=context,
            initializer=_init_worker,
            initargs=(messages, max(job.threads for job in jobs)),
        )
        try:
            futures = {pool.submit(execute, job): job for job in jobs}
            pending, jobs = set(futures), []
            while pending:
                done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                drain()
                for future in done:
                    job = futures[future]
                    try:
                        yield future.result()
                    except cf.process.BrokenProcessPool as err:
                        if job.key not in started:
                            jobs.append(job)  # never ran: try again in a fresh pool
                            continue
                        text = f"{type(err).__name__}: the worker process died running it"
                        atomic_write_text(job.folder / "error.txt", text + "\n")
                        yield {"job": job.key, "status": "failed", "error": text, "wall_s": None}
        except BaseException:  # Ctrl-C or SIGTERM: stop the workers (no public API < 3.14)
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
        time.sleep(0.1)
        drain()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on `[ray://]host:port` that nothing answers (ray.init would retry minutes)."""
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    if not sep or not port.isdigit():
        raise LeaderboardError(
            f"Ray address {address!r} is not host:port, ray://host:port, 'auto' or 'local'"
        )
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise LeaderboardError(
            f"cannot reach the Ray cluster at {address!r} ({err}); start it "
            f"with `ray start --head` or fix --address / RAY_ADDRESS"
        ) from None


def connect_ray(address: str | None) -> tuple[Any, bool]:
    """(the ray module, whether we started it): reuses a running `ray.init`, else connects to
    `address` (or RAY_ADDRESS), else starts a local instance."""
    try:
        import ray
    except ImportError:
        raise LeaderboardError(
            "--backend ray needs ray: pip install '.[ray]' from the checkout"
        ) from None
    if ray.is_initialized():
        return ray, False
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address not in (None, "auto", "local"):
        _check_reachable(address)
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=True)
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise LeaderboardError(f"cannot connect to Ray at {address!r}: {err}") from None
    return ray, True


def run_ray(jobs: list[Job], ray: Any) -> Iterator[Outcome]:
    """The jobs as Ray tasks, each reserving its threads as CPUs and its GPUs.

    On a multi-node cluster the results folder must be on a filesystem every node mounts.
    """
    need = max(job.gpus for job in jobs)
    have = ray.cluster_resources().get("GPU", 0)
    if need > have:
        raise LeaderboardError(
            f"the preset reserves {need:g} GPU per job but the Ray cluster "
            f"has {have:g}; set gpus_per_job: 0 in the preset or add GPUs"
        )
    task = ray.remote(execute)
    refs = {task.options(num_cpus=job.threads, num_gpus=job.gpus).remote(job): job for job in jobs}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
        for ref in done:
            try:
                yield ray.get(ref)
            except Exception as err:  # the task's worker died
                job = refs[ref]
                yield {"job": job.key, "status": "failed", "error": f"Ray: {err}", "wall_s": None}
