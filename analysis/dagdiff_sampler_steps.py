"""Does a shorter sampler schedule buy DAGDiff's checked path its chains? (issue 25, item 3)

Generation checked by Drake costs its chains times the schedule's steps (60 annealing + 8 fit
+ 30 refinement in the ``small`` preset); at about 34 GFLOP/s on one core the feature net's
matrix products are most of a step. This draws 1,024 chains per gate object with the shipped
DAGDiff at schedules scaled per phase (``ANNEAL:FIT:REFINE`` factors on the step counts, each
phase's step size scaled by the inverse, so a chain moves as far and takes as much noise), times
the sampling, centres and checks every chain as ``generate`` does, reads its FC head's logit,
and labels and lifts (FCE, GSR: ``evaluate_pairs``, seed 0) the pairs that one round of the
first 256, 512 or 1,024 chains at energy quantile 0.25, 0.5 or 1 writes for n = 20 and 64,
ranked by the FC head. The 1:1:1 schedule's draws are ``analysis/dagdiff_checked_budget``'s
(same weights, seed 0, the same chains).

Only training objects: whatever is chosen here is what the held-out tables then use.

Usage: python analysis/dagdiff_sampler_steps.py 1:1:1,0.333:0.333:0.333 --data GATE
       [--threads 1] [--cache DIR]
(each variant's objects added to analysis/dagdiff_sampler_steps/steps.json, keyed
"T_F_S_object"; the draws cached in DIR, the 1:1:1 ones under the budget page's names)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from analysis.dagdiff_checked_budget import draw, kept, ranked  # noqa: E402
from drake_grasp.evaluation.cache_keys import file_digest  # noqa: E402
from drake_grasp.evaluation.measurements import lift_pool  # noqa: E402
from drake_grasp.evaluation.metrics import evaluate_pairs  # noqa: E402
from drake_grasp.files import write_text_atomic  # noqa: E402
from learning.dagdiff.generate import fc_logits  # noqa: E402
from learning.fit_gate import gate_objects  # noqa: E402
from learning.generation.checked import drake_check  # noqa: E402
from learning.generation.objects import generation_object  # noqa: E402
from learning.registry import shipped_checkpoint  # noqa: E402
from learning.training.loop import load_checkpoint  # noqa: E402

CHAINS = 1024
RULES = [(c, q) for c in (256, 512, 1024) for q in (0.25, 0.5, 1.0)]


def scaled(config, anneal: float, fit: float, refine: float):
    """The config with each phase's step count scaled by its factor (rounded) and its step size
    (refinement: its scale) divided by the factor."""
    s = config.sampler
    T, F, S = (
        max(1, round(s.steps * anneal)),
        max(1, round(s.fit_steps * fit)),
        max(1, round(s.refine_steps * refine)),
    )
    sampler = dataclasses.replace(
        s,
        steps=T,
        fit_steps=F,
        refine_steps=S,
        base_step=s.base_step / anneal,
        fit_step_size=s.fit_step_size / fit,
        refine_scale=s.refine_scale / refine,
    )
    return dataclasses.replace(config, sampler=sampler), f"{T}_{F}_{S}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("variants", help="ANNEAL:FIT:REFINE factors, comma-separated")
    parser.add_argument("--data", required=True, type=Path, help="the gate objects' folder")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "steps")
    args = parser.parse_args(argv)
    variants = [tuple(float(x) for x in v.split(":")) for v in args.variants.split(",")]
    torch.set_num_threads(args.threads)
    ckpt = shipped_checkpoint("dagdiff")
    model, config, state = load_checkpoint(ckpt, learner="dagdiff")
    names = tuple(state["grippers"])
    # The budget page's draw names for the full schedule: its cache serves both pages.
    digest = file_digest(ckpt)[:12]
    cache = args.cache
    cache.mkdir(parents=True, exist_ok=True)
    out_path = ROOT / "analysis" / "dagdiff_sampler_steps" / "steps.json"
    out = json.loads(out_path.read_text()) if out_path.is_file() else {}
    objects = []
    for obj in gate_objects(args.data):
        source = generation_object(
            object=obj.category,
            object_seed=obj.object_seed,
            num_points=config.data.num_points,
            seed=0,
        )
        objects.append((obj, source, drake_check(False, source, names)[0]))
    with lift_pool(2) as pool:
        for anneal, fit, refine in variants:
            cfg, label = scaled(config, anneal, fit, refine)
            key = digest if (anneal, fit, refine) == (1, 1, 1) else f"{digest}_v{label}"
            for obj, source, check in objects:
                began = time.monotonic()
                drawn = draw(key, (model, cfg, state), source, "fc", CHAINS, 0, cache)
                seconds = time.monotonic() - began
                X = check.centred_pairs(drawn["X"])
                passed = check.pairs(X)
                chains = drawn | {"passed": passed, "logit": fc_logits(model, source.cloud, X)}
                tops = {
                    (c, q, n): ranked(chains, kept(chains, 0, c, q), "fc_head")[:n]
                    for c, q in RULES
                    for n in (20, 64)
                }
                union = np.unique(np.concatenate(list(tops.values())))
                fce, gsr = np.zeros(len(X), bool), np.zeros(len(X), bool)
                if len(union):
                    outcomes, _ = evaluate_pairs(
                        check.scene,
                        X[union],
                        metrics=("fce", "gsr"),
                        seed=0,
                        workers=2,
                        executor=pool,
                    )
                    fce[union], gsr[union] = outcomes.fce, outcomes.gsr
                rules = {
                    f"{c}_{q}_{n}": [int(fce[top].sum()), int(gsr[top].sum()), len(top)]
                    for (c, q, n), top in tops.items()
                }
                out[f"{label}_{obj.name}"] = {
                    "sampling_s": seconds,
                    "passed": int(passed.sum()),
                    "rules": rules,
                }
                print(label, obj.name, f"{seconds:.1f} s, {int(passed.sum())} pass", flush=True)
                write_text_atomic(out_path, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
