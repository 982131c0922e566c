"""Runs build jobs: in this process, on a process pool (default) or as Ray tasks.

All three run the same function (:func:`drake_grasp.pipeline.build_object.build_object`) on the
same jobs with the same configuration, and each object's seed depends only on its job, so the
files are the same whichever runs them. Each worker builds one Drake scene per object, once
(Drake diagrams are not picklable: only jobs, configurations and results cross processes).

Resume: a job whose final file exists and reads back as one of ours, built with the same
configuration, is skipped; a leftover partial file of an interrupted write is removed and its
object rebuilt. Files appear under their final names only complete (atomic rename). A file that
is not ours or was built with another configuration is never replaced silently: the build
refuses before any work unless ``overwrite`` says so.

Interrupts: on Ctrl-C (or any error of the parent) the pending jobs are cancelled, the workers
terminated, the partial files of the unfinished jobs removed, and the exception propagates; the
results that arrived before have been passed to ``on_result`` (the command logs them). Pool
workers exit by themselves when the parent dies (``drake_grasp.processes``).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from pathlib import Path
from queue import Empty

from drake_grasp.dataset.readers import read_grasp_file
from drake_grasp.dataset.writer import PARTIAL_SUFFIX
from drake_grasp.pipeline.build_object import ObjectResult, build_object
from drake_grasp.pipeline.jobs import BuildConfig, ObjectJob
from drake_grasp.processes import process_pool, spawn_context
from drake_grasp.ray_session import ray_session

# At most this many conflicting files are named in the error message.
MAX_LISTED_CONFLICTS = 5


def is_finished(job: ObjectJob, config: BuildConfig) -> bool:
    """Whether the job's file exists, is complete, and was built with this configuration."""
    if not job.out_path.is_file():
        return False
    try:
        data = read_grasp_file(job.out_path)
    except (OSError, ValueError, KeyError):
        return False
    stored = data.config
    return (
        data.format == "drake_grasp"
        and stored.get("build") == config.to_dict()
        and (stored.get("object", {}).get("source") == str(job.source))
        and _stored_overrides(stored) == job.overrides()
    )


def _stored_overrides(stored_config: dict) -> dict:
    info = stored_config.get("object", {})
    return {k: info[k] for k in ("scale", "mass", "friction") if k in info}


def _flat(value, prefix: str = "") -> dict:
    if not isinstance(value, dict):
        return {prefix: value}
    out = {}
    for key, item in value.items():
        out |= _flat(item, f"{prefix}.{key}" if prefix else str(key))
    return out


def config_conflict(job: ObjectJob, config: BuildConfig) -> str | None:
    """Why the job's existing file must not be replaced silently; None if it may be.

    A file may be replaced when it does not exist or is ours, of the same object, built with
    the same configuration (a rebuild makes the same file).

    Returns:
        None, or e.g. "built with seed=1 (this build: 0)" or "not a drake-grasp data set file".
    """
    if not job.out_path.exists():
        return None
    try:
        data = read_grasp_file(job.out_path)
    except (OSError, ValueError, KeyError):
        return "not a readable drake-grasp data set file"
    if data.format != "drake_grasp":
        return f"a {data.format} file, not one of ours"
    stored_source = data.config.get("object", {}).get("source")
    if stored_source != str(job.source):
        return f"built from {stored_source!r} (this build: {str(job.source)!r})"
    stored = _flat(data.config.get("build", {})) | _flat(_stored_overrides(data.config), "object")
    wanted = _flat(config.to_dict()) | _flat(job.overrides(), "object")
    differing = sorted(k for k in stored.keys() | wanted.keys() if stored.get(k) != wanted.get(k))
    if not differing:
        return None
    shown = ", ".join(
        f"{k}={stored.get(k)!r} (this build: {wanted.get(k)!r})" for k in differing[:3]
    )
    more = f" and {len(differing) - 3} more settings" if len(differing) > 3 else ""
    return f"built with {shown}{more}"


def check_no_conflicts(jobs: Sequence[ObjectJob], config: BuildConfig) -> None:
    """Raises unless every existing output file of the jobs may be replaced (see above).

    Raises:
        FileExistsError: naming the files, how their configuration differs, and the fix.
    """
    conflicts = [(job, why) for job in jobs if (why := config_conflict(job, config))]
    if not conflicts:
        return
    listed = "; ".join(
        f"{job.out_path.name}: {why}" for job, why in conflicts[:MAX_LISTED_CONFLICTS]
    )
    more = len(conflicts) - MAX_LISTED_CONFLICTS
    raise FileExistsError(
        f"{len(conflicts)} file(s) in '{conflicts[0][0].out_path.parent}' were built otherwise "
        f"({listed}{f'; and {more} more' if more > 0 else ''}); pass --overwrite to replace "
        "them, or choose another --out"
    )


def remove_partial_files(jobs: Sequence[ObjectJob]) -> list[Path]:
    """Removes leftover partial files of the jobs (an interrupted write); returns them."""
    removed = []
    for job in jobs:
        partial = job.out_path.with_name(job.out_path.name + PARTIAL_SUFFIX)
        if partial.exists():
            partial.unlink()
            removed.append(partial)
    return removed


