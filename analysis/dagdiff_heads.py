"""DAGDiff's heads measured (issue 25 item 2): the force-closure head's AUC on clean pairs and
what collision guidance alone does to collision-free data pairs.

FC head: every object of the data set's training and held-out splits (``data.held_out_*``), a
fixed draw of its labelled pairs (``--pairs`` per object) and of its cloud, read clean (t at the
final phase, no noise). Rows: the head of each ``--fc`` checkpoint (``model.fc_logit``), the
shipped checkpoint's released head (the descriptor of the pair alone, trained on noisy pairs)
and a logistic regression on the geometric pair features alone (``pair_features``, standardised
by the training objects' statistics; fitted on the training split's draw), all on the same
pairs. AUC is pooled over the split's objects and per object.

Guidance: ``--guidance-pairs`` data pairs per seed-0 training object that the scene's exact
query calls clear, and as many pairs with one grasp perturbed into collision (the collision
negatives' perturbation, kept where the query finds a collision), moved by the sampler's
refinement steps with the energy's weight set to 0 (collision guidance alone, noise-free at the
final phase). Reported: the displacement of each pair (its closing-region centres, the larger
of its two arms, mm; rotation, degrees), how many clear pairs the same query then finds
colliding and how many colliding ones clear. Rows: each collision head (the shipped one,
trained on the released negatives, and each ``--collision`` run's) with each collision term
(``POTENTIALS``: the released -logit p_free, -log p_free, the sampler's max(0, -logit p_free)).
Beside them, each head's AUC on near-surface perturbations of the held-out objects' grasps.

    .venv/bin/python analysis/dagdiff_heads.py --data DATA \
        --fc runs/fc/checkpoint.pt --collision runs/collision/checkpoint.pt \
        --out analysis/dagdiff_heads

(``DATA``: the folder of data set files that ``analysis/dagdiff_heads/README.md``, "Data",
describes.)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from drake_grasp.evaluation.statistics import roc_auc
from learning.dagdiff.model import PAIR_FEATURES, pair_features
from learning.dagdiff.pair_motion import pair_colliding, pair_displacement
from learning.dagdiff.sampler import guidance_schedule, guided_gradient
from learning.dagdiff.spec import compute_collision_samples, perturbed_grasps
from learning.data.pairs import PairDataset
from learning.diffusion.langevin import energy_gradient, run_langevin
from learning.diffusion.schedule import FINAL_PHASE
from learning.networks.heads import mlp_head
from learning.registry import CHECKPOINTS
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint

SHIPPED = CHECKPOINTS / "dagdiff_small.pt"


@dataclasses.dataclass
class ObjectDraw:
    """One object's fixed draw: its cloud (P, 3), pairs (K, 2, 4, 4) and labels (K,), W, m."""

    name: str
    cloud: np.ndarray
    pairs: np.ndarray
    labels: np.ndarray


def object_draws(data, config, split: str, pairs: int, seed: int) -> list[ObjectDraw]:
    """The split's objects, each with a seeded cloud and ``pairs`` of its labelled pairs."""
    dataset = PairDataset(data, config.data, split=split, seed=seed)
    draws = []
    for index, obj in enumerate(dataset.objects):
        rng = np.random.default_rng([seed, index])
        cloud = obj.surface[rng.choice(len(obj.surface), config.data.num_points, replace=False)]
        chosen = rng.choice(len(obj.pairs), min(pairs, len(obj.pairs)), replace=False)
        draws.append(ObjectDraw(obj.name, cloud, obj.pairs[chosen], obj.labels[chosen]))
    return draws


def _tensors(draw: ObjectDraw):
    return torch.as_tensor(draw.cloud, dtype=torch.float32)[None], torch.as_tensor(
        draw.pairs, dtype=torch.float32
    )[None]


@torch.no_grad()
def fc_scores(model, draw: ObjectDraw) -> np.ndarray:
    """(K,) FC logits of a draw's clean pairs (``fc_logit`` at the final phase)."""
    cloud, X = _tensors(draw)
    context = model.encode(cloud)
    t = torch.full(X.shape[:2], FINAL_PHASE)
    return model.fc_logit(context, X, t)[0].numpy()


