"""``drake-grasp train LEARNER --data DIR --out RUN_DIR``: train a learner on a data set.

Learners: CGDF (thesis chapter 3) and SE(3)-DiF (CGDF's model with one global shape code instead
of the tri-plane features: the "w/o conv features" ablation) on the single-arm grasps of the
data set's force-closure pairs; VCGS (a constrained conditional VAE, chapter 3's baseline);
DAGDiff (dual-arm pairs, chapter 5); the stability classifiers Dual-PointNetGPD and
CGDF-Classifier (chapter 4, ``--labels ours|da2``). All take the same options, through one
training loop (``learning.training.loop``). ``--config`` picks the learner's
preset (``tiny`` for tests, ``small`` for a CPU, ``paper`` the released sizes, for a GPU) or a
YAML file (``learning.training.configs``). A checkpoint
(``RUN_DIR/checkpoint.pt``: weights, optimiser, losses, config, data set hash, seed) is written
atomically every few minutes and at the end, with ``loss_curve.png``; ``--resume`` continues a
run that was stopped, even by SIGKILL, with the same losses as an uninterrupted one (CPU).
A folder that holds a run is refused without ``--resume`` or ``--overwrite``, and one run
writes it at a time (its ``.drake_grasp.lock`` names the PID). Ctrl-C saves the checkpoint of
the steps done and prints the command that resumes it (exit status 130); a resumed run already
at ``--steps`` is left as it is, said on stderr (exit status 0, as ``build --resume`` skips a
built object). A checkpoint that cannot be read (empty, truncated, not ours, or holding
pickled code) is exit status 2 with one line naming it.
Under ``torchrun --nproc-per-node K drake-grasp train ...`` each step's objects are split over
the K processes. torch is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from drake_grasp.commands.common import (
    add_torch_options,
    import_learning,
    positive_float,
    positive_int,
)

# The flags that set a field of some learners' configs (each spec's ``config_flags`` names its).
CONFIG_FLAGS = ("labels", "backbone", "stage")


def register(subparsers) -> None:
    # The registry's names only: no spec, model or torch is imported before the command runs.
    from learning.registry import learner_names

    train = subparsers.add_parser(
        "train",
        help="train a learner (CGDF, SE(3)-DiF, VCGS, DAGDiff, classifiers) on a data set folder",
        description=__doc__.splitlines()[0],
    )
    train.add_argument("model", choices=learner_names(), help="the learner")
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
    existing = train.add_mutually_exclusive_group()
    existing.add_argument(
        "--resume", action="store_true", help="continue from RUN_DIR's checkpoint"
    )
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run RUN_DIR holds (without it, or --resume, such a folder is refused)",
    )
    train.add_argument(
        "--labels",
        choices=("ours", "da2"),
        help="stability classifiers and dagdiff (its FC head): train on our force-closure "
        "labels or on DA2's (config field labels)",
    )
    train.add_argument(
        "--backbone",
        metavar="CKPT",
        help="cgdf-classifier: the CGDF checkpoint whose descriptor it classifies (default: "
        "the shipped learning/checkpoints/cgdf_small.pt, trained on the library's objects, not "
        "on --data: the run names the backbone's data set at its start and warns when it is "
        "not --data's); dagdiff head stages: the backbone run they train on (config field "
        "backbone)",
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
    learning = import_learning(args)
    from learning.registry import LEARNERS, learner_spec
    from learning.training.loop import TrainingInterrupted

    overrides = {}
    for flag in CONFIG_FLAGS:
        value = getattr(args, flag)
        if value is None:
            continue
        if flag not in learner_spec(args.model).config_flags:
            takers = [name for name, spec in LEARNERS.items() if flag in spec.config_flags]
            raise ValueError(f"--{flag} applies to {' and '.join(takers)}, not {args.model}")
        overrides[flag] = value

    try:
        result = learning.train(
            args.data,
            out=args.out,
            learner=args.model,
            config=args.config,
            overrides=overrides or None,
            steps=args.steps,
            minutes=args.minutes,
            resume=args.resume,
            overwrite=args.overwrite,
            seed=args.seed,
            device=args.device,
            threads=args.threads,
            progress=not args.no_progress,
        )
    except TrainingInterrupted as stopped:
        raise KeyboardInterrupt(
            f"checkpoint of step {stopped.step} saved in {stopped.checkpoint}; resume with: "
            f"{resume_command(args)}"
        ) from None
    if os.environ.get("RANK", "0") != "0":
        return 0  # under torchrun the first process reports
    if result.new_steps == 0 and args.resume:
        asked = f"--steps {args.steps}" if args.steps is not None else "the default 1000 steps"
        print(
            f"{result.checkpoint} already holds {result.steps} steps ({asked} asked): nothing "
            f"to train; give --steps above {result.steps} to continue it",
            file=sys.stderr,
        )
        return 0
    last = result.losses[-1, 0] if len(result.losses) else float("nan")
    print(
        f"{result.steps} steps, last loss {last:.4f}, {result.seconds:.1f} s; "
        f"checkpoint {result.checkpoint}",
        file=sys.stderr,
    )
    return 0


def resume_command(args: argparse.Namespace) -> str:
    """The ``drake-grasp train`` command line that resumes the run of ``args``.

    The config and the config flags are the checkpoint's (a resume reads them from it); the
    budget, seed and torch options are repeated.
    """
    words = ["drake-grasp", "train", args.model, "--data", args.data, "--out", args.out]
    if args.steps is not None:
        words += ["--steps", str(args.steps)]
    if args.minutes is not None:
        words += ["--minutes", str(args.minutes)]
    if args.seed != 0:
        words += ["--seed", str(args.seed)]
    if args.device != "cpu":
        words += ["--device", args.device]
    if args.threads is not None:
        words += ["--threads", str(args.threads)]
    return shlex.join([*words, "--resume"])
