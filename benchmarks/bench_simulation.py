"""Lift simulation: throughput before and after the speed-ups, and agreement with the reference.

Samples collision-free dual-arm pairs on library objects (antipodal candidates of each gripper
that close on the object, paired at random, grasp centres more than 0.1 m apart as in DG16M, kept
when the scene finds the pair graspable), or, with ``--dataset DIR``, takes a seeded random subset
of the saved pairs (passing and failing) of each data set file in DIR, as ``drake-grasp build``
wrote them. Then, in one run, before and after (and their ratio):

- cold: one ``simulate_lift(scene, X_WG)`` call on ``--cold-pairs`` pairs of the first object,
  each in a fresh process (``cold_lift_call.py``, a script that imports only ``drake_grasp`` at
  its top, as a user's would), pool start-up and diagram builds included; ``--cold-repeats``
  runs of each, interleaved, medians reported. Before: ``before_lift_config`` (no early
  stops, sampled output ports) on a freshly opened ``lift_worker_pool`` of ``--workers``
  processes (the caller waits), as ``simulate_lift`` ran before. After: the default call
  (``LiftConfig()``: slips stop once decided, held episodes once settled, output ports not
  sampled; the caller simulates while ``--workers - 1`` spawned workers start). The workers'
  lean imports are the code's, so they serve both;
- warm: all pairs of all objects on one kept-open pool of ``--workers`` processes, start-up
  excluded, before (``before_lift_config``) and after (default);
- with ``--agreement``: the same pairs with the careful reference (``reference_lift_config``,
  1 ms steps, every episode run to its end or drop), and the share of identical outcomes
  (success) and reasons of before and after.

Usage: python benchmarks/bench_simulation.py [--objects ... | --dataset DIR]
       [--pairs-per-object 10] [--cold-pairs 12] [--cold-repeats 3] [--workers 2] [--agreement]
       [--json OUT]
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import contextlib
import dataclasses
import json
import multiprocessing
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import drake_grasp as dg
from drake_grasp.sampling import antipodal_candidate_poses
from drake_grasp.simulation import (
    LiftConfig,
    reference_lift_config,
    simulate_lift,
)

DEFAULT_OBJECTS = [
    "bucket",
    "tray",
    "saucepan",
    "crate",
    "monitor",
    "chair",
    "bar",
    "suitcase",
    "tyre",
    "table",
    "stool",
    "guitar",
]
MIN_CENTRE_DISTANCE = 0.1  # m, DG16M's pruning of pairs whose grasp centres are too close


def sample_graspable_pairs(scene, num_pairs: int, seed: int) -> np.ndarray:
    """(M <= num_pairs, 2, 4, 4) collision-free pairs that close on the object."""
    rng = np.random.default_rng(seed)
    singles = []
    for arm, gripper in enumerate(scene.grippers):
        candidates = antipodal_candidate_poses(
            scene.obj.mesh, gripper, num_surface_points=300, seed=seed + arm
        )
        contacts = scene.single_contacts(candidates, arm=arm)
        ok = contacts.found[:, arm] & ~contacts.object_collision[:, arm]
        singles.append(candidates[ok])
    if min(len(s) for s in singles) == 0:
        return np.zeros((0, 2, 4, 4))
    tcp = [g.tcp_offset for g in scene.grippers]
    pairs = []
    for _ in range(20 * num_pairs):
        if len(pairs) == num_pairs:
            break
        left = singles[0][rng.integers(len(singles[0]))]
        right = singles[1][rng.integers(len(singles[1]))]
        c_left = left[:3, 3] + tcp[0] * left[:3, 2]
        c_right = right[:3, 3] + tcp[1] * right[:3, 2]
        if np.linalg.norm(c_left - c_right) <= MIN_CENTRE_DISTANCE:
            continue
        pair = np.stack([left, right])
        if scene.contacts(pair).graspable[0]:
            pairs.append(pair)
    return np.array(pairs).reshape(-1, 2, 4, 4)


def dataset_scenes_and_pairs(folder: str, pairs_per_object: int, seed: int):
    """(name, scene, X_WG): a seeded subset of the saved pairs of each data set file in folder."""
    from drake_grasp.evaluation.sources import load_source

    rng = np.random.default_rng(seed)
    for path in sorted(Path(folder).glob("*.h5")):
        source = load_source(path)
        X_WG = source.data.X_WG
        picks = rng.choice(len(X_WG), size=min(pairs_per_object, len(X_WG)), replace=False)
        scene = dg.GraspScene(source.obj, grippers=source.gripper_names)
        yield path.stem, scene, X_WG[np.sort(picks)]


def _agreement(fast, reference, rate: float) -> dict:
    return {
        "episodes_per_s": rate,
        "identical_success": float(np.mean(reference.success == fast.success)),
        "identical_reason": float(np.mean(reference.reason == fast.reason)),
        "outcomes": dict(collections.Counter(fast.reason.tolist())),
        "disagreements": [
            (int(i), fast.reason[i], reference.reason[i])
            for i in np.flatnonzero(reference.reason != fast.reason)
        ],
    }


def _print_agreement(time_step: float, fast, reference, rate: float) -> None:
    same_success = np.mean(reference.success == fast.success)
    same_reason = np.mean(reference.reason == fast.reason)
    print(
        f"{time_step * 1e3:g} ms vs reference: identical success {100 * same_success:.1f}%, "
        f"identical reason {100 * same_reason:.1f}% of {len(fast)} pairs "
        f"({rate:.2f} pair-episodes/s)"
    )
    for i in np.flatnonzero(reference.reason != fast.reason):
        print(
            f"  pair {i}: fast {fast.reason[i]} (d {fast.displacement[i] * 1e3:.1f} mm, "
            f"rot {fast.rotation[i] * 1e3:.0f} mrad) vs reference {reference.reason[i]} "
            f"(d {reference.displacement[i] * 1e3:.1f} mm, "
            f"rot {reference.rotation[i] * 1e3:.0f} mrad)"
        )


def _warm_up(_: int) -> None:
    import drake_grasp.simulation  # noqa: F401  (imports Drake in the worker)


def _cpu_seconds(pool=None) -> float:
    """CPU seconds used so far by this process, its reaped children and ``pool``'s workers.

    Other jobs share the machine, so wall-clock rates swing with their load; CPU seconds per
    pair-episode do not (Linux: the live workers' /proc/PID/stat).
    """
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    total = own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
    for pid in getattr(pool, "_processes", None) or {}:
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _ratio_line(label: str, before: tuple, after: tuple, pairs: int) -> str:
    """before, after: (wall s, CPU s) of ``pairs`` pair-episodes."""
    return (
        f"{label}: before {pairs / before[0]:6.2f}, after {pairs / after[0]:6.2f} "
        f"pair-episodes/s (x{before[0] / after[0]:.2f}); CPU per pair-episode "
        f"{before[1] / pairs:.2f} s -> {after[1] / pairs:.2f} s (x{before[1] / after[1]:.2f})"
    )


def before_lift_config(config: LiftConfig) -> LiftConfig:
    """The path before the speed-ups: no early stops, sampled output ports (same trajectory)."""
    config = dataclasses.replace(config, stop_on_slip=False, stop_when_settled=False)
    return config.with_plant(use_sampled_output_ports=True)


def cold_calls(name: str, scene, X_WG: np.ndarray, args) -> dict:
    """Before and after cold calls, each in a fresh process (``cold_lift_call.py``), interleaved.

    The object is the data set file's (``--dataset``) or the library's; the poses go through a
    temporary .npy file.
    """
    script = Path(__file__).with_name("cold_lift_call.py")
    runs = {"before": [], "after": []}
    reasons = {}
    with tempfile.TemporaryDirectory() as folder:
        poses = Path(folder) / "poses.npy"
        np.save(poses, X_WG)
        if args.dataset:
            where = ["--source", str(Path(args.dataset) / f"{name}.h5")]
        else:
            where = ["--library", name, "--object-seed", str(args.seed), "--grippers"]
            where += [g.name for g in scene.grippers]
        for _ in range(args.cold_repeats):
            for case in ("before", "after"):
                command = [sys.executable, str(script), str(poses), *where]
                command += ["--workers", str(args.workers), "--seed", str(args.seed)]
                command += ["--before"] if case == "before" else []
                output = subprocess.run(command, check=True, capture_output=True, text=True)
                record = json.loads(output.stdout.strip().splitlines()[-1])
                runs[case].append((record["wall_s"], record["cpu_s"]))
                reasons[case] = np.array(record["reason"], dtype=object)

    def median(case: str) -> tuple[float, float]:
        return tuple(statistics.median(run[k] for run in runs[case]) for k in (0, 1))

    return {
        "object": name,
        "pairs": len(X_WG),
        "repeats": args.cold_repeats,
        "before_wall_cpu_s": median("before"),
        "after_wall_cpu_s": median("after"),
        "before_runs_wall_cpu_s": runs["before"],
        "after_runs_wall_cpu_s": runs["after"],
        "before_episodes_per_s": len(X_WG) / median("before")[0],
        "after_episodes_per_s": len(X_WG) / median("after")[0],
        "identical_success": float(
            np.mean((reasons["before"] == "held") == (reasons["after"] == "held"))
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=DEFAULT_OBJECTS)
    parser.add_argument("--dataset", help="folder of data set files to draw the pairs from")
    parser.add_argument("--pairs-per-object", type=int, default=10)
    parser.add_argument("--cold-pairs", type=int, default=12, help="pairs of the cold call")
    parser.add_argument("--cold-repeats", type=int, default=3, help="fresh processes per case")
    parser.add_argument("--grippers", nargs=2, default=["panda_hand", "robotiq_2f85"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--agreement", action="store_true", help="also run the 1 ms reference")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="write the figures and outcomes as JSON")
    args = parser.parse_args()

    after_config = LiftConfig()
    before_config = before_lift_config(after_config)
    grippers = tuple(dg.load_gripper(g) for g in args.grippers)
    if args.dataset:
        sources = dataset_scenes_and_pairs(
            args.dataset, max(args.pairs_per_object, args.cold_pairs), args.seed
        )
    else:
        sources = (
            (
                name,
                scene,
                sample_graspable_pairs(
                    scene, max(args.pairs_per_object, args.cold_pairs), args.seed
                ),
            )
            for name in args.objects
            for scene in [dg.GraspScene(dg.load_object(name, seed=args.seed), grippers=grippers)]
        )
    scenes, pairs, cold = [], [], None
    for name, scene, X_WG in sources:
        if cold is None and len(X_WG) >= args.cold_pairs:
            cold = (name, scene, X_WG[: args.cold_pairs])
        X_WG = X_WG[: args.pairs_per_object]
        print(f"{name:10s} {scene.obj.mass:6.2f} kg  {len(X_WG)} pairs", flush=True)
        scenes.append(scene)
        pairs.append(X_WG)
    total = sum(len(p) for p in pairs)
    print(
        f"{total} pairs; time step {after_config.plant.time_step * 1e3:g} ms, episode "
        f"{after_config.end_time:.2f} s simulated (reasons end some episodes early)"
    )
    figures = {"pairs": total, "time_step": after_config.plant.time_step, "workers": args.workers}

    if cold is not None:
        name, scene, X_WG = cold
        figures["cold"] = cold_calls(name, scene, X_WG, args)
        c = figures["cold"]
        print(
            _ratio_line(
                f"cold call in a fresh process, {len(X_WG)} pairs of {name} (median of "
                f"{args.cold_repeats})",
                c["before_wall_cpu_s"],
                c["after_wall_cpu_s"],
                len(X_WG),
            )
            + f"; identical success {100 * c['identical_success']:.0f}%"
        )
        print(
            "  after, every run: "
            + ", ".join(f"{len(X_WG) / wall:.2f}" for wall, _ in c["after_runs_wall_cpu_s"])
            + " pair-episodes/s"
        )

    def run(cfg, executor):
        start, cpu = time.perf_counter(), _cpu_seconds(executor)
        results = [
            simulate_lift(s, p, config=cfg, seed=args.seed, executor=executor)
            for s, p in zip(scenes, pairs, strict=True)
            if len(p)
        ]
        cost = (time.perf_counter() - start, _cpu_seconds(executor) - cpu)
        return dg.LiftResult.concatenate(results), cost

    start = time.perf_counter()
    pool = concurrent.futures.ProcessPoolExecutor(
        args.workers, mp_context=multiprocessing.get_context("spawn")
    )
    list(pool.map(_warm_up, range(args.workers)))
    figures["pool_start_s"] = time.perf_counter() - start
    print(f"pool of {args.workers} started in {figures['pool_start_s']:.1f} s")
    before, cost_before = run(before_config, pool)
    after, cost_after = run(after_config, pool)
    wall_before, wall_after = cost_before[0], cost_after[0]
    figures["warm"] = {
        "before_wall_cpu_s": cost_before,
        "after_wall_cpu_s": cost_after,
        "before_episodes_per_s": total / wall_before,
        "after_episodes_per_s": total / wall_after,
        "before_simulated_s": float(before.end_time.sum()),
        "after_simulated_s": float(after.end_time.sum()),
        "identical_success": float(np.mean(before.success == after.success)),
        "identical_reason": float(np.mean(before.reason == after.reason)),
    }
    print(
        _ratio_line(
            f"kept-open pool of {args.workers}, {total} pairs", cost_before, cost_after, total
        )
        + f"; simulated {figures['warm']['before_simulated_s']:.0f} s -> "
        f"{figures['warm']['after_simulated_s']:.0f} s"
    )
    print(
        f"after vs before: identical success {100 * figures['warm']['identical_success']:.1f}%,"
        f" identical reason {100 * figures['warm']['identical_reason']:.1f}%"
    )
    print("outcomes after:", dict(collections.Counter(after.reason.tolist())))
    figures["reason"] = after.reason.tolist()
    figures["displacement"] = after.displacement.tolist()
    if args.agreement:
        reference_config = reference_lift_config(after_config)
        reference, (wall_r, _) = run(reference_config, pool)
        figures.update(
            reference_time_step=reference_config.plant.time_step,
            reference_episodes_per_s=total / wall_r,
            reference_outcomes=dict(collections.Counter(reference.reason.tolist())),
            reference_reason=reference.reason.tolist(),
            agreement={
                "before": _agreement(before, reference, total / wall_before),
                "after": _agreement(after, reference, total / wall_after),
            },
        )
        print(
            f"reference {reference_config.plant.time_step * 1e3:g} ms: "
            f"{total / wall_r:.2f} pair-episodes/s; outcomes {figures['reference_outcomes']}"
        )
        for label, result, wall in (("before", before, wall_before), ("after", after, wall_after)):
            print(f"{label}: ", end="")
            _print_agreement(after_config.plant.time_step, result, reference, total / wall)
    pool.shutdown()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=2)


if __name__ == "__main__":
    main()
