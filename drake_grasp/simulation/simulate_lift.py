"""``simulate_lift``: the lift test of many dual-arm grasp pairs, in parallel, reproducibly.

The caller's ``GraspScene`` answers first, exactly and cheaply, which pairs start in collision
(reported as ``initial_penetration`` without simulating them). The other pairs are cut into
contiguous chunks; each chunk is one ``LiftTask``, a plain picklable value that
``run_lift_task`` turns into a ``LiftResult`` in any process: this process and a local process
pool together (the default, one process per core; a batch of two pairs or fewer stays in this
process), a kept-open ``lift_worker_pool``, or any executor with a ``map`` method, such as the
data set pipeline's Ray mechanism. A worker builds the lift diagram once per object mesh,
friction, gripper pair and protocol, and resets it for every episode, so an episode costs its
simulation only.

Results depend only on the pairs, the config and the seed, not on the number of workers or the
chunking: each episode starts from a reset context, and the randomness of episode i (its shake
axis, its disturbances) is drawn from ``(seed, i)``.
"""

from __future__ import annotations

import ast
import collections
import contextlib
import inspect
import multiprocessing
import multiprocessing.context
import os
import sys
import threading
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_grasp.grippers import GripperSpec
from drake_grasp.poses import validate_poses
from drake_grasp.processes import process_pool
from drake_grasp.protocols import ContactScene
from drake_grasp.ray_session import ray_session
from drake_grasp.scene.scene_builder import ObjectBody
from drake_grasp.simulation.lift_protocol import (
    REASON_INITIAL_PENETRATION,
    DisturbanceConfig,
    LiftConfig,
    LiftResult,
)
from drake_grasp.simulation.lift_simulator import LiftSimulator

# Most pairs per task: large enough that sending the object to a worker is negligible next to the
# episodes (0.2-1 s each); a batch is cut into at least TASKS_PER_WORKER tasks per worker so that
# the load stays balanced when episodes end early (a batch of 16 pairs or fewer on 2 workers
# goes one pair per task: the last task then keeps one process busy for one episode at most).
MAX_CHUNK_SIZE = 8
TASKS_PER_WORKER = 8


@dataclass(frozen=True)
class LiftTask:
    """One chunk of lift episodes, a picklable value for a worker process.

    Attributes:
        obj: the object's ``ObjectBody`` (mesh, mass properties, friction; a worker unpickles
            it without importing trimesh).
        grippers: the (left, right) gripper specs.
        config: the lift protocol.
        X_WG: (K, 2, 4, 4) the chunk's grasp pairs, in W.
        indices: (K,) the pairs' indices in the whole batch (they seed the shake axes and the
            disturbances).
        seed: the batch's seed.
        record_forces: whether to record the pads' contact forces.
        masses: (K,) kg, the load of each pair (``LoadConfig``).
    """

    obj: ObjectBody
    grippers: tuple[GripperSpec, GripperSpec]
    config: LiftConfig
    X_WG: np.ndarray
    indices: np.ndarray
    seed: int
    record_forces: bool
    masses: np.ndarray | None = None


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
    disturbances = None
    if task.config.disturbance is not None:
        disturbances = disturbance_directions(task.config.disturbance, task.seed, task.indices)
    return simulator.simulate(
        task.X_WG,
        shake_axes_W=axes,
        record_forces=task.record_forces,
        masses=task.masses,
        disturbances_W=disturbances,
    )


