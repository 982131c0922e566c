"""Connecting to a Ray cluster for the toolkit's batch jobs (data set builds, lift simulation).

Every Ray user in the toolkit goes through ``ray_session`` so that ``--ray ADDRESS`` means the
same everywhere: ``local`` starts a private cluster on this machine, anything else joins an
existing one; a session started here is shut down when the work is done.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def ray_session(address: str, *, num_cpus: int) -> Iterator:
    """Yields the ``ray`` module, connected to the cluster at ``address``.

    Args:
        address: ``"local"`` for a new local cluster, or an address Ray understands
            (``"auto"``, ``"ray://host:port"``).
        num_cpus: CPUs of a local cluster (ignored when joining one).

    Raises:
        ValueError: Ray is not installed, or the cluster cannot be reached (naming the address).
    """
    try:
        import ray
    except ImportError as error:
        raise ValueError("--ray needs the 'ray' package: pip install 'drake-grasp[ray]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        if address == "local":
            ray.init(
                num_cpus=max(1, num_cpus),
                include_dashboard=False,
                log_to_driver=False,
                # One task per CPU: BLAS threads would only fight the other tasks for the cores.
                runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}},
            )
        else:
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError) as error:
                raise ValueError(
                    f"cannot join the Ray cluster at --ray {address!r} ({error}); start one with "
                    "'ray start --head' or pass --ray local"
                ) from error
    try:
        yield ray
    finally:
        if started_here:
            ray.shutdown()
