"""How many torch CPU threads a run uses: the cores that are free, split over its processes.

torch's own default is one thread per physical core, whatever else runs. On a busy machine
that oversubscribes the cores: OpenMP's threads wait for each other at every parallel region,
and a training step took several times longer with torch's default than with one thread
(``benchmarks/bench_threads.py``; the figures are in ``benchmarks/RESULTS.md``). The default
here (``default_threads``) counts the cores that are not already busy (the cores less the
1-minute load average) and splits them over this machine's processes of the run (torchrun's
``LOCAL_WORLD_SIZE``), at least one each and never more than torch's own default. A thread
count the user gave (``--threads``, ``threads=``, ``torch.set_num_threads`` before the call, or
``OMP_NUM_THREADS`` in the environment) is kept as given.
"""

from __future__ import annotations

import os

import torch

# torch's default at import (one per physical core, or OMP_NUM_THREADS), before anyone sets it.
TORCH_DEFAULT_THREADS = torch.get_num_threads()


def local_processes() -> int:
    """The run's processes on this machine: torchrun's LOCAL_WORLD_SIZE (else 1)."""
    return max(1, int(os.environ.get("LOCAL_WORLD_SIZE", os.environ.get("WORLD_SIZE", "1"))))


def default_threads(
    *, processes: int | None = None, load: float | None = None, cores: int | None = None
) -> int:
    """Torch CPU threads per process that do not oversubscribe the machine.

    Args:
        processes: the run's processes on this machine (None: ``local_processes()``).
        load: runnable processes already on the machine (None: the 1-minute load average).
        cores: the cores this process may use (None: the smaller of its CPU affinity and
            torch's default, which counts physical cores).

    Returns:
        max(1, min(cores, round(cores - load)) // processes); torch's own count when the
        environment sets ``OMP_NUM_THREADS`` (the user's choice).
    """
    if os.environ.get("OMP_NUM_THREADS") and cores is None:
        return TORCH_DEFAULT_THREADS
    if cores is None:
        usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        cores = min(TORCH_DEFAULT_THREADS, usable or TORCH_DEFAULT_THREADS)
    if load is None:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    processes = local_processes() if processes is None else processes
    free = min(cores, round(cores - load))
    return max(1, free // max(1, processes))


def run_threads(threads: int | None, *, recorded: int | None = None) -> int:
    """The thread count of a run: as given; else a resumed run's own; else the count this
    process already set (``torch.set_num_threads``, where it differs from torch's default);
    else ``default_threads()``.

    A resumed run keeps the count it was recorded with (``recorded``), so that its steps are
    computed as the uninterrupted run's were (a reduction split over another number of threads
    may round differently).

    Raises:
        ValueError: a count below 1.
    """
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        return int(threads)
    if recorded is not None and int(recorded) >= 1:
        return int(recorded)
    if torch.get_num_threads() != TORCH_DEFAULT_THREADS:
        return torch.get_num_threads()
    return default_threads()
