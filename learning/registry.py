"""Every learner of the package, by name: what it is from config to generation, in one record.

A learner (CGDF, SE(3)-DiF, VCGS, DAGDiff and the two stability classifiers) is one
``LearnerSpec``: its config, data set, model, losses and training hooks (what the one training
loop, ``learning.training.loop``, calls), how it generates, the checkpoint the package ships for
it, and how it describes a batch. ``LEARNERS`` is the only list of learner names: the commands,
ranking and analysis ask it (``learner_names``, ``learner_spec``). Specs are imported on first
use, so that naming a learner imports neither torch nor any model (the command line builds its
choices from the names alone).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

# The package's shipped checkpoints (learning/checkpoints/README.md): a spec names its own file.
CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
KINDS = ("single-arm", "dual-arm", "classifier")


@dataclass(frozen=True)
class LearnerSpec:
    """One learner's whole life.

    Attributes:
        name: the command-line name ("cgdf", "dagdiff", ...). display_name: for titles.
        kind: "single-arm" (generates single grasps, pairs them by a heuristic), "dual-arm"
            (generates pairs) or "classifier" (scores candidate pairs: ``learning.generation.
            ranking``).
        loss_names: the columns of the loss history; column 0 is the total that is minimised.
        load_config: (preset name | YAML path | config | None) -> the learner's config, a
            dataclass with ``preset``, ``to_dict()`` and a ``train`` field holding ``lr``,
            ``objects_per_batch``, ``checkpoint_minutes``, ``checkpoint_steps``, ``grad_clip``.
        config_from_dict: a checkpoint's stored config (``to_dict()``) -> the config.
        make_dataset: (data, config, *, split, seed, progress) -> a data set with ``hash`` and
            ``objects`` (each with ``path``).
        dataset_record: (data set) -> extra fields of the checkpoint record (e.g. the gripper),
            which ``build_model`` reads back.
        build_model: (config, record) -> a fresh ``torch.nn.Module``; ``record`` holds
            ``dataset_record``'s fields (a fresh run) or is the checkpoint's record (loading).
        draw_step: (data set, config, seed, step, slots) -> the batch of those object slots;
            all its randomness from ``np.random.default_rng([seed, step, slot])``
            (``learning.data.transforms.slot_batch``), so a resumed run draws what an
            uninterrupted one would.
        step_losses: (model, batch, config) -> one tensor per ``loss_names`` entry.
        describe_batch: (config) -> what one step trains on, e.g. "2 objects x 32 grasps".
        config_flags: the config fields that ``drake-grasp train``'s flags of the same name
            (``--labels``, ``--backbone``, ``--stage``) may set.
        trainable_parameters: (model, config) -> the parameters the optimiser moves (None:
            all; a head trained on a frozen backbone names the head's).
        prepare_model: (model, config) -> None, called once on a fresh run before training
            (e.g. loading the backbone the config names).
        make_optimiser: (parameters, config) -> the optimiser (None: Adam at
            ``config.train.lr``; the stability classifiers use AdamW).
        generate: (ckpt, **options) -> the learner's generation result (``drake-grasp
            generate``; None: it does not generate, a classifier ranks).
        shipped_checkpoint: the ``small`` checkpoint the package ships (None: none).
    """

    name: str
    display_name: str
    kind: str
    loss_names: tuple[str, ...]
    load_config: Callable
    config_from_dict: Callable
    make_dataset: Callable
    dataset_record: Callable
    build_model: Callable
    draw_step: Callable
    step_losses: Callable
    describe_batch: Callable
    config_flags: tuple[str, ...] = ()
    trainable_parameters: Callable | None = None
    prepare_model: Callable | None = None
    make_optimiser: Callable | None = None
    generate: Callable | None = None
    shipped_checkpoint: Path | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"learner {self.name}: kind {self.kind!r} is not one of {KINDS}")


class _Specs(Mapping):
    """name -> ``LearnerSpec``, each imported from its "module:attribute" on first use."""

    def __init__(self, where: dict[str, str]) -> None:
        self._where = where

    def __getitem__(self, name: str) -> LearnerSpec:
        module, attribute = self._where[name].split(":")
        return getattr(importlib.import_module(module), attribute)

    def __iter__(self) -> Iterator[str]:
        return iter(self._where)

    def __len__(self) -> int:
        return len(self._where)


# name -> "module:attribute" of its spec: the one list of learner names.
SPEC_PATHS = {
    "cgdf": "learning.cgdf.spec:CGDF_SPEC",
    "se3dif": "learning.cgdf.spec:SE3DIF_SPEC",
    "vcgs": "learning.vcgs.spec:VCGS_SPEC",
    "dagdiff": "learning.dagdiff.spec:DAGDIFF_SPEC",
    "pointnetgpd": "learning.classifiers.spec:POINTNETGPD_SPEC",
    "cgdf-classifier": "learning.classifiers.spec:CGDF_CLASSIFIER_SPEC",
}
LEARNERS: Mapping[str, LearnerSpec] = _Specs(SPEC_PATHS)


def learner_names() -> tuple[str, ...]:
    """The names of every learner, in ``LEARNERS``' order (no spec is imported)."""
    return tuple(LEARNERS)


def learner_spec(name: str) -> LearnerSpec:
    """The ``LearnerSpec`` of a learner.

    Raises:
        ValueError: an unknown name (naming the choices).
    """
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; choose from {', '.join(LEARNERS)}")
    return LEARNERS[name]


def learners_of_kind(*kinds: str) -> tuple[str, ...]:
    """The names of the learners of these kinds (imports every spec)."""
    return tuple(name for name, spec in LEARNERS.items() if spec.kind in kinds)


def shipped_checkpoint(name: str) -> Path:
    """The learner's shipped ``small`` checkpoint.

    Raises:
        ValueError: an unknown learner.
        FileNotFoundError: the package ships none for it, or the file is missing (naming the
            fix).
    """
    path = learner_spec(name).shipped_checkpoint
    if path is None:
        shipping = [n for n, spec in LEARNERS.items() if spec.shipped_checkpoint is not None]
        raise FileNotFoundError(
            f"the package ships no {name} checkpoint (only {', '.join(shipping)}); train one "
            f"with drake-grasp train {name} and pass it with --ckpt"
        )
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped {name} checkpoint ({path} is missing); train one with drake-grasp "
            f"train {name} and pass it with --ckpt"
        )
    return path
