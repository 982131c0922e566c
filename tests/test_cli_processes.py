"""The worker pools of ``report``, ``evaluate`` and ``simulate`` (``lift_worker_pool``).

Ctrl-C inside the pool must terminate its running workers instead of waiting for their tasks,
and the workers must exit when their parent is killed. Before: the pool waited for every queued
lift, and after SIGKILL of the parent the workers idled forever.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from drake_grasp.simulation import lift_worker_pool

LONG_TASK_S = 120.0


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_until_gone(pids: list[int], timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while any(map(_alive, pids)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return [pid for pid in pids if _alive(pid)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_interrupt_terminates_the_running_tasks():
    with pytest.raises(KeyboardInterrupt), lift_worker_pool(2) as pool:  # noqa: PT012
        futures = [pool.submit(time.sleep, LONG_TASK_S) for _ in range(4)]
        while not any(f.running() for f in futures):
            time.sleep(0.05)
        workers = [p.pid for p in pool._processes.values()]
        raise KeyboardInterrupt  # what Ctrl-C raises in the main thread
    # Returned without waiting for the two-minute tasks: the workers were terminated, and no
    # future is left "running" or pending (the running ones failed, the queued ones cancelled).
    assert all(f.cancelled() or f.done() for f in futures)
    assert not _wait_until_gone(workers, 5.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_their_parent_is_killed():
    script = textwrap.dedent(
        f"""
        import time
        from drake_grasp.simulation import lift_worker_pool
        with lift_worker_pool(2) as pool:
            futures = [pool.submit(time.sleep, {LONG_TASK_S}) for _ in range(2)]
            while not all(f.running() for f in futures):
                time.sleep(0.05)
            print(*[p.pid for p in pool._processes.values()], flush=True)
            time.sleep({LONG_TASK_S})
        """
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, start_new_session=True
    )
    try:
        workers = [int(pid) for pid in parent.stdout.readline().split()]
        assert len(workers) == 2
    finally:
        os.kill(parent.pid, signal.SIGKILL)
        parent.communicate(timeout=30)
    assert not _wait_until_gone(workers, 5.0), "workers outlived their parent"


@pytest.mark.parametrize("threads", [0, 3])
def test_evaluate_progress_counts_every_lifted_pair_in_order(threads):
    from concurrent.futures import ThreadPoolExecutor
    from types import SimpleNamespace

    import numpy as np

    from drake_grasp.commands.common import ProgressExecutor

    tasks = [SimpleNamespace(X_WG=np.zeros((k, 2, 4, 4)), k=k) for k in (3, 1, 4, 2)]
    done = []
    pool = ThreadPoolExecutor(threads) if threads else None
    try:
        results = ProgressExecutor(pool, done.append).map(lambda t: t.k * 10, tasks)
    finally:
        if pool is not None:
            pool.shutdown()
    assert results == [30, 10, 40, 20]
    assert sorted(done) == [1, 2, 3, 4]
