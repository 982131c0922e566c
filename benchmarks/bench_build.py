"""End-to-end build time of library objects (sampling, pairing, labelling, writing).

Runs ``drake-grasp build`` in-process on N library objects (categories x seeds, files
``<name>_s<seed>.h5``) with the given workers, and prints per-object stage timings, the wall time
per object (the goal: under 30 s with both cores of a 2-core machine), and the share of pairs
labelled by the batched solver.

With ``--sampling-ablation NAME ...`` it instead times single-arm sampling on those objects
with and without the one-sided collision prefilter, and the exact approach check as one swept
query against DG16M's 11 back-off queries, and prints the ratios.

Usage: python benchmarks/bench_build.py [--count 20] [--singles 500] [--workers 2] [--out DIR]
       python benchmarks/bench_build.py --sampling-ablation chair shelf tray
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import drake_grasp as dg
from drake_grasp.objects import library_names
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.sampling import SamplingConfig, antipodal_candidates, sample_single_grasps
from drake_grasp.scene import SceneConfig


def benchmark_jobs(count: int, out: Path):
    names = library_names()
    jobs = []
    seed = 0
    while len(jobs) < count:
        jobs += library_jobs(names[: count - len(jobs)], [seed], out)
        seed += 1
    return jobs


def sampling_ablation(names: list[str], singles: int) -> None:
    """Prints sampling time with and without the prefilter, and swept vs stepwise queries."""
    print(
        f"{'object':10s} {'prefilter (s)':>14s} {'none (s)':>9s} {'ratio':>6s} "
        f"{'queries':>8s} {'queries':>8s}"
    )
    ratios = []
    for name in names:
        obj = dg.load_object(name, seed=0)
        g = dg.load_gripper("panda_hand")
        scene = dg.GraspScene(obj, (g, g), config=SceneConfig(approach_sweep=0.05))
        times, queries = [], []
        for points in (20000, 0):
            start = time.perf_counter()
            s = sample_single_grasps(
                scene, config=SamplingConfig(num_grasps=singles, prefilter_points=points)
            )
            times.append(time.perf_counter() - start)
            queries.append(s.num_queries)
        ratios.append(times[1] / times[0])
        print(
            f"{name:10s} {times[0]:14.2f} {times[1]:9.2f} {ratios[-1]:6.1f} "
            f"{queries[0]:8d} {queries[1]:8d}"
        )
    print(f"median speed-up of the prefilter: {statistics.median(ratios):.1f}x")
    # One swept query per candidate against DG16M's 11 back-off queries.
    obj = dg.load_object(names[0], seed=0)
    g = dg.load_gripper("panda_hand")
    X_WG = antipodal_candidates(obj.mesh, g, num_surface_points=100, seed=0).X_WG[:200]
    swept = dg.GraspScene(obj, (g, g), config=SceneConfig(approach_sweep=0.05))
    plain = dg.GraspScene(obj, (g, g))
    start = time.perf_counter()
    swept.single_contacts(X_WG)
    t_swept = time.perf_counter() - start
    start = time.perf_counter()
    for step in np.arange(0.0, 0.05 + 1e-9, 0.005):
        Y = X_WG.copy()
        Y[:, :3, 3] -= step * Y[:, :3, 2]
        plain.single_contacts(Y)
    t_steps = time.perf_counter() - start
    print(
        f"approach check on {len(X_WG)} candidates of {names[0]}: swept {t_swept:.2f} s, "
        f"11 steps {t_steps:.2f} s, ratio {t_steps / t_swept:.1f}x"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--singles", type=int, default=500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--preset", default="physical")
    parser.add_argument("--out", default=None)
    parser.add_argument("--sampling-ablation", nargs="+", default=None, metavar="NAME")
    args = parser.parse_args()
    if args.sampling_ablation:
        sampling_ablation(args.sampling_ablation, args.singles)
        return
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_build_"))
    config = BuildConfig(
        sampling=SamplingConfig(num_grasps=args.singles),
        labels=LabelConfig(preset=args.preset),
    )
    jobs = benchmark_jobs(args.count, out)
    start = time.perf_counter()
    results = run_jobs(jobs, config, workers=args.workers)
    wall = time.perf_counter() - start
    stages = ("load", "sampling", "pairing", "labelling", "writing")
    print(
        f"{'object':14s} {'status':7s} {'pairs':>7s} {'pass':>6s} "
        + " ".join(f"{s:>9s}" for s in stages)
        + f" {'total':>7s}"
    )
    for r in results:
        frac = r.num_passing / r.num_pairs if r.num_pairs else 0.0
        print(
            f"{r.name:14s} {r.status:7s} {r.num_pairs:7d} {frac:6.1%} "
            + " ".join(f"{r.timings.get(s, 0.0):9.1f}" for s in stages)
            + f" {r.seconds:7.1f}"
        )
        if r.status == "failed":
            print(f"    reason: {r.reason}")
    done = [r for r in results if r.status == "done"]
    pairs = sum(r.num_pairs for r in done)
    batched = sum(r.method_counts.get("batched", 0) for r in done)
    rank_filter = sum(r.method_counts.get("rank_filter", 0) for r in done)
    reference = sum(r.method_counts.get("mathematicalprogram", 0) for r in done)
    print(f"objects {len(results)}, done {len(done)}, failed {len(results) - len(done)}")
    print(
        f"wall time {wall:.1f} s with {args.workers} workers: {wall / len(results):.1f} s per "
        f"object (goal < 30 s)"
    )
    print(
        f"median job time {statistics.median(r.seconds for r in results):.1f} s per object per "
        "worker"
    )
    for s in stages:
        print(f"  median {s:10s} {statistics.median(r.timings.get(s, 0.0) for r in done):6.2f} s")
    print(
        f"pairs labelled {pairs}: batched {batched / pairs:.2%}, rank filter "
        f"{rank_filter / pairs:.2%}, MathematicalProgram {reference / pairs:.3%}"
    )
    print(f"files in {out}")


if __name__ == "__main__":
    main()
