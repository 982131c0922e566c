"""What generation checked by Drake buys with its chains: DAGDiff's pairs on the fit gate's
objects (issue 25, item 3).

Generation checked by Drake (``learning.dagdiff.generate``) runs chains in rounds, keeps those at
or below the energy quantile q (``sampler.checked_quantile``), centres each gripper on its
contacts, keeps the pairs the evaluator's query passes and writes the n its FC head ranks
highest. Its cost is the chains it runs. For each gate object this draws ``--chains`` chains
once (``sample_chains``, sampler seed 0, chunks of ``DEFAULT_CHUNK`` seeded by their index, so
the first 256 k chains are exactly those a round of 256 k runs), with FC guidance (``fc``, the
checkpoint's default) and without it (``collision``: the collision head's guidance alone, the
FC head only ranking; 0.56x the sampling time, ``benchmarks/bench_generation.py``). It centres
and checks every chain (``DrakeCheck``), reads its FC head's logit, labels every pair that
passes with the evaluator's force-closure program and lifts it (FCE and GSR,
``evaluate_pairs``, seed 0). Then, on those fixed chains:

* one round of the first c chains: the pairs the energy filter (quantile q) and the check keep,
  ranked by the FC head, by energy, or in the order drawn, and the FCE and GSR of the n written;
* generate's own rounds (``next_round`` from ``ceil(n / q)``, the next chains of the draw for a
  later round, up to the draw's end): the chains run and the FCE and GSR of the n written.

On the FC-guided draws it also replays the raw path (``generate --raw``: no centring, no
check): its rule at ``sampler.raw_candidates`` 1, the n lowest-energy survivors of
ceil(n / q) chains, against the FC head
ranking the survivors of as many or twice the chains (``RAW_RULES``), each scored as the
held-out tables score raw files (FCE, GSR, GCR).

Only training objects: whatever is chosen here is what the held-out tables then use.

    python analysis/dagdiff_checked_budget.py --data $DATA --out dagdiff_checked_budget \\
        [--ckpt CKPT] [--cache DIR] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from drake_grasp.evaluation import json_text
from drake_grasp.evaluation.cache_keys import file_digest
from drake_grasp.evaluation.measurements import lift_pool
from drake_grasp.evaluation.metrics import evaluate_pairs
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line
from learning.dagdiff.generate import chains_for, fc_logits, object_chains
from learning.dagdiff.predicted_collisions import predicted_colliding
from learning.diffusion.langevin import energy_filter
from learning.fit_gate import gate_objects
from learning.generation.checked import drake_check, next_round
from learning.generation.objects import generation_object
from learning.registry import shipped_checkpoint
from learning.training.loop import load_checkpoint

ROOT = Path(__file__).resolve().parent.parent
RANKINGS = ("fc_head", "energy", "drawn")
QUANTILES = (0.125, 0.25, 0.5, 1.0)
GUIDANCE = ("fc", "collision")
# The raw path's rules replayed (chains, energy quantile, ranking of the survivors); the first is
# ``generate --raw``'s at ``raw_candidates`` 1 (ceil(n / 0.125) chains, the n lowest-energy), the
# third its rule at 2 (the shipped file's since 2026-12-24 night).
RAW_RULES = (
    (512, 0.125, "energy"),
    (512, 0.25, "fc_head"),
    (1024, 0.125, "fc_head"),
    (1024, 0.25, "fc_head"),
)
NOTES = "\n## Notes\n"


def draw(key: str, loaded, source, guidance: str, chains: int, seed: int, cache) -> dict:
    """The chains' poses X_WG (C, 2, 4, 4), energies and the model's collision demotion on
    ``source`` (a ``GenerationObject``), read from ``cache`` where this checkpoint (``key``,
    its sha256's start), guidance, object, seed and count were drawn before."""
    model, config, _ = loaded
    name = f"{key}_{source.name}_seed{seed}_{chains}" + ("" if guidance == "fc" else "_no_fc")
    path = None if cache is None else cache / f"{name}.npz"
    if path is not None and path.exists():
        with np.load(path) as stored:
            return {field: stored[field] for field in ("X", "energy", "demoted")}
    X, energy, grippers = object_chains(loaded, source, chains, seed, fc_guidance=guidance == "fc")
    demoted = predicted_colliding(model, source.cloud, X, grippers, config.sampler.select_clearance)
    drawn = {"X": X, "energy": energy, "demoted": demoted}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(".partial.npz")
        np.savez(partial, **drawn)
        partial.replace(path)
    return drawn


def checked(loaded, source, check, drawn: dict, seed: int, pool, workers: int) -> dict:
    """Every chain centred and checked as ``generate`` does (``check``: its ``DrakeCheck`` of
    ``source``); its FC logit; the FCE label and the lift of each that passes."""
    X = check.centred_pairs(drawn["X"])
    passed = check.pairs(X)
    fce, gsr = np.zeros(len(X), bool), np.zeros(len(X), bool)
    if passed.any():
        outcomes, _ = evaluate_pairs(
            check.scene,
            X[passed],
            metrics=("fce", "gsr"),
            seed=seed,
            workers=workers,
            executor=pool,
        )
        fce[passed], gsr[passed] = outcomes.fce, outcomes.gsr
    return drawn | {
        "passed": passed,
        "logit": fc_logits(loaded[0], source.cloud, X),
        "fce": fce,
        "gsr": gsr,
    }


def ranked(chains: dict, index: np.ndarray, ranking: str) -> np.ndarray:
    """``index`` (chains that passed) best first by ``ranking``."""
    if ranking == "fc_head":
        return index[np.argsort(-chains["logit"][index], kind="stable")]
    if ranking == "energy":
        return index[np.argsort(chains["energy"][index], kind="stable")]
    return index


def kept(chains: dict, start: int, count: int, quantile: float) -> np.ndarray:
    """Indices of chains start .. start + count that the energy filter and the check keep."""
    index = np.arange(start, start + count)
    survive = energy_filter(chains["energy"][index], quantile, chains["demoted"][index])
    return index[survive & chains["passed"][index]]


def counts(chains: dict, top: np.ndarray) -> list[int]:
    """[FC pairs, held pairs, pairs written] of the written chains ``top``."""
    return [int(chains["fce"][top].sum()), int(chains["gsr"][top].sum()), len(top)]


def one_round(chains: dict, n: int, first: int, quantile: float, ranking: str) -> list[int]:
    """``counts`` of one round of the first ``first`` chains."""
    return counts(chains, ranked(chains, kept(chains, 0, first, quantile), ranking)[:n])


def rounds(chains: dict, n: int, quantile: float, first: int = 0) -> list[int]:
    """``counts`` and the chains run of generate's rounds on the draw's chains (``first``: the
    checkpoint's ``sampler.checked_chains``, the least its first round runs)."""
    base = chains_for(n, quantile)
    available = len(chains["energy"])
    sampled, index = 0, []
    while size := min(next_round(base, n, sampled, len(index), first), available - sampled):
        index.extend(kept(chains, sampled, size, quantile))
        sampled += size
    top = ranked(chains, np.asarray(index, int), "fc_head")[:n]
    return counts(chains, top) + [sampled]


def raw_rules(loaded, source, scene, drawn: dict, seed: int, n: int, pool, workers) -> dict:
    """Each ``RAW_RULES`` rule's n pairs of the raw path (uncentred, unchecked) from the first
    chains of the draw, scored on ``scene`` as the held-out tables score raw files: [FC pairs,
    held pairs, colliding pairs, pairs written] per rule."""
    X = drawn["X"]
    raw = drawn | {"logit": fc_logits(loaded[0], source.cloud, X)}
    chosen = {}
    for chains, quantile, ranking in RAW_RULES:
        index = np.arange(min(chains, len(X)))
        index = index[energy_filter(raw["energy"][index], quantile, raw["demoted"][index])]
        chosen[chains, quantile, ranking] = ranked(raw, index, ranking)[:n]
    union = np.unique(np.concatenate(list(chosen.values())))
    outcomes, _ = evaluate_pairs(
        scene, X[union], metrics=("fce", "gcr", "gsr"), seed=seed, workers=workers, executor=pool
    )
    at = np.searchsorted(union, np.arange(len(X)))
    return {
        rule: [
            int(outcomes.fce[at[top]].sum()),
            int(outcomes.gsr[at[top]].sum()),
            int(outcomes.collision[at[top]].sum()),
            len(top),
        ]
        for rule, top in chosen.items()
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="the gate objects' folder")
    parser.add_argument("--ckpt", type=Path, help="default: the shipped DAGDiff")
    parser.add_argument("--chains", type=int, default=1024, help="chains drawn per object")
    parser.add_argument("--n", type=int, nargs="+", default=[64, 20], help="pairs written")
    parser.add_argument("--guidance", nargs="+", choices=GUIDANCE, default=list(GUIDANCE))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="lift processes")
    parser.add_argument("--cache", type=Path, help="folder keeping the draws (resume)")
    parser.add_argument("--out", default="dagdiff_checked_budget", help="folder under analysis/")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    ckpt = args.ckpt or shipped_checkpoint("dagdiff")
    out = analysis_folder(args.out, ROOT)
    command = command_line(
        "python analysis/dagdiff_checked_budget.py", argv or sys.argv[1:], root=ROOT
    )
    started = time.monotonic()
    loaded = load_checkpoint(ckpt, learner="dagdiff")
    objects = gate_objects(args.data)
    key = file_digest(ckpt)[:12]
    config, names = loaded[1], tuple(loaded[2]["grippers"])
    pools, sampling_seconds, raw = {}, {}, {}
    with lift_pool(args.workers) as pool:
        for obj in objects:
            source = generation_object(
                object=obj.category,
                object_seed=obj.object_seed,
                num_points=config.data.num_points,
                seed=args.seed,
            )
            check, _ = drake_check(False, source, names)
            for guidance in args.guidance:
                began = time.monotonic()
                drawn = draw(key, loaded, source, guidance, args.chains, args.seed, args.cache)
                sampling_seconds[guidance, obj.name] = time.monotonic() - began
                chains = checked(loaded, source, check, drawn, args.seed, pool, args.workers)
                pools[guidance, obj.name] = chains
                if guidance == "fc":
                    raw[obj.name] = raw_rules(
                        loaded, source, check.scene, drawn, args.seed, args.n[0], pool, args.workers
                    )
                print(
                    f"{guidance} {obj.name}: {int(chains['passed'].sum())} of {args.chains} "
                    f"pass the check, {int(chains['fce'].sum())} of them force closure, "
                    f"{int(chains['gsr'].sum())} held",
                    file=sys.stderr,
                    flush=True,
                )
    names = [obj.name for obj in objects]
    firsts = [c for c in (128, 256, 512, 1024) if c <= args.chains]
    single = [
        {
            "guidance": guidance,
            "n": n,
            "chains": first,
            "quantile": q,
            "ranking": ranking,
            "objects": {
                name: one_round(pools[guidance, name], n, first, q, ranking) for name in names
            },
        }
        for guidance in args.guidance
        for n in args.n
        for ranking in RANKINGS
        for first in firsts
        for q in QUANTILES
    ]
    generate_rows = [
        {
            "guidance": guidance,
            "n": n,
            "quantile": q,
            "objects": {
                name: rounds(pools[guidance, name], n, q, config.sampler.checked_chains)
                for name in names
            },
        }
        for guidance in args.guidance
        for n in args.n
        for q in QUANTILES
    ]
    result = {
        "command": {"text": command.text, "variables": command.variables_line()},
        "checkpoint": ckpt.name,
        "checkpoint_sampler": {
            "checked_quantile": config.sampler.checked_energy_quantile,
            "select_clearance": config.sampler.select_clearance,
            "checked_chains": config.sampler.checked_chains,
        },
        "chains_drawn": args.chains,
        "guidance": list(args.guidance),
        "objects": {
            guidance: {
                name: {
                    "passed": int(pools[guidance, name]["passed"].sum()),
                    "force_closure_of_passed": int(pools[guidance, name]["fce"].sum()),
                    "held_of_passed": int(pools[guidance, name]["gsr"].sum()),
                    "sampling_seconds": sampling_seconds[guidance, name],
                }
                for name in names
            }
            for guidance in args.guidance
        },
        "wall_seconds": time.monotonic() - started,
        "one_round": single,
        "generate_rounds": generate_rows,
        "raw_n": args.n[0],
        "raw_rules": [
            {
                "chains": chains,
                "quantile": quantile,
                "ranking": ranking,
                "objects": {name: raw[name][chains, quantile, ranking] for name in raw},
            }
            for chains, quantile, ranking in RAW_RULES
        ],
    }
    write_text_atomic(out / "dagdiff_checked_budget.json", json_text(result))
    page = out / "README.md"
    text = readme(result, args)
    if page.is_file() and NOTES in page.read_text():
        text += NOTES + page.read_text().split(NOTES, 1)[1]  # the hand-written notes stay
    write_text_atomic(page, text)
    return 0


