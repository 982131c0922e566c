"""``simulate_lift``: the lift test of many dual-arm grasp pairs, in parallel, reproducibly.

The caller's ``GraspScene`` answers first, exactly and cheaply, which pairs start in collision
(reported as ``initial_penetration`` without simulating them). The other pairs are cut into
contiguous chunks; each chunk is one ``LiftTask``, a plain picklable value that
``run_lift_task`` turns into a ``LiftResult`` in any process: a local process pool (the default,
one worker per core), or any executor with a ``map`` method, such as the data set pipeline's Ray
mechanism. A worker builds the lift diagram once per object mesh, friction, gripper pair and
protocol, and resets it for every episode, so an episode costs its simulation only.

Results depend only on the pairs, the config and the seed, not on the number of workers or the
chunking: each episode starts from a reset context, and the seed of episode i (its shake axis)
is drawn from ``(seed, i)``.
"""

from __future__ import annotations

import contextlib
import os
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from drake_grasp.grippers import GripperSpec
from drake_grasp.poses import validate_poses
from drake_grasp.processes import process_pool
from drake_grasp.protocols import ContactScene
from drake_grasp.ray_session import ray_session
from drake_grasp.simulation.lift_protocol import (
    REASON_INITIAL_PENETRATION,
    LiftConfig,
    LiftResult,
)
from drake_grasp.simulation.lift_simulator import LiftSimulator

# Most pairs per task: large enough that sending the object to a worker is negligible next to the
# episodes (about 1 s each); a batch is cut into at least TASKS_PER_WORKER tasks per worker so that
# the load stays balanced when episodes end early.
MAX_CHUNK_SIZE = 8
TASKS_PER_WORKER = 4


@dataclass(frozen=True)
class LiftTask:
    """One chunk of lift episodes, a picklable value for a worker process.

    Attributes:
        obj: the object (``GraspObject``).
        grippers: the (left, right) gripper specs.
        config: the lift protocol.
        X_WG: (K, 2, 4, 4) the chunk's grasp pairs, in W.
        indices: (K,) the pairs' indices in the whole batch (they seed the shake axes).
        seed: the batch's seed.
        record_forces: whether to record the pads' contact forces.
    """

    obj: object
    grippers: tuple[GripperSpec, GripperSpec]
    config: LiftConfig
    X_WG: np.ndarray
    indices: np.ndarray
    seed: int
    record_forces: bool


class SimulatorCache:
    """The lift simulators of one process, least recently used first out.

    A simulator is keyed by what its diagram is built from: the object's mesh hash and friction,
    the grippers' SDF files and the protocol. The object's mass properties are context
    parameters, set for every task, so objects that differ only in mass share a simulator.
    """

    def __init__(self, max_entries: int = 2):
        self.max_entries = max_entries
        self._entries: OrderedDict[tuple, LiftSimulator] = OrderedDict()
        self.builds = 0

    def get(self, obj, grippers: tuple[GripperSpec, GripperSpec], config: LiftConfig):
        """Returns the simulator for this object, gripper pair and config, built if needed."""
        key = (
            obj.mesh_hash,
            float(obj.friction),
            tuple(str(g.sdf_path) for g in grippers),
            config.cache_key(),
        )
        simulator = self._entries.pop(key, None)
        if simulator is None:
            simulator = LiftSimulator(obj, grippers, config)
            self.builds += 1
        self._entries[key] = simulator
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)
        simulator.set_object(obj)
        return simulator


# The per-process cache: each worker process builds its diagrams once (Drake diagrams cannot be
# pickled, so they never travel; tasks bring the object and build on first use).
_PROCESS_SIMULATORS = SimulatorCache()


def run_lift_task(task: LiftTask) -> LiftResult:
    """Runs one chunk of episodes on this process's cached simulator."""
    simulator = _PROCESS_SIMULATORS.get(task.obj, task.grippers, task.config)
    axes = shake_axes(task.seed, task.indices) if task.config.shake is not None else None
    return simulator.simulate(task.X_WG, shake_axes_W=axes, record_forces=task.record_forces)


def shake_axes(seed: int, indices: np.ndarray) -> np.ndarray:
    """(K, 3) unit shake axes of episodes ``indices``: 45 degrees from vertical, azimuth seeded."""
    azimuth = np.array(
        [np.random.default_rng([seed, int(i)]).uniform(0, 2 * np.pi) for i in indices]
    )
    axes = np.stack([np.cos(azimuth), np.sin(azimuth), np.ones_like(azimuth)], axis=1)
    return axes / np.sqrt(2.0)


