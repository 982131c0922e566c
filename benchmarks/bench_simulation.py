"""Lift simulation: throughput, real-time factor, agreement of fast settings with the reference.

Samples collision-free dual-arm pairs on library objects (antipodal candidates of each gripper
that close on the object, paired at random, grasp centres more than 0.1 m apart as in DG16M, kept
when the scene finds the pair graspable), then, in one run:

- simulates them with the default ``LiftConfig`` on 1 worker and on ``--workers`` workers:
  pair-episodes per second (the pool's start-up included and excluded) and the real-time factor
  (simulated seconds per wall-clock second, per worker);
- with ``--agreement``, simulates the same pairs with the careful reference
  (``reference_lift_config``, 1 ms steps) and prints the share of identical outcomes (success)
  and identical reasons, with the outcome mix.

With ``--dataset DIR`` the pairs are instead a seeded random subset of the saved pairs (passing
and failing) of each data set file in DIR, as ``drake-grasp build`` wrote them, simulated with the
object and grippers the file names.

Usage: python benchmarks/bench_simulation.py [--objects ... | --dataset DIR]
       [--pairs-per-object 10] [--workers 2] [--agreement] [--json OUT]
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
import multiprocessing
import time

import numpy as np

import drake_grasp as dg
from drake_grasp.sampling import antipodal_candidate_poses
from drake_grasp.simulation import LiftConfig, reference_lift_config, simulate_lift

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
    """(scene, X_WG) for a seeded subset of the saved pairs of each data set file in folder."""
    from pathlib import Path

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=DEFAULT_OBJECTS)
    parser.add_argument("--dataset", help="folder of data set files to draw the pairs from")
    parser.add_argument("--pairs-per-object", type=int, default=10)
    parser.add_argument("--grippers", nargs=2, default=["panda_hand", "robotiq_2f85"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--time-step", type=float, default=None, help="fast setting to test, s")
    parser.add_argument("--agreement", action="store_true", help="also run the 1 ms reference")
    parser.add_argument(
        "--also-time-steps",
        nargs="*",
        type=float,
        default=[],
        help="with --agreement: more fast time steps (s) to compare with the same reference",
    )
    parser.add_argument("--skip-single", action="store_true", help="skip the 1-worker timing")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="write the figures and outcomes as JSON")
    args = parser.parse_args()

    config = LiftConfig()
    if args.time_step is not None:
        config = config.with_time_step(args.time_step)
    grippers = tuple(dg.load_gripper(g) for g in args.grippers)
    if args.dataset:
        sources = dataset_scenes_and_pairs(args.dataset, args.pairs_per_object, args.seed)
    else:
        sources = (
            (name, scene, sample_graspable_pairs(scene, args.pairs_per_object, args.seed))
            for name in args.objects
            for scene in [dg.GraspScene(dg.load_object(name, seed=args.seed), grippers=grippers)]
        )
    scenes, pairs = [], []
    for name, scene, X_WG in sources:
        print(f"{name:10s} {scene.obj.mass:6.2f} kg  {len(X_WG)} pairs", flush=True)
        scenes.append(scene)
        pairs.append(X_WG)
    total = sum(len(p) for p in pairs)
    print(
        f"{total} pairs; time step {config.plant.time_step * 1e3:g} ms, episode "
        f"{config.end_time:.2f} s simulated (reasons end some episodes early)"
    )

    def run(cfg, workers, executor=None):
        start = time.perf_counter()
        results = [
            simulate_lift(s, p, config=cfg, workers=workers, seed=args.seed, executor=executor)
            for s, p in zip(scenes, pairs, strict=True)
            if len(p)
        ]
        wall = time.perf_counter() - start
        return dg.LiftResult.concatenate(results), wall

    figures = {"pairs": total, "time_step": config.plant.time_step, "workers": args.workers}
    if not args.skip_single:
        fast, wall_1 = run(config, 1)
        simulated = float(fast.end_time.sum())
        figures.update(
            episodes_per_s_1_worker=total / wall_1,
            real_time_factor_1_worker=simulated / wall_1,
            median_simulated_s=float(np.median(fast.end_time)),
        )
        print(
            f"1 worker : {total / wall_1:6.2f} pair-episodes/s, real-time factor "
            f"{simulated / wall_1:5.2f} (simulated {simulated:.0f} s in {wall_1:.0f} s)"
        )
    start = time.perf_counter()
    pool = concurrent.futures.ProcessPoolExecutor(
        args.workers, mp_context=multiprocessing.get_context("spawn")
    )
    list(pool.map(_warm_up, range(args.workers)))
    figures["pool_start_s"] = time.perf_counter() - start
    print(f"pool of {args.workers} started in {figures['pool_start_s']:.1f} s")
    fast_n, wall_n = run(config, args.workers, executor=pool)
    simulated = float(fast_n.end_time.sum())
    figures.update(
        episodes_per_s_n_workers=total / wall_n,
        real_time_factor_per_worker=simulated / wall_n / args.workers,
        outcomes=dict(collections.Counter(fast_n.reason.tolist())),
    )
    print(
        f"{args.workers} workers: {total / wall_n:6.2f} pair-episodes/s (one pool, start-up "
        f"excluded, diagrams built in it), real-time factor per worker "
        f"{simulated / wall_n / args.workers:5.2f}"
    )
    if not args.skip_single:
        same = np.array_equal(fast.reason, fast_n.reason) and np.array_equal(
            fast.displacement, fast_n.displacement, equal_nan=True
        )
        figures["identical_across_worker_counts"] = bool(same)
        print(f"results identical with 1 and {args.workers} workers: {same}")
    print("outcomes:", dict(collections.Counter(fast_n.reason.tolist())))

    figures["reason"] = fast_n.reason.tolist()
    figures["displacement"] = fast_n.displacement.tolist()
    if args.agreement:
        reference_config = reference_lift_config(config)
        reference, wall_r = run(reference_config, args.workers, executor=pool)
        figures.update(
            reference_time_step=reference_config.plant.time_step,
            reference_episodes_per_s=total / wall_r,
            reference_outcomes=dict(collections.Counter(reference.reason.tolist())),
            reference_reason=reference.reason.tolist(),
            reference_displacement=reference.displacement.tolist(),
        )
        print(
            f"reference {reference_config.plant.time_step * 1e3:g} ms: "
            f"{total / wall_r:.2f} pair-episodes/s; outcomes {figures['reference_outcomes']}"
        )
        figures["agreement"] = {}
        candidates = [(config.plant.time_step, fast_n, wall_n)]
        for time_step in args.also_time_steps:
            other, wall_o = run(config.with_time_step(time_step), args.workers, executor=pool)
            candidates.append((time_step, other, wall_o))
        for time_step, fast_k, wall_k in candidates:
            figures["agreement"][str(time_step)] = _agreement(fast_k, reference, total / wall_k)
            _print_agreement(time_step, fast_k, reference, total / wall_k)
    pool.shutdown()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=2)


if __name__ == "__main__":
    main()
