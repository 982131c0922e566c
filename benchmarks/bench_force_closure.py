"""Benchmark: force-closure labels per second, batched vs MathematicalProgram vs released DG16M.

On the same pairs (antipodal grasps sampled on every library object, paired at random, the
`dg16m` preset, ||f|| <= 60 N; ``--preset physical`` for the normal bound f_n <= 70 N with each
object's mass and mu), in one run:

1. the batched certified solver through ``force_closure(method="batched")`` (grasp matrices,
   rank filter, certificates and any MathematicalProgram fallback included), in this process and
   with two worker processes, with exact residuals (the default) and labels only
   (``exact_residuals=False``);
2. the MathematicalProgram path, ``force_closure(method="mathematicalprogram")``: one reused
   program, Clarabel, one pair at a time;
3. the released DG16M formulation: a CVXPY re-implementation written here from the paper and
   the released code's description (problem rebuilt per pair, grasp map and rank check per
   pair, four 3-vector variables, ||f_i|| <= 60 N, SOC(mu f_n, f_t), objective the residual
   norm, Clarabel, stable when loss < 1e-5), on the first `--cvxpy-pairs` of the same pairs;

then label agreement between the paths, which stage certified the batched labels (the
interior-point iterations it took, and the MathematicalProgram fallback), and the peak memory of
one million pairs (measured in a fresh process). Rates are given per wall second and per CPU
second (this process and its workers): on a shared machine the CPU figure is the one to compare,
and twice the 1-process CPU rate estimates two quiet cores. Batched timings are medians of
``--repeats`` runs. Run from the repository root::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_force_closure.py
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from types import SimpleNamespace

import numpy as np

from drake_grasp.stability import (
    force_closure,
    grasp_matrix,
    resolve_physics,
    solve_force_closure_batched,
)
from drake_grasp.stability.grasp_matrix import grasp_matrix_rank
from drake_grasp.testing import sample_library_pairs


def sample_pairs(num_pairs: int, seed: int):
    """Returns (p_WC, n_WC, object index, objects), pairs from every library object."""
    groups = sample_library_pairs(num_pairs, seed=seed)
    objects = [obj for obj, _, _ in groups]
    p = np.concatenate([g[1] for g in groups])
    n = np.concatenate([g[2] for g in groups])
    which = np.concatenate([np.full(len(g[1]), k) for k, g in enumerate(groups)])
    return p, n, which, objects


FIELDS = ("residual", "rank", "stable", "status", "method")
PRESETS = {
    "dg16m": {"preset": "dg16m"},  # ||f|| <= 60 N, 6 kg, g = 10
    "physical": {"preset": "physical", "f_max": 70.0},  # f_n <= 70 N, the object's mass, mu
}


def _label_object(job):
    p, n, obj, kwargs = job
    fc = force_closure(p, n, SimpleNamespace(**obj), **kwargs)
    return {name: getattr(fc, name) for name in FIELDS}


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished child processes (the pool's workers)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def timed_median(repeats: int, *args, **kwargs):
    """label_all `repeats` times; returns (fields, median wall s, median CPU s)."""
    runs = [label_all(*args, **kwargs) for _ in range(repeats)]
    return (
        runs[-1][0],
        float(np.median([r[1] for r in runs])),
        float(np.median([r[2] for r in runs])),
    )


def stage_counts(p, n, which, objects, exact_residuals: bool, preset: dict) -> dict[str, float]:
    """Which stage certified the batched labels: interior-point iterations used, fallback."""
    iterations, certified = [], []
    for k, obj in enumerate(objects):
        physics = resolve_physics(obj, **preset)
        G = grasp_matrix(p[which == k], n[which == k], np.asarray(obj.com))
        G = G[grasp_matrix_rank(G) == 6]
        solution = solve_force_closure_batched(
            G,
            physics.w_ext,
            mu=physics.mu,
            f_max=physics.f_max,
            threshold=physics.threshold,
            force_bound=physics.force_bound,
            gap_atol=1e-7 if exact_residuals else np.inf,
        )
        iterations.append(solution.iterations)
        certified.append(solution.certified)
    iterations, certified = np.concatenate(iterations), np.concatenate(certified)
    return {
        "pairs": len(iterations),
        "mean_iterations": float(iterations.mean()),
        "within_1": float(np.mean(certified & (iterations <= 1))),
        "within_2": float(np.mean(certified & (iterations <= 2))),
        "within_4": float(np.mean(certified & (iterations <= 4))),
        "ipm": float(np.mean(certified)),
        "fallback": float(np.mean(~certified)),
    }


def _fields(obj) -> dict:
    """What force_closure reads of an object, as plain values (cheap to send to a worker)."""
    return {"com": np.asarray(obj.com), "mass": float(obj.mass), "friction": float(obj.friction)}


def label_all(p, n, which, objects, *, processes: int = 1, **kwargs):
    """Runs force_closure object by object (each has its own centre of mass), optionally with a
    process pool over the objects as the data set pipeline does.

    Returns:
        (fields of the concatenated results, wall seconds, CPU seconds of this process and of
        its worker processes).
    """
    jobs = [(p[which == k], n[which == k], _fields(o), kwargs) for k, o in enumerate(objects)]
    wall, cpu = time.perf_counter(), _cpu_seconds()
    if processes > 1:
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
            parts = list(pool.map(_label_object, jobs))
    else:
        parts = [_label_object(job) for job in jobs]
    wall, cpu = time.perf_counter() - wall, _cpu_seconds() - cpu
    fields = {name: np.concatenate([part[name] for part in parts]) for name in FIELDS}
    return fields, wall, cpu


# --- The released DG16M formulation, re-implemented in CVXPY for comparison -----------------


def dg16m_grasp_map(p_CmC: np.ndarray, n_C: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per-pair grasp map as the released code builds it: a contact frame with z along the
    inward normal and x from a random helper vector, the adjoint [R 0; [p]x R R], times B."""
    blocks = []
    for p, n in zip(p_CmC, n_C, strict=True):
        z = n / np.linalg.norm(n)
        x = np.cross(rng.random(3), z)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        blocks.append(np.vstack([R, skew @ R]))
    return np.hstack(blocks)