def simulate_lift(
    scene: ContactScene,
    X_WG: np.ndarray,
    *,
    config: LiftConfig | None = None,
    workers: int | None = None,
    seed: int = 0,
    record_forces: bool = False,
    executor=None,
    ray_address: str | None = None,
    chunk_size: int | None = None,
) -> LiftResult:
    """Lifts the scene's object with each dual-arm grasp pair and reports which ones hold.

    Protocol (``LiftConfig``): the grippers start open at the grasp poses; with the object
    weightless the fingers close with the grip force and settle; gravity acts; both grippers
    lift the object 0.10 m and hold it 1 s (then an optional shake). A pair succeeds when all
    four pads still touch the object and it moved relative to the grippers by less than the
    translation and rotation tolerances.

    Args:
        scene: the ``GraspScene`` of the object and the (left, right) grippers; its exact
            contact query flags the pairs that start in collision. The simulation builds its
            own diagram (without the scene's query-only closing regions).
        X_WG: (N, 2, 4, 4) or (2, 4, 4) poses of the left and right gripper frames G in W.
        config: the lift protocol; ``LiftConfig()`` by default.
        workers: worker processes; None for one per core, 1 to run in this process.
        seed: seeds the per-episode randomness (the shake axes); same seed, same results.
        record_forces: also return each pad's contact force on the object over time.
        executor: an executor with ``map(fn, iterable)`` to use instead of a local process
            pool (one kept open across calls saves the workers' start-up and diagram builds).
        ray_address: run the tasks as Ray tasks, as the data set pipeline does ("local" starts
            a cluster of ``workers`` CPUs; "auto" or "ray://host:port" joins one). Ray's worker
            processes persist, so each builds its diagrams once.
        chunk_size: pairs per task; by default at most 8, and small enough for 4 tasks per
            worker.

    Returns:
        A ``LiftResult`` with one entry per pair, in order.

    Raises:
        ValueError: ``X_WG`` has the wrong shape or is not a set of rigid poses.
    """
    config = config or LiftConfig()
    X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4))
    contacts = scene.contacts(X_WG)
    colliding = contacts.object_collision.any(axis=1) | contacts.gripper_collision
    to_simulate = np.flatnonzero(~colliding)
    workers = (os.cpu_count() or 1) if workers is None else max(int(workers), 1)
    if chunk_size is None:
        chunk_size = int(
            np.clip(np.ceil(len(to_simulate) / (TASKS_PER_WORKER * workers)), 1, MAX_CHUNK_SIZE)
        )
    tasks = [
        LiftTask(
            obj=scene.obj,
            grippers=tuple(scene.grippers),
            config=config,
            X_WG=X_WG[chunk],
            indices=chunk,
            seed=int(seed),
            record_forces=record_forces,
        )
        for chunk in _chunks(to_simulate, chunk_size)
    ]
    if ray_address is not None:
        parts = _run_on_ray(tasks, ray_address, workers)
    else:
        parts = _run_tasks(tasks, workers=workers, executor=executor)
    return _assemble(len(X_WG), to_simulate, parts, config, record_forces)


def _chunks(indices: np.ndarray, chunk_size: int) -> list[np.ndarray]:
    return [indices[i : i + chunk_size] for i in range(0, len(indices), max(chunk_size, 1))]


def _run_tasks(tasks: list[LiftTask], *, workers: int, executor) -> list[LiftResult]:
    if not tasks:
        return []
    if executor is not None:
        return list(executor.map(run_lift_task, tasks))
    with lift_worker_pool(min(workers, len(tasks))) as pool:
        if pool is None:
            return [run_lift_task(task) for task in tasks]
        return list(pool.map(run_lift_task, tasks))


@contextlib.contextmanager
def lift_worker_pool(workers: int | None = None):
    """A process pool to pass as ``simulate_lift(..., executor=pool)`` over many calls.

    Its workers stay alive between calls and keep their cached diagrams, so a loop over objects
    or batches pays the workers' start-up once.

    Args:
        workers: processes; None for one per core.

    Yields:
        The pool, or None for a single worker (``simulate_lift`` then runs in this process).
    """
    workers = (os.cpu_count() or 1) if workers is None else max(int(workers), 1)
    if workers == 1:
        yield None
        return
    # Spawned workers (Drake is not fork-safe once it has started threads) that stop at once on
    # Ctrl-C or an error and exit when this process dies (drake_grasp.processes).
    with process_pool(workers) as pool:
        yield pool


def _run_on_ray(tasks: list[LiftTask], address: str, workers: int) -> list[LiftResult]:
    """Runs the lift tasks as Ray tasks (the mechanism of ``drake-grasp build --ray``)."""
    if not tasks:
        return []
    with ray_session(address, num_cpus=workers) as ray:
        remote = ray.remote(num_cpus=1, max_retries=2)(run_lift_task)
        return ray.get([remote.remote(task) for task in tasks])


def _assemble(
    n: int,
    simulated: np.ndarray,
    parts: list[LiftResult],
    config: LiftConfig,
    record_forces: bool,
) -> LiftResult:
    reason = np.full(n, REASON_INITIAL_PENETRATION, dtype=object)
    displacement, rotation, end_time = np.full(n, np.nan), np.full(n, np.nan), np.zeros(n)
    forces_time = config.check_period * np.arange(1, config.num_checks + 1)
    forces = np.zeros((n, len(forces_time), 4, 3)) if record_forces else None
    if parts:
        joined = LiftResult.concatenate(parts)
        reason[simulated] = joined.reason
        displacement[simulated] = joined.displacement
        rotation[simulated] = joined.rotation
        end_time[simulated] = joined.end_time
        if forces is not None:
            forces[simulated] = joined.forces
    return LiftResult(
        success=reason == "held",
        displacement=displacement,
        rotation=rotation,
        reason=reason,
        end_time=end_time,
        forces_time=forces_time if record_forces else None,
        forces=forces,
    )