@torch.no_grad()
def released_fc_scores(path: Path, model, draw: ObjectDraw) -> np.ndarray:
    """(K,) logits of a checkpoint's released FC head (the pair descriptor alone), which
    ``DAGDiff.load_state_dict`` drops."""
    state = read_checkpoint(path)["model"]
    weights = {k[len("fc_head.") :]: v for k, v in state.items() if k.startswith("fc_head.")}
    head = mlp_head(weights["0.weight"].shape[1], model.config.head_widths)
    head.load_state_dict(weights)
    head.eval()
    cloud, X = _tensors(draw)
    context = model.encode(cloud)
    descriptor = model.pair_descriptor(context, X, torch.full(X.shape[:2], FINAL_PHASE))
    return head(descriptor)[0, :, 0].numpy()


@torch.no_grad()
def features_of(model, draw: ObjectDraw) -> np.ndarray:
    """(K, F) the geometric pair features of a draw (``pair_features``)."""
    cloud, X = _tensors(draw)
    return pair_features(model.encode(cloud), X, model.grasp_centre_G)[0].double().numpy()


def logistic_regression(x: np.ndarray, y: np.ndarray, l2: float = 1e-3):
    """A function (M, F) -> (M,) logits of an L2-regularised logistic regression fitted on
    (N, F) inputs standardised by their own statistics (LBFGS)."""
    mean, std = x.mean(0), x.std(0) + 1e-12
    X = torch.as_tensor((x - mean) / std)
    Y = torch.as_tensor(y, dtype=torch.float64)
    w = torch.zeros(X.shape[1], dtype=torch.float64, requires_grad=True)
    b = torch.zeros((), dtype=torch.float64, requires_grad=True)
    optimiser = torch.optim.LBFGS([w, b], max_iter=500, line_search_fn="strong_wolfe")

    def closure():
        optimiser.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(X @ w + b, Y)
        loss = loss + l2 * (w**2).sum()
        loss.backward()
        return loss

    optimiser.step(closure)
    w, b = w.detach().numpy(), float(b.detach())
    return lambda x_new: ((x_new - mean) / std) @ w + b


def split_row(scores: list[np.ndarray], draws: list[ObjectDraw]) -> dict:
    labels = [d.labels for d in draws]
    return {
        "auc": roc_auc(np.concatenate(scores), np.concatenate(labels)),
        "per_object": {d.name: roc_auc(s, d.labels) for s, d in zip(scores, draws, strict=True)},
        "logit_std": float(np.concatenate(scores).std()),
    }


def fc_section(data, fc_ckpts: list[Path], pairs: int, seed: int) -> dict:
    """AUC rows of the FC heads and the features' logistic regression, train and held-out."""
    shipped, config, shipped_record = load_checkpoint(SHIPPED, learner="dagdiff")
    draws = {s: object_draws(data, config, s, pairs, seed) for s in ("train", "held_out")}
    rows = {}
    features = {s: [features_of(shipped, d) for d in draws[s]] for s in draws}
    fit = logistic_regression(
        np.concatenate(features["train"]), np.concatenate([d.labels for d in draws["train"]])
    )
    rows["geometric features, logistic regression"] = {
        s: split_row([fit(f) for f in features[s]], draws[s]) for s in draws
    }
    if "fc_head.0.weight" in shipped_record["model"]:
        # Until issue 25's item 4 the shipped checkpoint held the released head.
        rows["shipped (released head: noisy pairs, descriptor alone)"] = {
            s: split_row([released_fc_scores(SHIPPED, shipped, d) for d in draws[s]], draws[s])
            for s in draws
        }
    for path in fc_ckpts:
        model, _, state = load_checkpoint(path, learner="dagdiff")
        minutes = state["train_seconds"] / 60
        name = f"{path.parent.name}/{path.name} ({state['step']} steps, {minutes:.1f} min)"
        rows[name] = {
            s: split_row([fc_scores(model, d) for d in draws[s]], draws[s]) for s in draws
        }
    counts = {
        s: {
            "objects": [d.name for d in draws[s]],
            "pairs": int(sum(len(d.labels) for d in draws[s])),
            "passing": int(sum(d.labels.sum() for d in draws[s])),
        }
        for s in draws
    }
    return {"features": list(PAIR_FEATURES), "splits": counts, "rows": rows}


