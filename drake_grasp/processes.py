"""Worker process pools that stop when asked and never outlive their parent.

Every process pool of the toolkit (the data set build, the lift simulation) comes from
:func:`process_pool`, so that three promises hold everywhere:

* Ctrl-C reaches the parent only (workers ignore SIGINT); the parent then cancels the pending
  tasks and terminates the running ones instead of waiting for every queued task to finish.
* A worker whose parent dies (SIGKILL, a crash) exits within about a second instead of writing
  on into the output folder and then idling forever: on Linux the kernel sends it SIGKILL
  (``prctl(PR_SET_PDEATHSIG)``), and everywhere a watchdog thread polls ``os.getppid()``.
* Workers are started with "spawn": Drake is not fork-safe once it has started threads (the
  lift simulation passes "fork" only from a main module that spawned workers cannot re-import).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import multiprocessing
import multiprocessing.context
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

# How often a worker's watchdog checks that its parent is alive, s.
PARENT_POLL_PERIOD_S = 0.5
# How long terminated workers get to exit before they are killed, s.
TERMINATE_GRACE_S = 3.0
_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def spawn_context():
    """The multiprocessing context of every pool (also for queues shared with its workers)."""
    return multiprocessing.get_context("spawn")


def _exit_with_parent(parent_pid: int, use_pdeathsig: bool) -> None:
    """Makes this (worker) process exit when the process ``parent_pid`` is gone."""
    if use_pdeathsig and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        # Also covers what PDEATHSIG does not: other platforms, and a pool whose workers were
        # spawned by a thread that ended (PDEATHSIG follows the spawning thread).
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_PERIOD_S)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _init_worker(
    parent_pid: int, use_pdeathsig: bool, initializer: Callable | None, initargs: tuple
) -> None:
    # The parent decides what Ctrl-C means (cancel, terminate, log); a worker interrupted in
    # the middle of a task would only send back a KeyboardInterrupt as its result.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent(parent_pid, use_pdeathsig)
    if initializer is not None:
        initializer(*initargs)


def stop_pool(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Cancels the pool's pending tasks and terminates its workers now (no waiting for tasks).

    On return every future of the pool is done (failed with ``BrokenProcessPool``) or cancelled.
    """
    # ProcessPoolExecutor has no public way to stop running tasks before Python 3.14
    # (terminate_workers); its worker table is the documented-in-source way to reach them.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    # shutdown() forgets the manager thread, which is what cancels and fails the futures.
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, ValueError):
            process.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE_S
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join(1.0)
    # The pending tasks are cancelled by the pool's manager thread, and the tasks already handed
    # to a worker ("running", not cancellable) failed by it (BrokenProcessPool) once it sees their
    # workers gone: waiting for it means every future is done or cancelled when this returns,
    # however loaded the machine (without the wait, 3 of 15 interrupts on a busy machine left
    # every future as it was).
    if manager is not None:
        manager.join(TERMINATE_GRACE_S)


@contextlib.contextmanager
def process_pool(
    workers: int,
    *,
    initializer: Callable | None = None,
    initargs: tuple = (),
    context: multiprocessing.context.BaseContext | None = None,
) -> Iterator[concurrent.futures.ProcessPoolExecutor]:
    """A spawn process pool whose workers stop on an error or Ctrl-C and die with the parent.

    On normal exit the pool waits for its tasks, as ``ProcessPoolExecutor`` does; on any
    exception (``KeyboardInterrupt`` included) the pending tasks are cancelled and the running
    workers terminated before the exception propagates.

    Args:
        workers: worker processes (>= 1).
        initializer: called with ``initargs`` in each worker after it starts.
        initargs: arguments of ``initializer`` (picklable).
        context: the start method's context; None for ``spawn_context()`` (a caller whose main
            module spawned workers cannot re-import may pass "fork", as the lift simulation does).

    Yields:
        The pool.
    """
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context or spawn_context(),
        initializer=_init_worker,
        initargs=(
            os.getpid(),
            threading.current_thread() is threading.main_thread(),
            initializer,
            initargs,
        ),
    )
    try:
        yield pool
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)