def dg16m_cvxpy_label(p_CmC, n_C, *, mu, f_max, weight, threshold, objective, rng):
    """Returns (loss, stable) for one pair, rebuilding the CVXPY problem as DG16M does."""
    import cvxpy as cp

    G = dg16m_grasp_map(p_CmC, n_C, rng)
    if np.linalg.matrix_rank(G) != 6:
        return 1000.0, False
    forces = [cp.Variable(3) for _ in range(4)]
    constraints = [cp.norm(f) <= f_max for f in forces]
    constraints += [cp.SOC(mu * f[2], f[0:2]) for f in forces]
    w_ext = np.array([0.0, 0.0, -weight, 0.0, 0.0, 0.0])
    residual = sum(G[:, 3 * i : 3 * i + 3] @ f for i, f in enumerate(forces)) + w_ext
    loss = cp.norm(residual) if objective == "norm" else cp.sum_squares(residual)
    problem = cp.Problem(cp.Minimize(loss), constraints)
    problem.solve(solver=cp.CLARABEL)
    return float(problem.value), bool(problem.value < threshold)


def run_cvxpy(p, n, which, objects, objective: str):
    physics = resolve_physics(objects[0], "dg16m")
    rng = np.random.default_rng(0)
    loss = np.empty(len(p))
    stable = np.empty(len(p), dtype=bool)
    for k in range(len(p)):
        com = np.asarray(objects[which[k]].com)
        loss[k], stable[k] = dg16m_cvxpy_label(
            p[k] - com,
            n[k],
            mu=physics.mu,
            f_max=60.0,
            weight=physics.mass * physics.gravity,
            threshold=physics.threshold,
            objective=objective,
            rng=rng,
        )
    return loss, stable


# --- Peak memory of a million pairs, in a fresh process --------------------------------------