def disturbance_directions(
    disturbance: DisturbanceConfig, seed: int, indices: np.ndarray
) -> np.ndarray:
    """(K, P, 2, 3) unit force directions and torque axes in W of the P pulses of each episode.

    Uniform on the sphere, drawn from ``(seed, index, 1)`` (a stream apart from the shake axis
    of ``(seed, index)``), unless the config fixes them.
    """
    out = np.zeros((len(indices), disturbance.pulses, 2, 3))
    for k, index in enumerate(indices):
        rng = np.random.default_rng([int(seed), int(index), 1])
        out[k] = rng.normal(size=(disturbance.pulses, 2, 3))
    for j, fixed in enumerate((disturbance.force_direction, disturbance.torque_axis)):
        if fixed is not None:
            out[:, :, j] = np.asarray(fixed, dtype=float)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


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
    capacity: np.ndarray | None = None,
) -> LiftResult:
    """Lifts the scene's object with each dual-arm grasp pair and reports which ones hold.

    Protocol (``LiftConfig``): the grippers start open at the grasp poses; with the object
    weightless the fingers close with the grip force and settle; gravity acts; both grippers
    lift the object 0.10 m and hold it 1 s (then optional disturbances and shake). A pair
    succeeds when all four pads still touch the object and it moved relative to the grippers by
    less than the translation and rotation tolerances.

    Parallelism: without ``executor`` and ``ray_address``, a batch of more than
    ``IN_PROCESS_PAIRS`` pairs runs on ``workers`` processes, this one included (it simulates
    while the others start). Works from any main module: a script without an
    ``if __name__ == "__main__":`` guard, or code piped to ``python -``, gets forked workers
    (spawned ones would re-run it), or, where fork does not exist, runs in this process with a
    warning. For many calls, keep one ``lift_worker_pool`` open and pass it as ``executor``.

    Args:
        scene: the ``GraspScene`` of the object and the (left, right) grippers; its exact
            contact query flags the pairs that start in collision. The simulation builds its
            own diagram (without the scene's query-only closing regions).
        X_WG: (N, 2, 4, 4) or (2, 4, 4) poses of the left and right gripper frames G in W.
        config: the lift protocol; ``LiftConfig()`` by default.
        workers: processes; None for one per core, 1 to run in this process.
        seed: seeds the per-episode randomness (shake axes, disturbances); same seed, same
            results.
        record_forces: also return each pad's contact force on the object over time.
        executor: an executor with ``map(fn, iterable)`` to use instead of a local process
            pool (one kept open across calls saves the workers' start-up and diagram builds).
        ray_address: run the tasks as Ray tasks, as the data set pipeline does ("local" starts
            a cluster of ``workers`` CPUs; "auto" or "ray://host:port" joins one). Ray's worker
            processes persist, so each builds its diagrams once.
        chunk_size: pairs per task; by default at most 8, and small enough for 8 tasks per
            worker.
        capacity: (N,) kg, each pair's capacity (the largest mass it holds), computed by the
            caller (e.g. with the force-closure solver); needed when ``config.load.mode`` is
            "capacity", unused otherwise.

    Returns:
        A ``LiftResult`` with one entry per pair, in order.

    Raises:
        ValueError: ``X_WG`` has the wrong shape or is not a set of rigid poses, or the load
            mode needs a ``capacity`` that is missing or malformed.
    """
    config = config or LiftConfig()
    X_WG = validate_poses(X_WG, "X_WG", trailing_shape=(2, 4, 4))
    masses = None
    if config.load.mode != "object":
        masses = config.load.masses(float(scene.obj.mass), len(X_WG), capacity)
    contacts = scene.contacts(X_WG)
    colliding = contacts.object_collision.any(axis=1) | contacts.gripper_collision
    to_simulate = np.flatnonzero(~colliding)
    workers = (os.cpu_count() or 1) if workers is None else max(int(workers), 1)
    if chunk_size is None:
        chunk_size = int(
            np.clip(np.ceil(len(to_simulate) / (TASKS_PER_WORKER * workers)), 1, MAX_CHUNK_SIZE)
        )
    body = ObjectBody.of(scene.obj)
    tasks = [
        LiftTask(
            obj=body,
            grippers=tuple(scene.grippers),
            config=config,
            X_WG=X_WG[chunk],
            indices=chunk,
            seed=int(seed),
            record_forces=record_forces,
            masses=None if masses is None else masses[chunk],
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


# Batches of at most this many pairs run in this process: starting a worker (importing Drake,
# about 1.5 s) costs more than the two episodes it would take over.
IN_PROCESS_PAIRS = 2


def _run_tasks(tasks: list[LiftTask], *, workers: int, executor) -> list[LiftResult]:
    if not tasks:
        return []
    if executor is not None:
        return list(executor.map(run_lift_task, tasks))
    pairs = sum(len(task.indices) for task in tasks)
    if workers == 1 or len(tasks) == 1 or pairs <= IN_PROCESS_PAIRS:
        return [run_lift_task(task) for task in tasks]
    context = pool_context()
    if context is None:
        return [run_lift_task(task) for task in tasks]
    pool_workers = min(workers, len(tasks)) - 1
    with process_pool(pool_workers, context=context) as pool:
        return _run_shared(tasks, pool, pool_workers)


def _run_shared(tasks: list[LiftTask], pool, pool_workers: int) -> list[LiftResult]:
    """Runs the tasks on the pool and in this process together, in any order, results in order.

    ``pool_workers`` feeder threads each keep one task in flight in the pool, taking tasks from
    the front of the queue; this process takes them from the back, so it works while the pool's
    processes start and no one waits for a queue that another could drain.
    """
    results: list[LiftResult | None] = [None] * len(tasks)
    queue = collections.deque(range(len(tasks)))
    lock = threading.Lock()
    errors: list[BaseException] = []

    def take(front: bool) -> int | None:
        with lock:
            if not queue or errors:
                return None
            return queue.popleft() if front else queue.pop()

    def feed() -> None:
        try:
            while (i := take(front=True)) is not None:
                results[i] = pool.submit(run_lift_task, tasks[i]).result()
        except BaseException as error:  # re-raised in the caller's thread below
            with lock:
                errors.append(error)

    feeders = [threading.Thread(target=feed, daemon=True) for _ in range(pool_workers)]
    for feeder in feeders:
        feeder.start()
    try:
        while (i := take(front=False)) is not None:
            results[i] = run_lift_task(tasks[i])
    except BaseException as error:
        with lock:
            errors.append(error)
            queue.clear()
    for feeder in feeders:
        feeder.join()
    if errors:
        raise errors[0]
    return results


def pool_context() -> multiprocessing.context.BaseContext | None:
    """The multiprocessing context for lift workers started from this process, or None.

    "spawn" where it is safe (Drake is not fork-safe once it has started threads; fork copies
    only the calling thread, and a lock another thread held stays locked in the child): spawned
    workers re-run the main script without its ``if __name__ == "__main__":`` block. From a main
    module where that re-run would start the lift again (a script calling ``simulate_lift``
    outside such a guard) or is impossible (code piped to ``python -``): "fork" where the
    platform has it, else None (run in this process), with a one-line warning either way.
    """
    if main_module_is_spawn_safe():
        return multiprocessing.get_context("spawn")
    if "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    warnings.warn(
        "simulate_lift: the main module cannot be re-imported by worker processes (no "
        '`if __name__ == "__main__":` guard, or stdin), so the lifts run in this process; '
        "put the call under such a guard to use every core",
        RuntimeWarning,
        stacklevel=4,
    )
    return None


def main_module_is_spawn_safe() -> bool:
    """Whether spawned worker processes can re-import the main module without re-running us.

    Spawn re-runs the main script's top level in each worker (under the name ``__mp_main__``).
    That is safe when the main module has no file to re-run (an interactive session, ``python
    -c``), or when this call is not made from the main module's top level outside an
    ``if __name__ == "__main__":`` block (the caller's line is looked up in the script's syntax
    tree). It is unsafe when the main module's file does not exist (``python -`` reads stdin).
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or path is None:
        return True
    if not os.path.isfile(path):
        return False
    frame = inspect.currentframe()
    while frame is not None and not (
        frame.f_globals is main.__dict__ and frame.f_code.co_name == "<module>"
    ):
        frame = frame.f_back
    if frame is None:  # not called while the main module runs its top level
        return True
    return _under_main_guard(path, frame.f_lineno)


def _under_main_guard(path: str, line: int) -> bool:
    """Whether ``line`` of the script ``path`` is inside ``if __name__ == "__main__":``."""
    try:
        tree = ast.parse(Path(path).read_text(), filename=path)
    except (OSError, SyntaxError, ValueError):
        return False
    for node in tree.body:
        if isinstance(node, ast.If) and _is_main_test(node.test):
            body_start, body_end = node.body[0].lineno, node.body[-1].end_lineno or node.lineno
            if body_start <= line <= body_end:
                return True
    return False


def _is_main_test(test: ast.expr) -> bool:
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1):
        return False
    if not isinstance(test.ops[0], ast.Eq):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s.id for s in sides if isinstance(s, ast.Name)]
    constants = [s.value for s in sides if isinstance(s, ast.Constant)]
    return names == ["__name__"] and constants == ["__main__"]


@contextlib.contextmanager
def lift_worker_pool(workers: int | None = None):
    """A process pool to pass as ``simulate_lift(..., executor=pool)`` over many calls.

    Its workers stay alive between calls and keep their cached diagrams (one per object mesh,
    friction, gripper pair and protocol), so a loop over objects or batches pays the workers'
    start-up once. Its start method is ``pool_context()``'s: safe from any main module.

    Args:
        workers: processes; None for one per core.

    Yields:
        The pool, or None for a single worker or a main module that workers cannot re-import
        where fork does not exist (``simulate_lift`` then runs in this process).
    """
    workers = (os.cpu_count() or 1) if workers is None else max(int(workers), 1)
    context = pool_context() if workers > 1 else None
    if context is None:
        yield None
        return
    # Workers that stop at once on Ctrl-C or an error and exit when this process dies
    # (drake_grasp.processes).
    with process_pool(workers, context=context) as pool:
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
