"""Checkpoint files as plain data: written so that reading them can never run code.

A checkpoint is what people share, and ``torch.load`` of an arbitrary pickle runs whatever its
author put in it. So every record is stored as plain data only (tensors, numbers, strings,
None, lists, tuples and dicts of them: what ``torch.load(..., weights_only=True)`` accepts) and
every checkpoint is read with ``weights_only=True``. A file that holds anything else (a numpy
array or a ``TorchVersion`` of the older format, or a stranger's pickled callable) is refused
with one line, and the code inside it never runs.

A checkpoint of the older format that you trust converts once, keeping every tensor bit for
bit::

    python -m learning.training.convert_checkpoint OLD.pt NEW.pt
"""

from __future__ import annotations

import os
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np
import torch

from drake_grasp.files import atomic_output

# Bumped whenever a change to the modules or the diffusion coordinates makes older checkpoints
# unloadable or wrong (2: translations scaled by DiffusionConfig.translation_scale).
MODEL_VERSION = 2
# What every record of ours holds (``learning.training.loop.train``'s ``save``).
REQUIRED_FIELDS = ("model", "config", "model_version")
CONVERT_COMMAND = "python -m learning.training.convert_checkpoint"
# Relative checkpoint paths may name files from here (``find_checkpoint``).
REPOSITORY = Path(__file__).resolve().parents[2]
# torch.save writes a zip archive (since torch 1.6); its older format starts as a pickle does.
ZIP_MAGIC = b"PK\x03\x04"
PICKLE_PROTOCOL_OPCODE = b"\x80"


class CheckpointError(ValueError):
    """A file that is not a readable checkpoint of ours (the message names it and why)."""


