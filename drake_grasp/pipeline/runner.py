"""Runs build jobs: in this process, on a process pool (default) or as Ray tasks.

All three run the same function (:func:`drake_grasp.pipeline.build_object.build_object`) on the
same jobs with the same configuration, and each object's seed depends only on its job, so the
files are the same whichever runs them. Each worker builds one Drake scene per object, once
(Drake diagrams are not picklable: only jobs, configurations and results cross processes).

Resume: a job whose final file exists and reads back as one of ours, built with the same
configuration, is skipped; a leftover partial file of an interrupted write is removed and its
object rebuilt. Files appear under their final names only complete (atomic rename).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from queue import Empty

from drake_grasp.dataset.readers import read_grasp_file
from drake_grasp.dataset.writer import PARTIAL_SUFFIX
from drake_grasp.pipeline.build_object import ObjectResult, build_object
from drake_grasp.pipeline.jobs import BuildConfig, ObjectJob
from drake_grasp.ray_session import ray_session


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


def _run_job(args: tuple) -> ObjectResult:
    job, config, queue = args
    return build_object(job, config, None if queue is None else queue.put)


def _drain(queue, on_pairs: Callable[[int], None], stop: threading.Event) -> None:
    """Forwards pair counts from the workers' queue to ``on_pairs`` until ``stop`` is set."""
    while not stop.is_set() or not queue.empty():
        try:
            on_pairs(queue.get(timeout=0.1))
        except Empty:
            continue
        except (EOFError, OSError):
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
        on_result: called with each result as it arrives (progress reporting).
        on_pairs: called with the number of pairs of each labelled chunk, as they are labelled
            (in this process and on the process pool; with Ray, once per object).

    Returns:
        One result per job, in the jobs' order.
    """
    jobs = list(jobs)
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

    if ray_address is not None:

        def collect_with_pairs(result: ObjectResult) -> None:
            if on_pairs:
                on_pairs(result.num_pairs)
            collect(result)

        _run_on_ray(todo, config, ray_address, workers, collect_with_pairs)
    elif workers <= 1 or len(todo) <= 1:
        for job in todo:
            collect(build_object(job, config, on_pairs))
    else:
        _limit_threads()
        context = multiprocessing.get_context("spawn")
        with context.Manager() as manager:
            queue = manager.Queue() if on_pairs else None
            stop = threading.Event()
            drainer = None
            if queue is not None:
                drainer = threading.Thread(target=_drain, args=(queue, on_pairs, stop), daemon=True)
                drainer.start()
            try:
                with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                    futures = [pool.submit(_run_job, (job, config, queue)) for job in todo]
                    for future in as_completed(futures):
                        collect(future.result())
            finally:
                stop.set()
                if drainer is not None:
                    drainer.join()
    return [results[job.name] for job in jobs]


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
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                pending.pop(ref)
                collect(ray.get(ref))
