"""Contact-query throughput of GraspScene and the cost of building a scene.

Prints, in one run and on the same grasp pairs of each object:
- the time to build a GraspScene (median of several builds);
- pairs/s of ``scene.contacts`` called once per pair ("single") and once for all pairs
  ("batched"), both on one scene built once;
- pairs/s of the naive reference that builds a scene for every pair, and the ratios;
- with ``--compare-band BAND`` (m), batched pairs/s of the pressed-patch contacts (the default)
  and of a fixed band on the same pairs, alternated ``--rounds`` times, with the ratio of the
  medians (issue 23: the pressed depth against the 0.1 mm band).

Usage: python benchmarks/bench_contacts.py [--objects bucket chair tyre] [--pairs 400]
       python benchmarks/bench_contacts.py --compare-band 1e-4 [--rounds 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import drake_grasp as dg
from drake_grasp.sampling import antipodal_candidate_poses


def sample_pairs(obj, grippers, num_pairs: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    singles = [
        antipodal_candidate_poses(obj.mesh, g, num_surface_points=num_pairs, seed=seed + arm)
        for arm, g in enumerate(grippers)
    ]
    picks = [rng.integers(0, len(s), num_pairs) for s in singles]
    return np.stack([singles[0][picks[0]], singles[1][picks[1]]], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["bucket", "chair", "tyre", "table"])
    parser.add_argument("--pairs", type=int, default=400)
    parser.add_argument("--builds", type=int, default=5)
    parser.add_argument("--rebuild-pairs", type=int, default=10)
    parser.add_argument("--compare-band", type=float, default=None, help="m")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    grippers = (dg.load_gripper("panda_hand"), dg.load_gripper("robotiq_2f85"))
    if args.compare_band is not None:
        compare_band(args, grippers)
        return
    print(
        f"{'object':8s} {'faces':>6s} {'build s':>8s} {'single/s':>9s} {'batched/s':>10s} "
        f"{'rebuild/s':>10s} {'batched/single':>15s} {'batched/rebuild':>16s} {'graspable':>9s}"
    )
    for name in args.objects:
        obj = dg.load_object(name, seed=0)
        X_WG = sample_pairs(obj, grippers, args.pairs, seed=0)
        build_times = []
        for _ in range(args.builds):
            start = time.perf_counter()
            scene = dg.GraspScene(obj, grippers=grippers)
            build_times.append(time.perf_counter() - start)
        scene.contacts(X_WG[:5])  # warm up

        start = time.perf_counter()
        for pair in X_WG:
            scene.contacts(pair)
        single_rate = len(X_WG) / (time.perf_counter() - start)

        start = time.perf_counter()
        contacts = scene.contacts(X_WG)
        batched_rate = len(X_WG) / (time.perf_counter() - start)

        start = time.perf_counter()
        for pair in X_WG[: args.rebuild_pairs]:
            dg.GraspScene(obj, grippers=grippers).contacts(pair)
        rebuild_rate = args.rebuild_pairs / (time.perf_counter() - start)

        print(
            f"{name:8s} {len(obj.mesh.faces):6d} {statistics.median(build_times):8.3f} "
            f"{single_rate:9.0f} {batched_rate:10.0f} {rebuild_rate:10.1f} "
            f"{batched_rate / single_rate:15.2f} {batched_rate / rebuild_rate:16.1f} "
            f"{contacts.graspable.mean():9.2f}"
        )


def compare_band(args, grippers) -> None:
    """Batched pairs/s of the pressed patch and of a fixed band, alternated on the same pairs."""
    print(
        f"{'object':8s} {'pressed/s':>10s} {'band/s':>10s} {'pressed/band':>13s} {'graspable':>9s}"
    )
    for name in args.objects:
        obj = dg.load_object(name, seed=0)
        X_WG = sample_pairs(obj, grippers, args.pairs, seed=0)
        scenes = {
            "pressed": dg.GraspScene(obj, grippers=grippers),
            "band": dg.GraspScene(
                obj, grippers=grippers, config=dg.SceneConfig(contact_band=args.compare_band)
            ),
        }
        rates: dict[str, list[float]] = {key: [] for key in scenes}
        for scene in scenes.values():
            scene.contacts(X_WG[:5])  # warm up
        for _ in range(args.rounds):
            for key, scene in scenes.items():
                start = time.perf_counter()
                contacts = scene.contacts(X_WG)
                rates[key].append(len(X_WG) / (time.perf_counter() - start))
        pressed, band = statistics.median(rates["pressed"]), statistics.median(rates["band"])
        print(
            f"{name:8s} {pressed:10.0f} {band:10.0f} {pressed / band:13.2f} "
            f"{contacts.graspable.mean():9.2f}"
        )


if __name__ == "__main__":
    main()
