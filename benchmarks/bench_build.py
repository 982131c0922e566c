"""End-to-end build time of library objects (sampling, pairing, labelling, writing).

Runs the build (``run_jobs``, as ``drake-grasp build`` does) on N library objects (categories x
seeds, files ``<name>_s<seed>.h5``) with the given workers, once per residual mode on the same
objects in one run:

* ``all`` (before): every candidate pair solved with exact residuals;
* ``kept`` (after, the default): every candidate labelled labels-only, then the kept pairs
  solved exactly (``LabelConfig.residuals``).

It prints per-object stage timings, the wall time per object of each mode (the goal: at most
8 s per object with both cores of the 2-core machine, 500 singles, 2 workers), the ratio, the
share of pairs labelled by the batched solver, and asserts that both modes wrote the same labels
and kept pairs (and the same residuals and forces, to rounding).

With ``--sampling-ablation NAME ...`` it instead times single-arm sampling on those objects
with and without the one-sided collision prefilter, and the exact approach check as one swept
query against DG16M's 11 back-off queries, and prints the ratios.

Usage: python benchmarks/bench_build.py [--count 20] [--singles 500] [--workers 2] [--out DIR]
           [--modes all kept]
       python benchmarks/bench_build.py --sampling-ablation chair shelf tray
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

import drake_grasp as dg
from drake_grasp.objects import library_names
from drake_grasp.pipeline import RESIDUAL_MODES, BuildConfig, LabelConfig, library_jobs, run_jobs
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


STAGES = ("load", "sampling", "pairing", "patches", "labelling", "exact", "qualities", "writing")


def print_results(mode: str, results, wall: float, workers: int) -> None:
    """The per-object table and the medians of one mode."""
    print(f"\n== residuals={mode!r} ==")
    print(
        f"{'object':14s} {'status':7s} {'pairs':>7s} {'pass':>6s} "
        + " ".join(f"{s[:9]:>9s}" for s in STAGES)
        + f" {'total':>7s}"
    )
    for r in results:
        frac = r.num_passing / r.num_pairs if r.num_pairs else 0.0
        print(
            f"{r.name:14s} {r.status:7s} {r.num_pairs:7d} {frac:6.1%} "
            + " ".join(f"{r.timings.get(s, 0.0):9.2f}" for s in STAGES)
            + f" {r.seconds:7.1f}"
        )
        if r.status == "failed":
            print(f"    reason: {r.reason}")
        for warning in r.warnings:
            print(f"    warning: {warning}")
    done = [r for r in results if r.status == "done"]
    print(f"objects {len(results)}, done {len(done)}, failed {len(results) - len(done)}")
    print(f"wall time {wall:.1f} s with {workers} workers: {wall / len(results):.2f} s per object")
    if not done:
        return
    print(
        f"median job time {statistics.median(r.seconds for r in done):.2f} s per object per worker"
    )
    for s in STAGES:
        print(f"  median {s:10s} {statistics.median(r.timings.get(s, 0.0) for r in done):6.2f} s")
    pairs = sum(r.num_pairs for r in done)
    paths = {
        k: sum(r.method_counts.get(k, 0) for r in done)
        for k in ("batched", "rank_filter", "mathematicalprogram")
    }
    print(
        f"pairs labelled {pairs}: batched {paths['batched'] / pairs:.2%}, rank filter "
        f"{paths['rank_filter'] / pairs:.2%}, MathematicalProgram "
        f"{paths['mathematicalprogram'] / pairs:.3%}"
    )


def _read(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        return {
            k: f["grasps"][k][()] for k in f["grasps"] if isinstance(f["grasps"][k], h5py.Dataset)
        }


def compare_files(folders: dict[str, Path], names: list[str]) -> None:
    """Asserts that every mode wrote the same labels and kept pairs; prints the largest gaps."""
    first, *others = folders
    worst = {"loss_values": 0.0, "contact_forces": 0.0}
    differing = 0
    for name in names:
        a = _read(folders[first] / f"{name}.h5")
        for mode in others:
            b = _read(folders[mode] / f"{name}.h5")
            for key in (
                "grasps",
                "contact_points",
                "contact_normals",
                "fc_passing_indices",
                "fc_failed_indices",
            ):
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name} {key} ({mode})")
            for key in worst:
                gap = np.abs(a[key] - b[key])
                worst[key] = max(worst[key], float(np.nanmax(gap, initial=0.0)))
                assert np.array_equal(np.isnan(a[key]), np.isnan(b[key])), (name, key)
            differing += int(np.sum(a["loss_values"] != b["loss_values"]))
    assert worst["loss_values"] <= 1e-9 and worst["contact_forces"] <= 1e-6, worst
    print(
        f"\nidentical labels, kept pairs and contacts in {len(names)} files of modes "
        f"{list(folders)}; loss_values differ on {differing} kept pairs, by at most "
        f"{worst['loss_values']:.1e} N; contact forces by at most {worst['contact_forces']:.1e} N"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--singles", type=int, default=500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--preset", default="physical")
    parser.add_argument("--modes", nargs="+", default=["all", "kept"], choices=RESIDUAL_MODES)
    parser.add_argument("--out", default=None)
    parser.add_argument("--sampling-ablation", nargs="+", default=None, metavar="NAME")
    args = parser.parse_args()
    if args.sampling_ablation:
        sampling_ablation(args.sampling_ablation, args.singles)
        return
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_build_"))
    walls, folders, names = {}, {}, None
    for mode in args.modes:
        config = BuildConfig(
            sampling=SamplingConfig(num_grasps=args.singles),
            labels=LabelConfig(preset=args.preset, residuals=mode),
        )
        folders[mode] = out / mode
        jobs = benchmark_jobs(args.count, folders[mode])
        start = time.perf_counter()
        results = run_jobs(jobs, config, workers=args.workers)
        walls[mode] = time.perf_counter() - start
        print_results(mode, results, walls[mode], args.workers)
        done = {r.name for r in results if r.status == "done"}
        names = done if names is None else names & done
    if len(folders) > 1:
        compare_files(folders, sorted(names))
        base = args.modes[0]
        for mode in args.modes[1:]:
            print(
                f"wall per object: {base} {walls[base] / args.count:.2f} s, {mode} "
                f"{walls[mode] / args.count:.2f} s: {walls[base] / walls[mode]:.2f}x "
                "(goal: at most 8 s per object at 500 singles, 2 workers)"
            )
    print(f"files in {out}")


if __name__ == "__main__":
    main()
