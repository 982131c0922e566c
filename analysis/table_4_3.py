"""Thesis Table 4.3 on library objects: force-closure pass rate (FCE) of three pairings.

From the same single-arm grasps of each object (antipodal sampling, collision-free along the
approach), three ways of forming dual-arm pairs are labelled by the same force-closure test:

* random pairs: two singles drawn uniformly at random;
* farthest pairs: the pairs whose fingertip centres are farthest apart (CGDF's heuristic);
* force-closure selected (DG16M): the candidate pairs (distance > 0.1, no gripper-gripper
  collision) that pass the test, re-labelled: 100 % by construction.

FCE counts a pair as passing when it is in force closure and its grippers do not collide with
each other. GSR (``--gsr-pairs K``, off by default) lifts a seeded random subset of K pairs of
each method with ``drake_grasp.simulate_lift`` (default ``LiftConfig``: close, lift 0.10 m, hold
1 s); a pair succeeds when the object is still held and moved less than the tolerances. The
simulation takes the object's own mass and friction and the grippers' grip force, whatever the
stability preset.

Usage: python analysis/table_4_3.py [--objects bucket chair ...] [--singles 200] [--pairs 2000]
       [--preset physical] [--gsr-pairs 30] [--workers 2] [--out analysis/table_4_3.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NamedTuple

import numpy as np

import drake_grasp as dg
from drake_grasp.pairing import candidate_pairs, farthest_pairs, grippers_collide, random_pairs
from drake_grasp.pipeline.labelling import pair_contacts
from drake_grasp.sampling import SamplingConfig, sample_single_grasps
from drake_grasp.scene import SceneConfig
from drake_grasp.stability import force_closure

METHODS = ("random", "farthest", "fc_selected")


class PairingScore(NamedTuple):
    """The scores of one pairing method on one object (rates in [0, 1], NaN where undefined).

    Attributes:
        fce: force-closure pass rate (in force closure, grippers not colliding).
        collision: gripper-gripper collision rate.
        gsr: lift-simulation success rate of the simulated subset (NaN when not simulated).
        gsr_total: number of pairs simulated.
    """

    fce: float
    collision: float
    gsr: float = float("nan")
    gsr_total: int = 0


def gsr(scene, singles, index: np.ndarray, *, workers: int | None, seed: int) -> float:
    """Lift success rate of pairs ``index`` (K, 2) of one set of singles; NaN when K is 0."""
    if len(index) == 0:
        return float("nan")
    X_WG = np.stack([singles.X_WG[index[:, 0]], singles.X_WG[index[:, 1]]], axis=1)
    return float(np.mean(dg.simulate_lift(scene, X_WG, workers=workers, seed=seed).success))


def fce(singles, index: np.ndarray, obj, grippers, preset: str) -> tuple[float, float]:
    """(FCE, gripper-collision rate) of pairs ``index`` of one set of singles."""
    if len(index) == 0:
        return float("nan"), float("nan")
    p_WC, n_WC = pair_contacts(singles, singles, index)
    stable = force_closure(p_WC, n_WC, obj, preset=preset, grippers=grippers).stable
    collide = grippers_collide(singles.X_WG[index[:, 0]], singles.X_WG[index[:, 1]], grippers)
    return float(np.mean(stable & ~collide)), float(np.mean(collide))


def compare_pairings(
    name: str,
    *,
    object_seed: int = 0,
    singles: int = 200,
    pairs: int = 2000,
    preset: str = "physical",
    gripper: str = "panda_hand",
    seed: int = 0,
    gsr_pairs: int = 0,
    workers: int | None = None,
) -> dict[str, PairingScore]:
    """FCE, collision rate and (with ``gsr_pairs`` > 0) GSR of each pairing method on one object.

    Args:
        name: library object name.
        object_seed: seed of the object's dimensions.
        singles: single-arm grasps sampled.
        pairs: most pairs per method.
        preset: force-closure preset ("physical" or "dg16m").
        gripper: gripper of both arms.
        seed: seed of sampling, pairing and the GSR subsets.
        gsr_pairs: pairs per method lifted in simulation (a seeded random subset); 0: no GSR.
        workers: simulation worker processes (None: one per core).
    """
    obj = dg.load_object(name, seed=object_seed)
    g = dg.load_gripper(gripper)
    grippers = (g, g)
    scene = dg.GraspScene(obj, grippers, config=SceneConfig(approach_sweep=0.05))
    s = sample_single_grasps(scene, config=SamplingConfig(num_grasps=singles), seed=seed)
    candidates = candidate_pairs(s.X_WG, s.X_WG, grippers, same_set=True).index
    p_WC, n_WC = pair_contacts(s, s, candidates)
    passing = candidates[force_closure(p_WC, n_WC, obj, preset=preset, grippers=grippers).stable]
    passing = passing[np.random.default_rng(seed).permutation(len(passing))[:pairs]]
    index = {
        "random": random_pairs(len(s), len(s), pairs, same_set=True, seed=seed),
        "farthest": farthest_pairs(s.X_WG, s.X_WG, grippers, pairs, same_set=True),
        "fc_selected": passing,
    }
    scores = {}
    # The lift test flags pairs that start in collision with the scene's exact query: a scene
    # without the approach sweep (the sweep is a sampling-time check, not a starting overlap).
    lift_scene = dg.GraspScene(obj, grippers) if gsr_pairs > 0 else None
    for m in METHODS:
        rate, collide = fce(s, index[m], obj, grippers, preset)
        if gsr_pairs <= 0:
            scores[m] = PairingScore(rate, collide)
            continue
        rng = np.random.default_rng([seed, METHODS.index(m)])
        subset = index[m][rng.permutation(len(index[m]))[:gsr_pairs]]
        success = gsr(lift_scene, s, subset, workers=workers, seed=seed)
        scores[m] = PairingScore(rate, collide, success, len(subset))
    return scores


def format_table(rows: dict[str, dict[str, PairingScore]], args: argparse.Namespace) -> str:
    """The Markdown table of ``rows`` (object -> method -> score)."""
    with_gsr = args.gsr_pairs > 0
    header = (
        f"Table 4.3 on library objects (preset {args.preset}, {args.singles} singles, up to "
        f"{args.pairs} pairs per method and object). FCE % (gripper-gripper collision %)"
    )
    if with_gsr:
        header += (
            f"; GSR %: lift simulation of a seeded random subset of up to {args.gsr_pairs} pairs "
            "per method and object (simulate_lift, default LiftConfig)"
        )
    lines = [header + ".", ""]
    names = ["random pairs", "farthest pairs", "force-closure selected (DG16M)"]
    if with_gsr:
        lines.append("| object | " + " | ".join(f"{n} FCE | {n} GSR" for n in names) + " |")
        lines.append("|---" * 7 + "|")
    else:
        lines.append("| object | " + " | ".join(names) + " |")
        lines.append("|---|---|---|---|")
    for name, r in rows.items():
        cells = []
        for m in METHODS:
            cells.append(f"{100 * r[m].fce:.1f} ({100 * r[m].collision:.1f})")
            if with_gsr:
                cells.append(f"{100 * r[m].gsr:.1f} (n={r[m].gsr_total})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    cells = []
    for m in METHODS:
        cells.append(f"**{100 * np.nanmean([r[m].fce for r in rows.values()]):.1f}**")
        if with_gsr:
            cells.append(f"**{100 * pooled_gsr(rows, m):.1f}**")
    lines.append("| **mean** | " + " | ".join(cells) + " |")
    lines.append("")
    if with_gsr:
        lines.append(
            "FCE mean: unweighted over objects (NaN objects skipped); GSR mean: pooled over the "
            "simulated pairs of all objects."
        )
        lines.append("")
    lines.append(
        "Thesis Table 4.3 (DG16M objects, Isaac Gym): random 16.33, farthest 26.16, "
        "DG16M 100.0 (FCE %); GSR random 23.66, farthest 38.45, DG16M 76.33 (%)."
    )
    return "\n".join(lines)


def pooled_gsr(rows: dict[str, dict[str, PairingScore]], method: str) -> float:
    """GSR of ``method`` pooled over the simulated pairs of all objects; NaN when none."""
    held = sum(r[method].gsr * r[method].gsr_total for r in rows.values() if r[method].gsr_total)
    total = sum(r[method].gsr_total for r in rows.values())
    return held / total if total else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--objects",
        nargs="+",
        default=["bucket", "chair", "table", "crate", "stool", "suitcase", "shelf", "tray"],
    )
    parser.add_argument("--singles", type=int, default=200)
    parser.add_argument("--pairs", type=int, default=2000)
    parser.add_argument("--preset", default="physical")
    parser.add_argument("--gsr-pairs", type=int, default=0, help="pairs simulated per method")
    parser.add_argument("--workers", type=int, default=None, help="simulation processes")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = {}
    for name in args.objects:
        rows[name] = compare_pairings(
            name,
            singles=args.singles,
            pairs=args.pairs,
            preset=args.preset,
            gsr_pairs=args.gsr_pairs,
            workers=args.workers,
        )
    text = format_table(rows, args)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