def memory_run(num_pairs: int, seed: int) -> dict[str, float]:
    base = 20_000
    p, n, which, objects = sample_pairs(base, seed)
    k = which == 0  # one object: tile its pairs up to num_pairs
    reps = -(-num_pairs // int(k.sum()))
    p_all = np.tile(p[k], (reps, 1, 1))[:num_pairs]
    n_all = np.tile(n[k], (reps, 1, 1))[:num_pairs]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start = time.perf_counter()
    fc = force_closure(p_all, n_all, objects[0], preset="dg16m", chunk_size=65536)
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "pairs": int(len(fc)),
        "seconds": seconds,
        "pairs_per_s": len(fc) / seconds,
        "peak_rss_mib": peak,
        "rss_before_mib": before,
        "inputs_mib": (p_all.nbytes + n_all.nbytes) / 2**20,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pairs", type=int, default=100_000, help="pairs for batched and MP")
    parser.add_argument("--cvxpy-pairs", type=int, default=400, help="pairs for DG16M CVXPY")
    parser.add_argument("--memory-pairs", type=int, default=1_000_000, help="0 to skip")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="batched runs (median)")
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="dg16m",
        help="physics of the batched and MathematicalProgram paths (the CVXPY rows are DG16M's)",
    )
    parser.add_argument("--memory-run", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_run:
        print(json.dumps(memory_run(args.memory_run, args.seed)))
        return

    p, n, which, objects = sample_pairs(args.pairs, args.seed)
    preset = PRESETS[args.preset]
    print(
        f"{len(p)} pairs on {len(objects)} objects ({preset}), {os.cpu_count()} CPUs, "
        f"load average before {os.getloadavg()[0]:.1f}"
    )

    rates = {}
    results = {}
    for exact in (True, False):
        for processes in (1, 2):
            results[exact, processes], wall, cpu = timed_median(
                args.repeats,
                p,
                n,
                which,
                objects,
                processes=processes,
                method="batched",
                exact_residuals=exact,
                **preset,
            )
            rates[exact, processes] = (len(p) / wall, len(p) / cpu)
    batched, labels_only = results[True, 1], results[False, 1]
    batched_rate, batched_cpu_rate = rates[True, 1]
    batched2_rate = rates[True, 2][0]
    reference, wall, cpu = label_all(p, n, which, objects, method="mathematicalprogram", **preset)
    mp_rate, mp_cpu_rate = len(p) / wall, len(p) / cpu

    m = min(args.cvxpy_pairs, len(p))
    rows = np.random.default_rng(1).choice(len(p), m, replace=False)
    wall, cpu = time.perf_counter(), time.process_time()
    cvx_loss, cvx_stable = run_cvxpy(p[rows], n[rows], which[rows], objects, "norm")
    cvxpy_rate, cvxpy_cpu_rate = m / (time.perf_counter() - wall), m / (time.process_time() - cpu)
    _, cvx_sq_stable = run_cvxpy(p[rows], n[rows], which[rows], objects, "squared")

    agree = batched["status"] == reference["status"]
    agree_labels = labels_only["status"] == reference["status"]
    stages = {exact: stage_counts(p, n, which, objects, exact, preset) for exact in (True, False)}
    solved = reference["status"] != "rank_deficient"
    diff = np.abs(batched["residual"] - reference["residual"])[solved]
    fallback = int((batched["method"] == "mathematicalprogram").sum())
    print(f"load average after the timed runs {os.getloadavg()[0]:.1f}")
    print()
    print(f"{'path':62s} {'pairs/s':>9s} {'per CPU s':>10s} {'/ MP CPU':>9s}")
    rows_out = [
        ("batched, exact residuals, 1 process", *rates[True, 1]),
        ("batched, exact residuals, 2 worker processes over objects", *rates[True, 2]),
        ("batched, labels only (exact_residuals=False), 1 process", *rates[False, 1]),
        ("batched, labels only, 2 worker processes over objects", *rates[False, 2]),
        ("MathematicalProgram + Clarabel, reused program", mp_rate, mp_cpu_rate),
        ("DG16M formulation, CVXPY + Clarabel, rebuilt per pair", cvxpy_rate, cvxpy_cpu_rate),
    ]
    for name, rate, cpu_rate in rows_out:
        print(f"{name:62s} {rate:9.1f} {cpu_rate:10.1f} {cpu_rate / mp_cpu_rate:8.1f}x")
    print(
        "two quiet cores, estimated as 2 x the 1-process CPU rate: "
        f"{2 * rates[True, 1][1]:.0f} pairs/s exact, {2 * rates[False, 1][1]:.0f} labels only"
    )
    print()
    print(
        f"batched / MathematicalProgram (wall): {batched_rate / mp_rate:7.1f}x (1 process), "
        f"{batched2_rate / mp_rate:7.1f}x (2 processes); labels only "
        f"{rates[False, 1][0] / mp_rate:.1f}x, {rates[False, 2][0] / mp_rate:.1f}x"
    )
    goal_rate = rates[False, 2][0]
    print(
        f"goal (issue 3), labels only with 2 workers: {goal_rate:,.0f} pairs/s "
        f"({'meets' if goal_rate >= 100_000 else 'misses'} 100,000), "
        f"{goal_rate / mp_rate:.1f}x the reused MathematicalProgram "
        f"({'meets' if goal_rate > 40 * mp_rate else 'misses'} 40x), load average now "
        f"{os.getloadavg()[0]:.1f}"
    )
    print(
        f"batched / DG16M CVXPY:         {batched_rate / cvxpy_rate:7.0f}x (1 process), "
        f"{batched2_rate / cvxpy_rate:7.0f}x (2 processes)"
    )
    print(f"MathematicalProgram / CVXPY:   {mp_rate / cvxpy_rate:7.1f}x")
    print(
        f"per CPU second: batched / MP {batched_cpu_rate / mp_cpu_rate:.1f}x, "
        f"batched / CVXPY {batched_cpu_rate / cvxpy_cpu_rate:.0f}x "
        "(CPU time is less disturbed by other processes on a shared machine)"
    )
    print()
    print(
        f"labels, batched vs MathematicalProgram: {agree.sum()} / {len(p)} agree "
        f"({fallback} pairs answered by the fallback); stable {int(reference['stable'].sum())}, "
        f"rank-deficient {int((~solved).sum())}"
    )
    print(
        f"labels only vs MathematicalProgram: {agree_labels.sum()} / {len(p)} agree "
        f"({int((labels_only['method'] == 'mathematicalprogram').sum())} by the fallback)"
    )
    for exact, st in stages.items():
        print(
            f"stages ({'exact residuals' if exact else 'labels only'}, {st['pairs']} full-rank "
            f"pairs): certified within 1 / 2 / 4 interior-point iterations "
            f"{st['within_1']:.1%} / {st['within_2']:.1%} / {st['within_4']:.1%}, by the "
            f"interior-point method {st['ipm']:.3%} (mean {st['mean_iterations']:.2f} "
            f"iterations), fallback {st['fallback']:.3%}; no cheap pre-pass (see RESULTS)"
        )
    print(
        f"residual |batched - MP|: max {diff.max():.2e} N, max relative "
        f"{np.max(diff / np.maximum(reference['residual'][solved], 1.0)):.2e}"
    )
    if args.preset != "dg16m":
        print("(the CVXPY rows solve DG16M's physics, the MP path --preset; labels may differ)")
    print(
        f"labels, DG16M CVXPY (norm, loss < 1e-5) vs MP: "
        f"{int((cvx_stable == reference['stable'][rows]).sum())} / {m} agree"
    )
    print(
        f"labels, DG16M CVXPY (squared norm, loss < 1e-5) vs MP: "
        f"{int((cvx_sq_stable == reference['stable'][rows]).sum())} / {m} agree"
    )

    if args.memory_pairs:
        command = [sys.executable, __file__, "--memory-run", str(args.memory_pairs)]
        result = json.loads(
            subprocess.run(command, capture_output=True, text=True, check=True).stdout
        )
        print()
        print(
            f"memory: {result['pairs']} pairs in chunks of 65,536, peak RSS "
            f"{result['peak_rss_mib']:.0f} MiB (before the call "
            f"{result['rss_before_mib']:.0f} MiB, inputs {result['inputs_mib']:.0f} MiB), "
            f"{result['pairs_per_s']:.0f} pairs/s"
        )


if __name__ == "__main__":
    main()
