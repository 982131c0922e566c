"""DAGDiff's heads measured (issue 25 item 2): the force-closure head's AUC on clean pairs and
what collision guidance alone does to collision-free data pairs.

FC head: every object of the data set's training and held-out splits (``data.held_out_*``), a
fixed draw of its labelled pairs (``--pairs`` per object) and of its cloud, read clean (t at the
final phase, no noise). Rows: the head of each ``--fc`` checkpoint (``model.fc_logit``), the
shipped checkpoint's released head (the descriptor of the pair alone, trained on noisy pairs)
and a logistic regression on the geometric pair features alone (``pair_features``, standardised
by the training objects' statistics; fitted on the training split's draw), all on the same
pairs. AUC is pooled over the split's objects and per object.

Guidance: ``--guidance-pairs`` data pairs per training object whose grasps the scene's exact
query calls clear, moved by the sampler's refinement steps with the energy's weight set to 0
(collision guidance only, noise-free at the final phase); reported: the displacement of each
pair's grasps (the larger of its two arms, mm and degrees), and how many pairs the same query
then finds colliding. Rows: the released potential (w_C logit p_free) and the new one
(w_C log p_free), each with the shipped collision head and with each ``--collision`` run's.

    .venv/bin/python analysis/dagdiff_heads.py --data /work/exp/dd_heads/data \
        --fc runs/fc/checkpoint.pt --collision runs/collision/checkpoint.pt \
        --out analysis/dagdiff_heads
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
from learning.data.pairs import PairDataset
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
    shipped, config, _ = load_checkpoint(SHIPPED, learner="dagdiff")
    draws = {s: object_draws(data, config, s, pairs, seed) for s in ("train", "held_out")}
    rows = {}
    features = {s: [features_of(shipped, d) for d in draws[s]] for s in draws}
    fit = logistic_regression(
        np.concatenate(features["train"]), np.concatenate([d.labels for d in draws["train"]])
    )
    rows["geometric features, logistic regression"] = {
        s: split_row([fit(f) for f in features[s]], draws[s]) for s in draws
    }
    rows["shipped (released head: noisy pairs, descriptor alone)"] = {
        s: split_row([released_fc_scores(SHIPPED, shipped, d) for d in draws[s]], draws[s])
        for s in draws
    }
    for path in fc_ckpts:
        model, _, state = load_checkpoint(path, learner="dagdiff")
        name = f"{path.parent.name} ({state['step']} steps, {state['train_seconds'] / 60:.1f} min)"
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--fc", nargs="*", default=[], type=Path, help="FC head checkpoints")
    parser.add_argument("--pairs", type=int, default=1000, help="pairs per object (FC)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    results = {"fc": fc_section(args.data, args.fc, args.pairs, args.seed)}
    print_fc(results["fc"])
    (args.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
