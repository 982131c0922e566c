"""Type checks of a configuration mapping (a YAML file's) against its dataclass schema.

A config file is turned into a config dataclass by Drake's ``yaml_load_typed`` (the core's
``BuildConfig``, ``ReportConfig``) or by ``learning.training.configs.update_dataclass`` (the
learners).
Neither named the key of every mistyped value: a string for a number failed inside ``float()``
as ``could not convert string to float: 'fast'``, and ``int(100.7)`` truncated to 100 silently.
Here every value is checked against its field's annotation before it is used, and an error
names the dotted key, the type the field expects and the value given.

The rules (``typed_value``):

* an integer field takes an integer, or a float that is integral (``100.0`` -> 100), never a
  fractional one (``100.7``) nor a boolean;
* a number (float) field takes an integer or a float, or a string that reads as a number
  (``1e-4``: YAML 1.1, which PyYAML follows, reads exponents without a dot as strings);
* a string field takes a string; a boolean field takes ``true`` or ``false``;
* lists and tuples are checked element by element (a tuple's length too); ``X | None`` takes
  null or an ``X``; a nested dataclass takes a mapping, checked field by field, unknown keys
  refused;
* annotations this module does not know (Drake's own config structs) are left to their loader.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from typing import Any

# A number as YAML 1.2 (and Drake's loader) reads it, e.g. "1e-4", "-2.5E3", ".5".
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def field_types(schema: type) -> dict[str, Any]:
    """The resolved annotation of every field of a dataclass type (name -> type)."""
    hints = typing.get_type_hints(schema)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(schema)}


def describe(annotation: Any) -> str:
    """What a field of this annotation takes, in words ("an integer", "a list of numbers")."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        options = [describe(a) for a in args if a is not type(None)]
        return " or ".join(options) + (" or null" if type(None) in args else "")
    if origin is list:
        return f"a list of {_plural(args[0])}" if args else "a list"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        return f"a list of {len(args)} {_plural(args[0])}" if args else "a list"
    words = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if annotation in words:
        return words[annotation]
    if dataclasses.is_dataclass(annotation):
        return f"a mapping (the fields of {annotation.__name__})"
    return getattr(annotation, "__name__", str(annotation))


def _plural(annotation: Any) -> str:
    words = {bool: "booleans", int: "integers", float: "numbers", str: "strings"}
    return words.get(annotation, describe(annotation))


def _refuse(where: str, annotation: Any, value: Any) -> ValueError:
    return ValueError(f"{where}: expected {describe(annotation)}, got {value!r}")


def typed_value(value: Any, annotation: Any, where: str) -> Any:
    """``value`` checked against a field's annotation, converted where that loses nothing.

    Args:
        value: the value read from YAML. annotation: the field's resolved type.
        where: the file and dotted key, for the message (e.g. "run.yaml: train.lr").

    Returns:
        The value (an integral float as int, an int for a float field as float, a tuple field's
        list as a tuple, a nested dataclass's mapping as a checked dict).

    Raises:
        ValueError: a value of another type (naming ``where``, the expected type and the value).
    """
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return typed_value(value, option, where)
            except ValueError:
                continue
        raise _refuse(where, annotation, value)
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise _refuse(where, annotation, value)
    if annotation is int:
        if isinstance(value, bool):
            raise _refuse(where, annotation, value)
        if isinstance(value, int):
            return value
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            return int(value)
        if isinstance(value, str) and re.fullmatch(r"[-+]?\d+", value.strip()):
            return int(value)
        raise _refuse(where, annotation, value)
    if annotation is float:
        if isinstance(value, bool):
            raise _refuse(where, annotation, value)
        if isinstance(value, int | float):
            return float(value)
        if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
            return float(value)
        raise _refuse(where, annotation, value)
    if annotation is str:
        if isinstance(value, str):
            return value
        raise _refuse(where, annotation, value)
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise _refuse(where, annotation, value)
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            element = args[0] if args else Any
            items = [typed_value(v, element, f"{where}[{i}]") for i, v in enumerate(value)]
        else:
            if args and len(value) != len(args):
                raise _refuse(where, annotation, value)
            items = [
                typed_value(v, a, f"{where}[{i}]")
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            ]
        return items if origin is list else tuple(items)
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        if not isinstance(value, dict):
            raise _refuse(where, annotation, value)
        return check_mapping(value, annotation, where=where)
    return value


def check_mapping(values: dict, schema: type, *, where: str) -> dict:
    """A mapping's values checked against a dataclass's fields (``typed_value`` each).

    Args:
        values: field name -> value (nested mappings for nested dataclasses).
        schema: the dataclass type. where: the file and the dotted key of ``values`` (e.g.
            "run.yaml: train"; a bare file name for the top level).

    Returns:
        A dict of the checked (converted) values.

    Raises:
        ValueError: an unknown key or a value of another type (naming the dotted key).
    """
    types_ = field_types(schema)
    checked = {}
    for key, value in values.items():
        if key not in types_:
            raise ValueError(
                f"{join_key(where, key)}: unknown field {key!r} of {schema.__name__}; expected one "
                f"of {', '.join(sorted(types_))}"
            )
        checked[key] = typed_value(value, types_[key], join_key(where, key))
    return checked


def join_key(where: str, key: str) -> str:
    """A message's location one key deeper: "run.yaml" + "train" -> "run.yaml: train",
    "run.yaml: train" + "lr" -> "run.yaml: train.lr"."""
    return f"{where}.{key}" if ": " in where else f"{where}: {key}"