def plain_data(value, where: str = "record"):
    """``value`` as the plain data ``torch.load(..., weights_only=True)`` reads back.

    numpy arrays become tensors (same dtype and values), numpy scalars Python numbers, ``str``
    subclasses (``torch.__version__`` is a ``TorchVersion``) and paths ``str``.

    Args:
        value: a checkpoint record or part of it.
        where: its place in the record, for the message.

    Raises:
        TypeError: anything else (a dataclass, a function...), naming where it is.
    """
    if value is None or isinstance(value, (bool, int, float, torch.Tensor)):
        return value
    if isinstance(value, str):
        return str(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {
            plain_data(k, f"{where} key"): plain_data(v, f"{where}.{k}") for k, v in value.items()
        }
    if isinstance(value, (list, tuple)):
        items = [plain_data(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return items if isinstance(value, list) else tuple(items)
    raise TypeError(
        f"checkpoint field {where} is a {type(value).__qualname__}, not plain data (tensors, "
        "numbers, strings, lists, dicts); store its fields instead"
    )


def save_checkpoint(path: str | os.PathLike, record: dict) -> Path:
    """Writes ``record`` (made ``plain_data``) to ``path`` atomically; returns the path."""
    record = plain_data(record)
    with atomic_output(path) as temporary:
        torch.save(record, temporary)
    return Path(path)


def read_checkpoint(path: str | os.PathLike) -> dict:
    """A checkpoint's record (on the CPU), read as plain data and checked to be ours.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError (a ValueError), one line naming the file: an empty, truncated or
            damaged file, a file that is not a torch checkpoint or not one of drake-grasp's, a
            file holding pickled objects (refused unread: loading them could run code), or
            another model version.
    """
    path = Path(path)
    name = repr(str(path))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {name} does not exist")
    with open(path, "rb") as file:
        head = file.read(len(ZIP_MAGIC))
    if not head:
        raise CheckpointError(f"checkpoint {name} is empty (0 bytes); copy it again or retrain")
    if not (head.startswith(ZIP_MAGIC) or head.startswith(PICKLE_PROTOCOL_OPCODE)):
        kind = "a text file" if _looks_like_text(path) else "some other file"
        raise CheckpointError(
            f"checkpoint {name} is not a torch checkpoint ({kind}); give the checkpoint.pt of "
            "a drake-grasp train run"
        )
    if head.startswith(ZIP_MAGIC) and not zipfile.is_zipfile(path):
        raise CheckpointError(
            f"checkpoint {name} is truncated ({path.stat().st_size} bytes, without the end of "
            "its zip archive); copy it again or retrain"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        found = re.search(r"GLOBAL ([\w.]+)", str(error))
        if found is None:
            raise CheckpointError(
                f"checkpoint {name} is damaged ({first_line(error)}); copy it again or retrain"
            ) from None
        raise CheckpointError(
            f"checkpoint {name} holds pickled Python objects ({found.group(1)}) that could run "
            "code when loaded, so it is refused unread; a drake-grasp checkpoint of the older "
            f"format that you trust converts with: {CONVERT_COMMAND} {path} NEW.pt"
        ) from None
    except Exception as error:  # torch's zip reader: RuntimeError, OSError, EOFError, KeyError
        raise CheckpointError(
            f"checkpoint {name} is truncated or damaged ({first_line(error)}); copy it again "
            "or retrain"
        ) from None
    return checked_record(state, name)


def model_weights(record: dict) -> dict:
    """The weights a checkpoint generates with: ``record["model"]`` with the parameters'
    exponential moving average (``record["ema_parameters"]``, ``TrainConfig.ema_decay``) in
    place of the parameters where the run kept one. Resuming reads ``record["model"]``."""
    return {**record["model"], **record.get("ema_parameters", {})}


def checked_record(state, name: str) -> dict:
    """``state`` if it is a record of ours of this code's model version.

    Raises:
        CheckpointError: not a dict with ``REQUIRED_FIELDS``, or another model version.
    """
    missing = [f for f in REQUIRED_FIELDS if f not in state] if isinstance(state, dict) else []
    if not isinstance(state, dict) or missing or not isinstance(state["model"], dict):
        what = f"no {', '.join(missing)}" if missing else f"a {type(state).__name__}"
        raise CheckpointError(
            f"checkpoint {name} is a torch file but not a drake-grasp checkpoint ({what}); give "
            "the checkpoint.pt of a drake-grasp train run"
        )
    if state["model_version"] != MODEL_VERSION:
        raise CheckpointError(
            f"checkpoint {name} holds model version {state['model_version']}, this code reads "
            f"version {MODEL_VERSION}; retrain it with drake-grasp train"
        )
    return state


def convert_checkpoint(old: str | os.PathLike, new: str | os.PathLike) -> Path:
    """Re-saves a TRUSTED checkpoint of the older format as plain data (``new`` may be ``old``).

    The old file is unpickled in full (``weights_only=False``): only convert files you trust.
    The new one is read back with ``read_checkpoint`` and every tensor compared with the old
    file's, bit for bit.

    Returns:
        ``new``.

    Raises:
        CheckpointError: ``old`` is not a record of ours, or the copy differs (naming where).
    """
    old, new = Path(old), Path(new)
    state = checked_record(torch.load(old, map_location="cpu", weights_only=False), repr(str(old)))
    save_checkpoint(new, state)
    differs = _first_difference(state, read_checkpoint(new), "record")
    if differs:
        raise CheckpointError(f"converted {str(new)!r} differs from {str(old)!r} at {differs}")
    return new


def _first_difference(a, b, where: str) -> str:
    """Where ``b`` (plain data) is not ``a`` bit for bit ("" if nowhere)."""
    if isinstance(a, np.ndarray):
        a = torch.from_numpy(a)
    if isinstance(a, torch.Tensor):
        same = isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape
        return "" if same and torch.equal(a, b) else where
    if isinstance(a, dict):
        if not isinstance(b, dict) or list(a) != list(b):
            return where
        return next((d for k in a if (d := _first_difference(a[k], b[k], f"{where}.{k}"))), "")
    if isinstance(a, (list, tuple)):
        if not isinstance(b, type(a)) or len(a) != len(b):
            return where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if differs := _first_difference(x, y, f"{where}[{i}]"):
                return differs
        return ""
    if isinstance(a, np.generic):
        a = a.item()
    return "" if a == b or (a != a and b != b) else where  # NaN equals NaN here


def _looks_like_text(path: Path) -> bool:
    with open(path, "rb") as file:
        start = file.read(512)
    try:
        start.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def first_line(error: BaseException) -> str:
    """The first sentence of an error's message (torch's run to a paragraph)."""
    text = str(error).strip().splitlines()
    first = text[0].split(". ")[0].rstrip(".") if text else ""
    return first or type(error).__name__


def find_checkpoint(path: str | os.PathLike) -> Path | None:
    """The file a config or a flag names as a checkpoint (a backbone), found by the one rule.

    The path as given (absolute, or relative to the working folder), else relative to the
    repository root (the form of the shipped ones, ``learning/checkpoints/cgdf_small.pt``);
    None where neither is a file.
    """
    for candidate in (Path(path), REPOSITORY / path):
        if candidate.is_file():
            return candidate
    return None
