"""Benchmark: the quality metrics of a build's kept pairs, reference path vs the fast one.

For each object, builds the kept pairs as ``drake-grasp build`` does (500 single grasps, the
default pairing and labelling, the `physical` preset: up to 2000 passing and 2000 failed
pairs), then times in this one process, on the same pairs, in one run:

* the robust margin of the passing pairs (the build computes it for those only): the one
  program with all 12 directions per pair (`_reference_margins`, before) against
  ``robust_margin`` (per-direction programs with certified skipping, after);
* the Ferrari-Canny epsilon of all kept pairs (4-edge cones, the build's setting): Qhull's hull
  of the exact wrenches per pair (`_epsilon_qhull`, before) against ``ferrari_canny`` (a joggled
  hull made exact, after);

and prints pairs/s of both, the ratio, and the largest difference of the values. On a shared
machine the ratios are what to compare (both paths run back to back on the same pairs).

Usage: PYTHONPATH=. .venv/bin/python benchmarks/bench_qualities.py [--objects chair tray]
           [--singles 500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import drake_grasp as dg
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline import BuildConfig
from drake_grasp.pipeline.labelling import label_pairs
from drake_grasp.sampling import sample_single_grasps
from drake_grasp.stability import (
    AXIS_DISTURBANCES,
    ferrari_canny,
    grasp_matrix,
    resolve_physics,
    robust_margin,
)
from drake_grasp.stability.grasp_matrix import grasp_matrix_rank
from drake_grasp.stability.metrics import _epsilon_qhull, primitive_wrenches
from drake_grasp.stability.robust_margin import _reference_margins


def kept_pairs(name: str, singles: int):
    """The kept pairs of one object's build, without their qualities."""
    config = BuildConfig()
    config.sampling.num_grasps = singles
    config.labels.metrics = []
    obj = dg.load_object(name, seed=0)
    grippers = tuple(dg.load_gripper(g) for g in config.grippers)
    scene = dg.GraspScene(obj, grippers, config=config.scene)
    physics = resolve_physics(obj, config.labels.preset, grippers=grippers)
    left = sample_single_grasps(scene, arm=0, config=config.sampling, seed=1)
    pairs = candidate_pairs(left.X_WG, left.X_WG, grippers, same_set=True, config=config.pairing)
    labelled = label_pairs(
        left, left, pairs.index, obj, grippers, config=config.labels, physics=physics, seed=2
    )
    return labelled, physics, config.labels.ferrari_canny_cone_edges


def timed(fn, *args, **kwargs):
    start = time.perf_counter()
    value = fn(*args, **kwargs)
    return value, time.perf_counter() - start


def reference_margins(G: np.ndarray, physics) -> np.ndarray:
    """Before: one program with all 12 directions per pair (0 for rank-deficient pairs)."""
    out = np.zeros(len(G))
    full = grasp_matrix_rank(G) == 6
    out[full] = _reference_margins(G[full], AXIS_DISTURBANCES, physics, solver="clarabel")
    return out


def bench_object(name: str, singles: int) -> None:
    pairs, physics, edges = kept_pairs(name, singles)
    stable = np.flatnonzero(pairs.stable)
    p, n = pairs.p_WC[stable], pairs.n_WC[stable]
    G = grasp_matrix(p, physics.solver_normals(n), physics.p_WCm)
    old, t_old = timed(reference_margins, G, physics)
    new, t_new = timed(robust_margin, p, n, None, physics=physics, length_scale=1.0)
    report(name, "robust_margin", len(p), t_old, t_new, np.abs(new - old).max())
    w = primitive_wrenches(
        pairs.p_WC, pairs.n_WC, physics.p_WCm, mu=physics.mu, num_cone_edges=edges
    )
    old, t_old = timed(lambda: np.array([_epsilon_qhull(points) for points in w]))
    new, t_new = timed(
        ferrari_canny, pairs.p_WC, pairs.n_WC, physics.p_WCm, mu=physics.mu, num_cone_edges=edges
    )
    report(name, "ferrari_canny", len(w), t_old, t_new, np.abs(new - old).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", nargs="+", default=["chair"], help="library objects")
    parser.add_argument("--singles", type=int, default=500, help="single grasps per object")
    args = parser.parse_args()
    print(
        f"{'object':8s} {'metric':14s} {'pairs':>6s} {'before /s':>10s} {'after /s':>10s} "
        f"{'ratio':>6s} {'max |diff|':>11s}"
    )
    for name in args.objects:
        bench_object(name, args.singles)


def report(name: str, metric: str, count: int, t_old: float, t_new: float, diff: float) -> None:
    print(
        f"{name:8s} {metric:14s} {count:6d} {count / t_old:10.0f} {count / t_new:10.0f} "
        f"{t_old / t_new:6.2f} {diff:11.1e}"
    )


if __name__ == "__main__":
    main()