def _total(objects: dict, column: int) -> int:
    return sum(v[column] for v in objects.values())


def _cell(objects: dict) -> str:
    """FCE / GSR over the objects, with each object's FC / held / written."""
    fc, held, total = (_total(objects, c) for c in range(3))
    per = ", ".join(f"{a}/{b}/{c}" for a, b, c, *_ in objects.values())
    return f"{fc / max(total, 1):.1%} / {held / max(total, 1):.1%} ({total}; {per})"


GUIDANCE_TITLES = {
    "fc": "sampled with FC guidance (the checkpoint's default)",
    "collision": "sampled without FC guidance (the FC head only ranks)",
}


def readme(result: dict, args) -> str:
    """The page: the draws, the one-round tables, generate's rounds."""
    names = list(next(iter(result["objects"].values())))
    sampler = result["checkpoint_sampler"]
    lines = [
        "# What generation checked by Drake buys with its chains (issue 25, item 3)",
        "",
        (__doc__ or "").split("\n\n")[1].replace("\n", " ").strip(),
        "",
        "- one round of the first c chains: the pairs the energy filter (quantile q) and the "
        "check keep, ranked by the FC head, by energy, or in the order drawn, and the FCE and "
        "GSR of the n written;",
        "- generate's own rounds (`next_round` from ceil(n / q), the next chains of the draw "
        "for a later round, up to the draw's end): the chains run and the FCE and GSR of the n "
        "written.",
        "",
        f"Command ({result['wall_seconds'] / 60:.1f} min): `{result['command']['text']}`. "
        f"{result['command']['variables']}".rstrip(),
        "",
        f"Checkpoint `{result['checkpoint']}` (its checked path: q = "
        f"{sampler['checked_quantile']:g}, pairs the model calls within "
        f"{1000 * sampler['select_clearance']:g} mm ranked last by the filter). "
        f"{result['chains_drawn']} chains per object and guidance. Cells: FCE / GSR of the "
        f"pairs written over the objects (pairs written; per object {', '.join(names)}: FC / "
        "held / written). Fewer than n written: the round is short and generate would draw "
        "another.",
        "",
    ]
    for guidance in result["guidance"]:
        objects = result["objects"][guidance]
        lines += [
            f"## Chains {GUIDANCE_TITLES[guidance]}",
            "",
            "Passing the check, of them force closure and held, sampling seconds (one torch "
            "thread): "
            + "; ".join(
                f"{name} {v['passed']}, {v['force_closure_of_passed']}, {v['held_of_passed']}, "
                f"{v['sampling_seconds']:.0f} s"
                for name, v in objects.items()
            )
            + " (0 s: read from the cache).",
            "",
        ]
        for n in args.n:
            rows = [r for r in result["one_round"] if r["n"] == n and r["guidance"] == guidance]
            lines += [
                f"### One round, n = {n}",
                "",
                "| chains | q | " + " | ".join(f"ranked by {r}" for r in RANKINGS) + " |",
                "|---|---|" + "---|" * len(RANKINGS),
            ]
            for first in sorted({r["chains"] for r in rows}):
                for q in QUANTILES:
                    cells = [
                        _cell(
                            next(
                                r["objects"]
                                for r in rows
                                if r["chains"] == first
                                and r["quantile"] == q
                                and r["ranking"] == ranking
                            )
                        )
                        for ranking in RANKINGS
                    ]
                    lines.append(f"| {first} | {q:g} | " + " | ".join(cells) + " |")
            lines += [
                "",
                f"### Generate's rounds, n = {n}",
                "",
                "Rounds as `generate` sizes them (the first 4 ceil(n / q) chains, or the "
                "checkpoint's `sampler.checked_chains` "
                f"({result['checkpoint_sampler'].get('checked_chains', 0)}) where more; later "
                "rounds from the pass rate), the chains taken in order from the draw, ranked by "
                "the FC head.",
                "",
                "| q | chains run (all objects) | FCE / GSR (pairs; per object FC/held/written) "
                "| chains per object |",
                "|---|---|---|---|",
            ]
            for row in result["generate_rounds"]:
                if row["n"] != n or row["guidance"] != guidance:
                    continue
                objs = row["objects"]
                chains = ", ".join(str(v[3]) for v in objs.values())
                lines.append(
                    f"| {row['quantile']:g} | {_total(objs, 3)} | {_cell(objs)} | {chains} |"
                )
            lines.append("")
    if result.get("raw_rules"):
        lines += [
            f"## The raw path, n = {result['raw_n']}: its selection replayed",
            "",
            "`generate --raw` at `sampler.raw_candidates` 1 writes the n lowest-energy of the "
            "first ceil(n / q) chains' survivors (q = 0.125, the first row); the other rows rank "
            "the survivors by the FC head instead (the third: its rule at 2). Pairs as sampled "
            "(no centring, no check), scored as the held-out tables score raw files; the "
            "FC-guided draws. Per object: FC / held / colliding / written.",
            "",
            "| chains | q | ranked by | FCE | GSR | GCR | per object |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in result["raw_rules"]:
            objs = row["objects"]
            fc, held, hit, total = (_total(objs, c) for c in range(4))
            per = ", ".join("/".join(str(v) for v in counts) for counts in objs.values())
            lines.append(
                f"| {row['chains']} | {row['quantile']:g} | {row['ranking']} | "
                f"{fc / max(total, 1):.1%} | {held / max(total, 1):.1%} | "
                f"{hit / max(total, 1):.1%} | {per} |"
            )
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
