"""DAGDiff's selection on the fit gate's objects: which energy quantile and clearance keep pairs
out of collision (issue 25, items 1 and 2).

``generate --raw`` runs ceil(n / q) chains and keeps the n lowest-energy of those at or below the
energy quantile q, the pairs the model calls colliding ranked last (``sampler.select_clearance``:
its SDF nearer than the clearance to a gripper's boxes, or the two boxes in each other;
``learning.dagdiff.predicted_collisions``). For each checkpoint and gate object this draws the
largest ceil(n / q) chains once (``learning.dagdiff.generate.sample_chains``, sampler seed 0, the
checkpoint's sampler otherwise), reads for every chain its energy, the model's clearance, the
boxes' overlap and the scene's exact verdict (``GraspScene.contacts``: a gripper in the object,
or the two in each other: the gate's pair GCR), and applies each rule to the first ceil(n / q)
chains of that draw: the n pairs the rule keeps and how many of them collide. Chains are drawn
in chunks of ``DEFAULT_CHUNK`` (256), each seeded by its index, so a pool that is a whole number
of chunks (256 and 512 for n = 64) is exactly the chains ``generate --raw`` runs; another pool
is the first chains of one draw, not ``generate``'s own.

Only training objects: the rule chosen here is the one the held-out tables then use.

    python analysis/dagdiff_selection.py --data $DATA --ckpt $CKPT_1 $CKPT_2 $CKPT_3 \\
        --out dagdiff_selection
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

import drake_grasp
from drake_grasp.evaluation import json_text
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from learning.dagdiff.arm_separation import ArmSeparation
from learning.dagdiff.generate import chains_for, object_chains
from learning.dagdiff.predicted_collisions import predicted_clearance
from learning.diffusion.langevin import energy_filter
from learning.fit_gate import MAX_PAIR_GCR, gate_objects
from learning.generation.objects import generation_object
from learning.training.loop import load_checkpoint

ROOT = Path(__file__).resolve().parent.parent


def draw_chains(loaded, obj, chains: int, seed: int) -> dict:
    """Every chain's energy, the model's least clearance (m), the boxes' overlap and whether the
    scene calls the pair colliding (``loaded``: ``load_checkpoint``'s model, config, record)."""
    model, config, _ = loaded
    source = generation_object(
        object=obj.category,
        object_seed=obj.object_seed,
        num_points=config.data.num_points,
        seed=seed,
    )
    cloud = source.cloud
    X, energy, grippers = object_chains(loaded, source, chains, seed)
    contacts = drake_grasp.GraspScene(source.obj, grippers=tuple(grippers)).contacts(X)
    return {
        "energy": energy,
        "clearance": predicted_clearance(model, cloud, X, grippers).min(1),
        "overlap": ArmSeparation(grippers).colliding(torch.as_tensor(X)).numpy(),
        "colliding": contacts.object_collision.any(axis=1) | contacts.gripper_collision,
    }


def selected(chains: dict, n: int, quantile: float, clearance: float | None) -> np.ndarray:
    """Indices of the n pairs the energy rule (``generate --raw`` at ``sampler.raw_candidates``
    1) writes from the first ceil(n / q) chains."""
    pool = chains_for(n, quantile)
    energy = chains["energy"][:pool]
    demoted = None
    if clearance is not None:
        demoted = (chains["clearance"][:pool] < clearance) | chains["overlap"][:pool]
    keep = np.flatnonzero(energy_filter(energy, quantile, demoted))
    return keep[np.argsort(energy[keep], kind="stable")][:n]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="the gate objects' folder")
    parser.add_argument("--ckpt", required=True, nargs="+", type=Path)
    parser.add_argument("--n", type=int, default=64, help="pairs written per object")
    parser.add_argument("--quantiles", type=float, nargs="+", default=[0.25, 0.125])
    parser.add_argument(
        "--clearances", type=float, nargs="+", default=[0.0, 5.0, 10.0, 20.0], help="mm"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="dagdiff_selection", help="folder under analysis/")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = analysis_folder(args.out, ROOT)
    command = command_line("python analysis/dagdiff_selection.py", argv or sys.argv[1:], root=ROOT)
    chains_needed = max(math.ceil(args.n / q) for q in args.quantiles)
    started = time.monotonic()
    objects = gate_objects(args.data)
    drawn = {}
    for ckpt in args.ckpt:
        loaded = load_checkpoint(ckpt, learner="dagdiff")
        for obj in objects:
            drawn[ckpt, obj.name] = draw_chains(loaded, obj, chains_needed, args.seed)
            print(f"{ckpt.name} {obj.name}: {chains_needed} chains", file=sys.stderr, flush=True)
    rules = [(q, None) for q in args.quantiles]
    rules += [(q, c / 1000) for q in args.quantiles for c in args.clearances]
    rows = []
    for quantile, clearance in rules:
        per_checkpoint = []
        for ckpt in args.ckpt:
            counts = {}
            for obj in objects:
                chains = drawn[ckpt, obj.name]
                index = selected(chains, args.n, quantile, clearance)
                counts[obj.name] = [int(chains["colliding"][index].sum()), len(index)]
            colliding = sum(c for c, _ in counts.values())
            total = sum(t for _, t in counts.values())
            per_checkpoint.append(
                {"checkpoint": ckpt.name, "colliding": colliding, "pairs": total, "objects": counts}
            )
        passes = all(p["colliding"] <= MAX_PAIR_GCR * p["pairs"] for p in per_checkpoint)
        rows.append(
            {
                "quantile": quantile,
                "chains": math.ceil(args.n / quantile),
                "clearance_mm": None if clearance is None else 1000 * clearance,
                "checkpoints": per_checkpoint,
                "all_within_gate": passes,
            }
        )
    result = {
        "command": {"text": command.text, "variables": command.variables_line()},
        "pairs_per_object": args.n,
        "objects": [o.name for o in objects],
        "wall_seconds": time.monotonic() - started,
        "rows": rows,
    }
    write_text_atomic(out / "dagdiff_selection.json", json_text(result))
    lines = [
        "# DAGDiff's selection on the fit gate's objects (issue 25)",
        "",
        (__doc__ or "").split("\n\n")[1].replace("\n", " ").strip(),
        "",
        f"Command ({result['wall_seconds'] / 60:.1f} min): `{command.text}`. "
        f"{command.variables_line()}",
        "",
        f"{args.n} pairs per object written by each rule; pair GCR over the "
        f"{len(objects)} objects ({', '.join(result['objects'])}); per object: colliding pairs.",
        "",
        "| quantile q | chains | demoted below (mm) | "
        + " | ".join(f"`{c.name}`" for c in args.ckpt)
        + f" | all <= {MAX_PAIR_GCR:.0%} |",
        "|---|---|---|" + "---|" * len(args.ckpt) + "---|",
    ]
    for row in rows:
        cells = [
            f"{p['colliding'] / p['pairs']:.1%} ({p['colliding']}/{p['pairs']}; "
            + ", ".join(str(c) for c, _ in p["objects"].values())
            + ")"
            for p in row["checkpoints"]
        ]
        clearance = "not ranked" if row["clearance_mm"] is None else f"{row['clearance_mm']:g}"
        lines.append(
            f"| {row['quantile']:g} | {row['chains']} | {clearance} | "
            + " | ".join(cells)
            + f" | {'yes' if row['all_within_gate'] else 'no'} |"
        )
    write_text_atomic(out / "README.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