def print_fc(section: dict) -> None:
    print(
        "| FC head (clean pairs) | train AUC | held-out AUC | held-out per object "
        "(min-max) | held-out logit std |"
    )
    print("|---|---|---|---|---|")
    for name, row in section["rows"].items():
        tr, ho = row["train"], row["held_out"]
        each = np.array(list(ho["per_object"].values()))
        print(
            f"| {name} | {tr['auc']:.3f} | {ho['auc']:.3f} | {np.nanmin(each):.3f}-"
            f"{np.nanmax(each):.3f} | {ho['logit_std']:.3f} |"
        )
    for split, count in section["splits"].items():
        print(f"{split}: {count['pairs']} pairs, {count['passing']} passing, {count['objects']}")


# The sampler's two (``sampler.collision_term``, through ``guided_gradient``) and one tried.
POTENTIALS = {
    "released: -w_C logit p_free": "logit",
    "-w_C log p_free": lambda logit: -torch.nn.functional.logsigmoid(logit),
    "new: w_C max(0, -logit p_free)": "hinge",
}


def collision_guidance_only(model, context, X: torch.Tensor, config, potential: str):
    """(M, 2, 4, 4) pairs after the sampler's refinement steps with w_E = 0 (collision
    guidance alone, noise-free at the final phase), the collision term one of ``POTENTIALS``
    (applied to each grasp's logit, summed over the pair)."""
    k = config.diffusion.translation_scale
    steps = guidance_schedule(config.sampler, config.diffusion)[-config.sampler.refine_steps :]
    steps = [dataclasses.replace(s, energy_weight=0.0) for s in steps]
    term = POTENTIALS[potential]

    def gradient(X: torch.Tensor, step) -> torch.Tensor:
        if isinstance(term, str):
            return guided_gradient(model, context, X, step, k, term)

        def value(pairs: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
            B = len(pairs)
            arms = torch.arange(2).repeat(B)
            grasps, t = pairs.reshape(1, 2 * B, 4, 4), times.repeat_interleave(2)[None]
            logit = model.collision_logit(context, grasps, t, arms).reshape(B, 2)
            return step.collision_weight * term(logit).sum(-1)

        t = torch.full((len(X),), step.phase, dtype=X.dtype)
        return energy_gradient(value, X, t, k)[1]

    return run_langevin(X, steps, gradient, translation_scale=k, generator=torch.Generator())


def guidance_starts(data, config, pairs: int, seed: int):
    """Per seed-0 training object: (name, scene, cloud, clear data pairs, colliding pairs).

    Clear: data pairs the scene's exact query finds clear of the object and of each other.
    Colliding: other clear data pairs with one arm (alternating) perturbed as the collision
    negatives are (``perturbed_grasps``, the config's ranges), kept where the query finds a
    collision.
    """
    from drake_grasp import load_gripper
    from drake_grasp.evaluation.sources import load_source
    from drake_grasp.scene import GraspScene

    train = PairDataset(data, config.data, split="train", seed=seed)
    starts = []
    for index, obj in enumerate(o for o in train.objects if o.object_seed == 0):
        scene = GraspScene(load_source(obj.path).obj, grippers=obj.gripper_names)
        rng = np.random.default_rng([seed, index])
        tried = obj.pairs[rng.choice(len(obj.pairs), 8 * pairs, replace=False)]
        clear = tried[~pair_colliding(scene, tried)]
        cloud = obj.surface[rng.choice(len(obj.surface), config.data.num_points, replace=False)]
        hit = clear[pairs:].copy()
        for arm in (0, 1):
            centre = load_gripper(obj.gripper_names[arm]).closing_region_center_G
            rows = np.arange(arm, len(hit), 2)
            hit[rows, arm] = perturbed_grasps(hit[rows, arm], config.collision, rng, centre)
        hit = hit[pair_colliding(scene, hit)][:pairs]
        starts.append((obj.name, scene, cloud, clear[:pairs], hit))
    return starts


def guidance_rows(model, config, starts, potential: str, centre_G: np.ndarray) -> dict:
    """Displacement and collisions after collision guidance alone, from clear and from
    colliding starts."""
    row = {}
    for kind, index in (("clear", 3), ("colliding", 4)):
        moved_mm, turned, hits = [], [], 0
        for start in starts:
            scene, cloud, X = start[1], start[2], start[index]
            with torch.no_grad():
                context = model.encode(torch.as_tensor(cloud, dtype=torch.float32)[None])
            X_t = torch.as_tensor(X, dtype=torch.float32)
            Y = collision_guidance_only(model, context, X_t, config, potential).double().numpy()
            mm, degrees = pair_displacement(X, Y, centre_G)
            moved_mm.append(mm)
            turned.append(degrees)
            hits += int(pair_colliding(scene, Y).sum())
        mm, degrees = np.concatenate(moved_mm), np.concatenate(turned)
        row[kind] = {
            "pairs": int(len(mm)),
            "max_mm": float(mm.max()),
            "median_mm": float(np.median(mm)),
            "max_deg": float(degrees.max()),
            "median_deg": float(np.median(degrees)),
            "over_5mm": int((mm > 5).sum()),
            "colliding_after": hits,
        }
    return row


def guidance_section(data, collision_ckpts: list[Path], pairs: int, seed: int) -> dict:
    """Collision guidance alone on clear and on colliding pairs of the seed-0 training
    objects, and the collision heads' AUC on near-surface perturbations of the held-out
    objects' grasps (``compute_collision_samples``)."""
    shipped, config, _ = load_checkpoint(SHIPPED, learner="dagdiff")
    models = {"shipped (released negatives)": shipped}
    for path in collision_ckpts:
        model, _, state = load_checkpoint(path, learner="dagdiff")
        minutes = state["train_seconds"] / 60
        models[f"{path.parent.name} ({state['step']} steps, {minutes:.1f} min)"] = model
    centre_G = shipped.grasp_centre_G.double().numpy()
    starts = guidance_starts(data, config, pairs, seed)
    rows = [
        {"head": name, "potential": potential}
        | guidance_rows(model, config, starts, potential, centre_G)
        for name, model in models.items()
        for potential in POTENTIALS
    ]
    held_out = PairDataset(data, config.data, split="held_out", seed=seed)
    heads = {name: [] for name in models}
    labels = []
    for index, obj in enumerate(held_out.objects):
        rng = np.random.default_rng([seed, index])
        samples = compute_collision_samples(obj, config.collision, rng)
        cloud = obj.surface[rng.choice(len(obj.surface), config.data.num_points, replace=False)]
        labels.append(samples.free)
        X = torch.as_tensor(samples.grasps, dtype=torch.float32)[None]
        t = torch.full(X.shape[:2], FINAL_PHASE)
        arms = torch.as_tensor(samples.arms)
        for name, model in models.items():
            with torch.no_grad():
                context = model.encode(torch.as_tensor(cloud, dtype=torch.float32)[None])
                heads[name].append(model.collision_logit(context, X, t, arms)[0].numpy())
    labels = np.concatenate(labels)
    return {
        "starts": {s[0]: [len(s[3]), len(s[4])] for s in starts},
        "negatives": dataclasses.asdict(config.collision),
        "rows": rows,
        "held_out_collision_auc": {
            name: roc_auc(np.concatenate(v), labels) for name, v in heads.items()
        },
        "held_out_samples": {"count": int(len(labels)), "clear": int(labels.sum())},
    }


def print_guidance(section: dict) -> None:
    print(
        "| collision head | potential | clear starts: max mm | median mm | max deg | "
        "moved > 5 mm | into collision | colliding starts: cleared | median mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for row in section["rows"]:
        c, h = row["clear"], row["colliding"]
        print(
            f"| {row['head']} | {row['potential']} | {c['max_mm']:.1f} | {c['median_mm']:.2f} | "
            f"{c['max_deg']:.1f} | {c['over_5mm']}/{c['pairs']} | "
            f"{c['colliding_after']}/{c['pairs']} | "
            f"{h['pairs'] - h['colliding_after']}/{h['pairs']} | {h['median_mm']:.1f} |"
        )
    print(f"(clear, colliding) start pairs per object: {section['starts']}")
    count = section["held_out_samples"]
    print(f"held-out near-surface samples: {count['count']} ({count['clear']} clear)")
    for name, value in section["held_out_collision_auc"].items():
        print(f"collision AUC, held out, {name}: {value:.3f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--fc", nargs="*", default=[], type=Path, help="FC head checkpoints")
    parser.add_argument("--collision", nargs="*", default=[], type=Path, help="collision heads")
    parser.add_argument("--guidance-pairs", type=int, default=16, help="pairs per object")
    parser.add_argument("--pairs", type=int, default=1000, help="pairs per object (FC)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    results = {"fc": fc_section(args.data, args.fc, args.pairs, args.seed)}
    print_fc(results["fc"])
    if args.collision:
        # Beside the shipped checkpoint's own head: since issue 25's item 4 it trains none.
        results["guidance"] = guidance_section(
            args.data, args.collision, args.guidance_pairs, args.seed
        )
        print_guidance(results["guidance"])
    (args.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
