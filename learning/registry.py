"""What makes a learner: the hooks the one training loop (``learning.trainer``) calls.

Every learner of the package (CGDF, SE(3)-DiF, DAGDiff, VCGS and the stability classifiers)
trains through the same loop, writes the same checkpoint record and is loaded back the same way;
what differs is collected in one ``LearnerSpec``. Specs are found by name through
``LEARNER_SPECS`` (module and attribute, imported on first use, so that naming a learner does not
import every model).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

# name -> "module:attribute" of its LearnerSpec.
LEARNER_SPECS = {
    "cgdf": "learning.cgdf_learner:CGDF_SPEC",
    "se3dif": "learning.cgdf_learner:SE3DIF_SPEC",
    "vcgs": "learning.vcgs_training:VCGS_SPEC",
    "dagdiff": "learning.dagdiff_training:DAGDIFF_SPEC",
    "pointnetgpd": "learning.classifier_training:POINTNETGPD_SPEC",
    "cgdf-classifier": "learning.classifier_training:CGDF_CLASSIFIER_SPEC",
}


@dataclass(frozen=True)
class LearnerSpec:
    """The hooks of one learner.

    Attributes:
        name: the command-line name ("cgdf", "dagdiff", ...). display_name: for titles.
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
            all its randomness from ``np.random.default_rng([seed, step, slot])``, so a resumed
            run draws what an uninterrupted one would.
        step_losses: (model, batch, config) -> one tensor per ``loss_names`` entry.
        trainable_parameters: (model, config) -> the parameters the optimiser moves (None:
            all; a head trained on a frozen backbone names the head's).
        prepare_model: (model, config) -> None, called once on a fresh run before training
            (e.g. loading the backbone the config names).
        make_optimiser: (parameters, config) -> the optimiser (None: Adam at
            ``config.train.lr``; the stability classifiers use AdamW).
    """

    name: str
    display_name: str
    loss_names: tuple[str, ...]
    load_config: Callable
    config_from_dict: Callable
    make_dataset: Callable
    dataset_record: Callable
    build_model: Callable
    draw_step: Callable
    step_losses: Callable
    trainable_parameters: Callable | None = None
    prepare_model: Callable | None = None
    make_optimiser: Callable | None = None


def learner_names() -> tuple[str, ...]:
    """The names of every learner, in ``LEARNER_SPECS``' order."""
    return tuple(LEARNER_SPECS)


def learner_spec(name: str) -> LearnerSpec:
    """The ``LearnerSpec`` of a learner.

    Raises:
        ValueError: an unknown name (naming the choices).
    """
    if name not in LEARNER_SPECS:
        raise ValueError(f"unknown learner {name!r}; choose from {', '.join(LEARNER_SPECS)}")
    module, attribute = LEARNER_SPECS[name].split(":")
    return getattr(importlib.import_module(module), attribute)