# A pool worker's queue of labelled-pair counts, set by its initializer (one per process).
_PAIRS_QUEUE = None


def _set_pairs_queue(queue) -> None:
    global _PAIRS_QUEUE
    _PAIRS_QUEUE = queue


def _run_job(job: ObjectJob, config: BuildConfig) -> ObjectResult:
    return build_object(job, config, None if _PAIRS_QUEUE is None else _PAIRS_QUEUE.put)


def _drain(queue, on_pairs: Callable[[int], None], stop: threading.Event) -> None:
    """Forwards pair counts from the workers' queue to ``on_pairs`` until ``stop`` is set."""
    while not stop.is_set() or not queue.empty():
        try:
            on_pairs(queue.get(timeout=0.1))
        except Empty:
            continue
        except (EOFError, OSError, ValueError):
            return


def _limit_threads() -> None:
    # One object per process: BLAS threads would only fight the other workers for the cores.
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def run_jobs(
    jobs: Sequence[ObjectJob],
    config: BuildConfig,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    on_result: Callable[[ObjectResult], None] | None = None,
    on_pairs: Callable[[int], None] | None = None,
) -> list[ObjectResult]:
    """Builds the jobs' files.

    Args:
        jobs: the objects to build.
        config: the shared build configuration.
        workers: worker processes (1: in this process); for Ray, CPUs of a local cluster.
        ray_address: run as Ray tasks on this cluster ("local" starts one with ``workers``
            CPUs; "auto" or "ray://host:port" joins one). None: the process pool.
        resume: skip jobs already finished with this configuration.
        overwrite: replace existing files that are not ours or were built with another
            configuration (otherwise the build refuses before any work).
        on_result: called with each result as it arrives (progress reporting).
        on_pairs: called with the number of pairs of each labelled chunk, as they are labelled
            (in this process and on the process pool; with Ray, once per object).

    Returns:
        One result per job, in the jobs' order.

    Raises:
        FileExistsError: without ``overwrite``, an existing file was built otherwise.
        KeyboardInterrupt: interrupted; the workers are stopped and the unfinished jobs'
            partial files removed first.
    """
    jobs = list(jobs)
    if not overwrite:
        check_no_conflicts(jobs, config)
    remove_partial_files(jobs)
    results: dict[str, ObjectResult] = {}
    todo = []
    for job in jobs:
        if resume and is_finished(job, config):
            results[job.name] = ObjectResult(job.name, "skipped")
            if on_result:
                on_result(results[job.name])
        else:
            todo.append(job)

    def collect(result: ObjectResult) -> None:
        results[result.name] = result
        if on_result:
            on_result(result)

    try:
        _run(todo, config, ray_address, workers, collect, on_pairs)
    except BaseException:
        unfinished = [job for job in todo if job.name not in results]
        remove_partial_files(unfinished)
        for job in unfinished:
            # A worker may have renamed its file into place just before the interrupt, its
            # result not yet collected: the file is complete, so it is logged as done.
            if is_finished(job, config):
                collect(ObjectResult(job.name, "done", reason="finished during the interrupt"))
        raise
    return [results[job.name] for job in jobs]


def _run(
    todo: list[ObjectJob],
    config: BuildConfig,
    ray_address: str | None,
    workers: int,
    collect: Callable[[ObjectResult], None],
    on_pairs: Callable[[int], None] | None,
) -> None:
    if ray_address is not None:

        def collect_with_pairs(result: ObjectResult) -> None:
            if on_pairs:
                on_pairs(result.num_pairs)
            collect(result)

        _run_on_ray(todo, config, ray_address, workers, collect_with_pairs)
        return
    if workers <= 1 or len(todo) <= 1:
        for job in todo:
            collect(build_object(job, config, on_pairs))
        return
    _limit_threads()
    queue = spawn_context().Queue() if on_pairs else None
    stop = threading.Event()
    drainer = None
    if queue is not None:
        drainer = threading.Thread(target=_drain, args=(queue, on_pairs, stop), daemon=True)
        drainer.start()
    try:
        with process_pool(
            min(workers, len(todo)), initializer=_set_pairs_queue, initargs=(queue,)
        ) as pool:
            futures = [pool.submit(_run_job, job, config) for job in todo]
            for future in as_completed(futures):
                collect(future.result())
    finally:
        stop.set()
        if drainer is not None:
            drainer.join(timeout=5.0)
        if queue is not None:
            queue.close()
            queue.cancel_join_thread()  # a terminated worker may have left it mid-message


def _run_on_ray(
    jobs: list[ObjectJob],
    config: BuildConfig,
    address: str,
    workers: int,
    collect: Callable[[ObjectResult], None],
) -> None:
    with ray_session(address, num_cpus=workers) as ray:
        remote = ray.remote(num_cpus=1, max_retries=2)(build_object)
        pending = {remote.remote(job, config): job for job in jobs}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    pending.pop(ref)
                    collect(ray.get(ref))
        except BaseException:
            for ref in pending:  # Ctrl-C: stop the running tasks, drop the queued ones
                ray.cancel(ref, force=True)
            raise
