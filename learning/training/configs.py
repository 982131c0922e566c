"""How every learner's config is made: presets, YAML files, overrides, the shared optimisation.

``tiny`` is for the tests (seconds), ``small`` trains on a 2-core CPU in minutes, ``paper``
has the sizes of the released code (docs/design.md; a GPU). A YAML file overrides any field of
a preset: ``preset: small`` at its top picks the base (``tiny`` by default) and the other keys
are the dataclass fields, e.g.::

    preset: small
    train: {lr: 3.0e-4, objects_per_batch: 2}
    sampler: {steps: 40}

The defaults live in each learner's ``config`` module only; the command line passes what the
user gave and nothing else.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import yaml

from drake_grasp.config_types import field_types, join_key, typed_value


@dataclass
class TrainConfig:
    """The optimisation.

    Attributes:
        lr: Adam learning rate. objects_per_batch: objects per step (each with
            ``data.grasps_per_object`` grasps).
        denoise_weight, sdf_weight: loss = denoise_weight L1(dE/dx, z/std) + sdf_weight SDF L1.
        sdf_clip: (min, max) m, both prediction and target are clipped (released: (-10, 0.6) in
            x8 units).
        checkpoint_minutes: wall-clock minutes between checkpoints.
        checkpoint_steps: also checkpoint every this many steps (0: off).
        grad_clip: max gradient norm (0: off).
        lr_decay_steps: the learning rate follows a half cosine from ``lr`` down to
            ``lr_final_fraction`` lr over this many steps and stays there (0: constant ``lr``,
            released). Sample quality swung by a quarter between checkpoints 3 minutes apart
            at a constant rate (issue 25).
        ema_decay: the checkpoint also keeps an exponential moving average of the parameters
            with this decay, and generation reads it (0: off, released).
    """

    lr: float = 5e-4
    objects_per_batch: int = 4
    denoise_weight: float = 0.1
    sdf_weight: float = 1.0
    sdf_clip: tuple[float, float] = (-1.25, 0.075)
    checkpoint_minutes: float = 5.0
    checkpoint_steps: int = 0
    grad_clip: float = 0.0
    lr_decay_steps: int = 0
    lr_final_fraction: float = 0.1
    ema_decay: float = 0.0


def learning_rate_factor(train: TrainConfig, step: int) -> float:
    """The factor on the initial learning rate at a step (0-based): ``lr_decay_steps``' half
    cosine from 1 to ``lr_final_fraction``, then flat."""
    if train.lr_decay_steps <= 0:
        return 1.0
    progress = min(step, train.lr_decay_steps) / train.lr_decay_steps
    final = train.lr_final_fraction
    return final + (1 - final) * 0.5 * (1 + math.cos(math.pi * progress))


def named_preset(presets: dict, name: str, *, kind: str = "config"):
    """A fresh config from ``presets`` (name -> builder), every learner's preset lookup.

    Raises:
        ValueError: a name that is not a preset (naming ``kind`` and the choices).
    """
    if name not in presets:
        raise ValueError(f"unknown {kind} preset {name!r}; choose from {', '.join(presets)}")
    return presets[name]()


def update_dataclass(instance, values: dict, where: str):
    """``instance`` with the fields of ``values`` replaced (nested dataclasses recursively).

    Every value is type-checked against its field's annotation first
    (``drake_grasp.config_types.typed_value``: an integral float for an integer, a number for a
    float, ...), so a mistyped value is refused with its dotted key, never converted wrongly.

    Args:
        instance: the config (a dataclass) the values override.
        values: field name -> value, nested mappings for nested dataclasses.
        where: the source, for messages (a file name, "overrides"; a nested call adds
            ": section.field").

    Raises:
        ValueError: an unknown field, or a value of another type (naming the source, the dotted
            key, the expected type and the value).
    """
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected a mapping, got {values!r}")
    types = field_types(type(instance))
    changes = {}
    for key, value in values.items():
        at = join_key(where, key)
        if key not in types:
            raise ValueError(
                f"{at}: unknown field {key!r} of {type(instance).__name__}; expected one of "
                f"{', '.join(sorted(types))}"
            )
        current = getattr(instance, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ValueError(f"{at}: expected a mapping, got {value!r}")
            changes[key] = update_dataclass(current, value, at)
        else:
            changes[key] = typed_value(value, types[key], at)
    return dataclasses.replace(instance, **changes)


def with_field_defaults(values: dict, config_type: type) -> dict:
    """``values`` (a config's ``to_dict()``) with every field it lacks set to the dataclass
    field's own default, recursively.

    A checkpoint stores its whole config; a field it lacks was added after it was written, so
    it trained and sampled with that field's default (the released value), not with what a
    preset says today (``small`` carries issue 25's recipe).
    """
    defaults = config_type()
    out = dict(values)
    for f in dataclasses.fields(config_type):
        default = getattr(defaults, f.name)
        if f.name not in out:
            out[f.name] = (
                dataclasses.asdict(default) if dataclasses.is_dataclass(default) else default
            )
        elif dataclasses.is_dataclass(default) and isinstance(out[f.name], dict):
            out[f.name] = with_field_defaults(out[f.name], type(default))
    return out


def config_from_mapping(values: dict, preset_config, *, where: str):
    """A config from a mapping: ``preset`` picks the base (``tiny`` if absent) through
    ``preset_config(name)``, the other keys override its fields (``update_dataclass``)."""
    values = dict(values)
    base = preset_config(str(values.pop("preset", "tiny")))
    return update_dataclass(base, values, where)


def load_preset_or_yaml(name_or_path, *, config_type: type, presets, preset_config, from_dict):
    """The rules of every learner's ``load_config``, in one place.

    Args:
        name_or_path: None (the ``small`` preset), a config of ``config_type`` (returned as
            is), a preset name, or a YAML file (``preset:`` and overrides, ``from_dict``).
        config_type: the learner's config dataclass. presets: its preset names.
        preset_config: name -> a fresh preset. from_dict: (mapping, where=) -> a config.

    Raises:
        ValueError: a config of another type, an unknown preset or field, a file that is not
            YAML or not a mapping (naming it and the choices).
        FileNotFoundError: a path that does not exist.
    """
    if name_or_path is None:
        return preset_config("small")
    if isinstance(name_or_path, config_type):
        return name_or_path
    if dataclasses.is_dataclass(name_or_path):
        raise ValueError(
            f"a {type(name_or_path).__name__} is not a {config_type.__name__}; pass one, a "
            f"preset ({', '.join(presets)}) or a YAML file"
        )
    text = str(name_or_path)
    if text in presets:
        return preset_config(text)
    return from_dict(yaml_values(text, presets), where=text)


YAML_SUFFIXES = (".yaml", ".yml")


def yaml_values(path: str | os.PathLike, presets=()) -> dict:
    """The mapping of a YAML config file (``preset:`` and overrides), not yet a config.

    Raises:
        ValueError: not a .yaml file (naming ``presets``, the other choices), not YAML, or not
            a mapping. FileNotFoundError: no such file.
    """
    text = str(path)
    path = Path(text)
    if path.suffix.lower() not in YAML_SUFFIXES:
        raise ValueError(f"--config {text!r}: expected one of {', '.join(presets)} or a .yaml file")
    if not path.is_file():
        raise FileNotFoundError(f"config file {text!r} does not exist")
    try:
        values = yaml.safe_load(path.read_text()) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        detail = " ".join(str(error).split())
        raise ValueError(f"config file {text!r} is not YAML: {detail}") from None
    if not isinstance(values, dict):
        raise ValueError(f"config file {text!r}: expected a mapping at the top level")
    return values


class ConfigFunctions(NamedTuple):
    """A learner's config functions (``config_functions``).

    Attributes:
        preset_config: name -> a fresh preset (ValueError naming the choices).
        config_from_dict: (mapping, *, where="config") -> a config: ``preset`` picks the base
            (``tiny`` if absent), the other keys override its fields; checked.
        load_config: (preset name | YAML path | config | None) -> a config
            (``load_preset_or_yaml``: None is ``small``, a config is returned as is); checked.
    """

    preset_config: Callable
    config_from_dict: Callable
    load_config: Callable


def config_functions(
    config_type: type, presets: dict, *, kind: str = "config", check: Callable | None = None
) -> ConfigFunctions:
    """The preset, mapping and file loaders of a learner whose config is ``config_type``.

    Args:
        config_type: the learner's config dataclass. presets: name -> builder.
        kind: the presets' name in messages ("unknown {kind} preset ...").
        check: (config, *, where) -> the config or ValueError, applied to every config loaded
            (from a mapping, a file or as given), so that training and generation alike (a
            checkpoint's stored config) refuse an unusable one. None: no check.
    """

    def checked(config, where: str = "config"):
        return config if check is None else check(config, where=where)

    def preset_config(name: str):
        return named_preset(presets, name, kind=kind)

    def config_from_dict(values: dict, *, where: str = "config"):
        return checked(config_from_mapping(values, preset_config, where=where), where)

    def load_config(name_or_path):
        return checked(
            load_preset_or_yaml(
                name_or_path,
                config_type=config_type,
                presets=presets,
                preset_config=preset_config,
                from_dict=config_from_dict,
            )
        )

    return ConfigFunctions(preset_config, config_from_dict, load_config)
