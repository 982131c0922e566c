"""``drake-grasp train LEARNER --data DIR --out RUN_DIR``: train a learner on a data set.

Learners: CGDF (thesis chapter 3) and SE(3)-DiF (CGDF's model with one global shape code instead
of the tri-plane features: the "w/o conv features" ablation) on the single-arm grasps of the
data set's force-closure pairs; VCGS (a constrained conditional VAE, chapter 3's baseline);
DAGDiff (dual-arm pairs, chapter 5); the stability classifiers Dual-PointNetGPD and
CGDF-Classifier (chapter 4, ``--labels ours|da2``). All take the same options, through one
training loop (``learning.trainer``). ``--config`` picks the learner's
preset (``tiny`` for tests, ``small`` for a CPU, ``paper`` the released sizes, for a GPU) or a
YAML file (``learning.configs``). A checkpoint
(``RUN_DIR/checkpoint.pt``: weights, optimiser, losses, config, data set hash, seed) is written
atomically every few minutes and at the end, with ``loss_curve.png``; ``--resume`` continues a
run that was stopped, even by SIGKILL, with the same losses as an uninterrupted one (CPU).
Under ``torchrun --nproc-per-node K drake-grasp train ...`` each step's objects are split over
the K processes. torch is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import os
import sys

from drake_grasp.commands.common import (
    add_torch_options,
    import_learning,
    positive_float,
    positive_int,
)

# The learners of learning.learners.LEARNER_SPECS (named here: the core never imports learning
# before a command runs), and the flags that set a field of some learners' configs.
LEARNERS = ("cgdf", "se3dif", "dagdiff", "vcgs", "pointnetgpd", "cgdf-classifier")
CONFIG_FLAGS = {
    "labels": ("pointnetgpd", "cgdf-classifier", "dagdiff"),
    "backbone": ("cgdf-classifier", "dagdiff"),
    "stage": ("dagdiff",),
}


def register(subparsers) -> None:
    train = subparsers.add_parser(
        "train",
        help="train a learner (CGDF, SE(3)-DiF, VCGS, DAGDiff, classifiers) on a data set folder",
        description=__doc__.splitlines()[0],
    )
    train.add_argument("model", choices=LEARNERS, help="the learner")
    train.add_argument("--data", required=True, help="data set folder (drake-grasp build)")
    train.add_argument("--out", required=True, help="run folder (checkpoint, loss curve)")
    train.add_argument(
        "--config",
        help="tiny, small, paper (the learner's preset) or a YAML file (default: small; with "
        "--resume the run's own)",
    )
    budget = train.add_mutually_exclusive_group()
    budget.add_argument(
        "--steps", type=positive_int, help="total steps, resumed ones included (default 1000)"
    )
    budget.add_argument("--minutes", type=positive_float, help="train for this long instead")
    train.add_argument("--resume", action="store_true", help="continue from RUN_DIR's checkpoint")
    train.add_argument(
        "--labels",
        choices=("ours", "da2"),
        help="stability classifiers and dagdiff (its FC head): train on our force-closure "
        "labels or on DA2's (config field labels)",
    )
    train.add_argument(
        "--backbone",
        metavar="CKPT",
        help="cgdf-classifier: the CGDF checkpoint whose descriptor it classifies; dagdiff "
        "head stages: the backbone run they train on (config field backbone)",
    )
    train.add_argument(
        "--stage",
        choices=("backbone", "fc", "collision"),
        help="dagdiff: the backbone, or a head (FC afterwards, collision) on the frozen "
        "--backbone (config field stage)",
    )
    train.add_argument("--seed", type=int, default=0, help="seed of every random draw")
    add_torch_options(train)
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    overrides = {}
    for flag, learners in CONFIG_FLAGS.items():
        value = getattr(args, flag)
        if value is None:
            continue
        if args.model not in learners:
            raise ValueError(f"--{flag} applies to {' and '.join(learners)}, not {args.model}")
        overrides[flag] = value
    learning = import_learning(args)
    result = learning.train(
        args.data,
        out=args.out,
        learner=args.model,
        config=args.config,
        overrides=overrides or None,
        steps=args.steps,
        minutes=args.minutes,
        resume=args.resume,
        seed=args.seed,
        device=args.device,
        progress=not args.no_progress,
    )
    if os.environ.get("RANK", "0") != "0":
        return 0  # under torchrun the first process reports
    last = result.losses[-1, 0] if len(result.losses) else float("nan")
    print(
        f"{result.steps} steps, last loss {last:.4f}, {result.seconds:.1f} s; "
        f"checkpoint {result.checkpoint}",
        file=sys.stderr,
    )
    return 0
