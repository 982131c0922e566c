"""Thesis Table 4.3 on library objects: force-closure pass rate (FCE) of three pairings.

From the same single-arm grasps of each object (antipodal sampling, collision-free along the
approach), three ways of forming dual-arm pairs are labelled by the same force-closure test:

* random pairs: two singles drawn uniformly at random;
* farthest pairs: the pairs whose fingertip centres are farthest apart (CGDF's heuristic);
* force-closure selected (DG16M): the candidate pairs (distance > 0.1, no gripper-gripper
  collision) that pass the test, re-labelled: 100 % by construction.

FCE counts a pair as passing when it is in force closure and its grippers do not collide with
each other. GSR (simulation) is not part of this table (drake_grasp.simulation owns it).

Usage: python analysis/table_4_3.py [--objects bucket chair ...] [--singles 200] [--pairs 2000]
       [--preset physical] [--out analysis/table_4_3.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import drake_grasp as dg
from drake_grasp.pairing import candidate_pairs, farthest_pairs, grippers_collide, random_pairs
from drake_grasp.pipeline.labelling import pair_contacts
from drake_grasp.sampling import SamplingConfig, sample_single_grasps
from drake_grasp.scene import SceneConfig
from drake_grasp.stability import force_closure

METHODS = ("random", "farthest", "fc_selected")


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
) -> dict[str, tuple[float, float]]:
    """FCE and collision rate of each pairing method on one library object."""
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
    return {m: fce(s, index[m], obj, grippers, preset) for m in METHODS}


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
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = {}
    for name in args.objects:
        rows[name] = compare_pairings(
            name, singles=args.singles, pairs=args.pairs, preset=args.preset
        )
    lines = [
        f"Table 4.3 on library objects (preset {args.preset}, {args.singles} singles, up to "
        f"{args.pairs} pairs per method and object). FCE % (gripper-gripper collision %).",
        "",
        "| object | random pairs | farthest pairs | force-closure selected (DG16M) |",
        "|---|---|---|---|",
    ]
    for name, r in rows.items():
        cells = [f"{100 * r[m][0]:.1f} ({100 * r[m][1]:.1f})" for m in METHODS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    mean = {m: np.nanmean([r[m][0] for r in rows.values()]) for m in METHODS}
    lines.append("| **mean** | " + " | ".join(f"**{100 * mean[m]:.1f}**" for m in METHODS) + " |")
    lines.append("")
    lines.append(
        "Thesis Table 4.3 (DG16M objects, Isaac Gym): random 16.33, farthest 26.16, "
        "DG16M 100.0 (FCE %)."
    )
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
