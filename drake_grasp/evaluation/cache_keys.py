"""Cache keys made of what a cached result depends on, and the one keyed JSON cache.

A cached measurement is valid as long as what it read is unchanged. Keying it by the sha256 of
the whole input file is too strict: a data set file also records things about itself (the
build's config fields, package versions, dates) that no measurement reads, so a rebuild with
the same poses, contacts and labels would miss. A key here is instead a flat dict of named
parts, each the digest (sha256, hex) of exactly one thing the result reads, e.g.::

    {"version": 3, "poses": "9f...", "labels": "1c...", "mesh": "77...", "lift": "a0...", ...}

so that on a miss ``changed_parts`` can say which of them changed ("labels, lift"), one line
per record, instead of a bare "different file".

A grasp file that is scored whole (a generated file: a learner's samples, or a held-out
baseline's pairs) is keyed by what the evaluator reads of it (``source_digests``: its poses, the
object, the grippers, the preset), not by its bytes, which also record where its checkpoint or
data set file lay.

Integer, boolean and string arrays are digested exactly, with their dtype and shape
(``array_digest``). Computed floats are digested on a grid (``grid_digest``: a fixed step, for
poses and points in m; ``significant_digest``: a number of significant bits, for quantities of
any size): two builds of one file at one commit agree in every label but not in every last bit
of their floats (how many processes and threads a build used changes the order of sums), and
such noise must not make a cache miss. The grids are far coarser than that noise, times the
number of values rounded, and far finer than any change that could alter a measurement
(``POSE_STEP``, ``CONTACT_STEP``, ``QUALITY_BITS``; the measured noise is in
benchmarks/RESULTS.md, "Cache keys"). Mappings are digested in sorted key order;
other values through canonical JSON (``value_digest``).

The cache itself (``read_cached``, ``write_cached``, ``cached_record``) stores one JSON record
per file with its key under ``"key"``; an unreadable record, or one its reader (``parse``)
cannot read, is a miss (measured again, never trusted), and a record is written atomically, so
a crash never leaves half a record. It is the one cache of the package's three keyed caches:
data set files' measurements (``evaluation.measurements``), generated files' scores
(``reporting.generated_files``) and the held-out evaluations (``evaluation.held_out``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_grasp.evaluation.report import json_text
from drake_grasp.files import write_text_atomic

__all__ = [
    "CONTACT_STEP",
    "IGNORED_PLANT_FIELDS",
    "INERTIA_STEP",
    "MASS_BITS",
    "POSE_STEP",
    "QUALITY_BITS",
    "CacheLookup",
    "array_digest",
    "grid_digest",
    "preset_key",
    "significant_digest",
    "source_digests",
    "cached_record",
    "changed_parts",
    "file_digest",
    "gripper_digest",
    "lift_physics_key",
    "mapping_digest",
    "miss_reason",
    "object_digests",
    "read_cached",
    "value_digest",
    "write_cached",
]

# Lift settings left out of a lift's key because they change how fast an episode runs, never its
# outcome. Each entry needs a measurement behind it:
# - use_sampled_output_ports: whether the plant's output ports hold every step's sample. The
#   episode reads them at a few checks only; 352 pairs lifted with it on and off gave
#   bit-identical displacements and the same reasons (commit 69c90cf, benchmarks/RESULTS.md,
#   "Cold lift calls"). Records made with it on are valid with it off.
IGNORED_PLANT_FIELDS = ("use_sampled_output_ports",)

# Grid of poses, points (m) and rotation entries (-) in a key: 1 nm. Rebuilt files differ from
# each other by at most a few 1e-17 in these; a grasp pose is sampled on a mm scale.
POSE_STEP = 1.0e-9
# Grid of stored contact points (m) and normals (-) in a key: 10 um. Contacts come from Drake's
# geometry queries, whose round-off differs between machines: the 20-object data set rebuilt on
# 2026-12-25 gave the lifted pairs' grasp-matrix qualities (functions of the contacts alone) of
# the 2026-12-24 files to 1e-13 relative, yet the contacts on POSE_STEP missed in all 22 files: a
# key rounds about 1e5 contact values a file, and one crosses a grid line with a chance of about
# their number times the noise over the step. At 10 um that is about 1e-3 a file, while any
# change of the contact model moves contacts by far more (the pressed patch moved them by a
# median 7 mm).
CONTACT_STEP = 1.0e-5
# Significant bits of a stored quality metric in a key: 10 (a relative step of 1e-3 to 2e-3).
# Between the 20-object data set's files and their rebuild at a later commit, the lifted pairs'
# robust margins (a conic solve's result) moved by up to 4e-8 relative, one Ferrari-Canny value
# of 660 (a qhull hull of nearly coplanar wrenches) by 5e-5, the rest by under 1e-12. A change
# of definition (another length scale, another force bound) moves them by far more than 1e-3.
QUALITY_BITS = 10
# Significant bits of a mass and a friction coefficient in a key: 30 (1e-9 relative).
MASS_BITS = 30
# Grid of inertia entries, kg m^2: products of inertia of a symmetric object are round-off
# around zero, so a relative grid would see their noise; library objects' moments are 1e-4 to
# 10 kg m^2, 1e8 to 1e13 steps.
INERTIA_STEP = 1.0e-12


def _update_array(digest, array) -> None:
    if array is None:
        digest.update(b"none;")
        return
    a = np.ascontiguousarray(np.asarray(array))
    if a.dtype.kind in "OUS":  # strings: their text, not the object pointers
        a = np.ascontiguousarray(a.astype(str))
    digest.update(f"{a.dtype.str}{a.shape};".encode())
    digest.update(a.tobytes())


def array_digest(*arrays: Any) -> str:
    """sha256 (hex) of arrays' dtypes, shapes and bytes, in order; None counts as a value."""
    digest = hashlib.sha256()
    for array in arrays:
        _update_array(digest, array)
    return digest.hexdigest()


def _finite_flags(a: np.ndarray) -> np.ndarray:
    """0 finite, 1 NaN, 2 +inf, 3 -inf: non-finite values are digested by kind."""
    flags = np.zeros(a.shape, np.int8)
    flags[np.isnan(a)] = 1
    flags[np.isposinf(a)] = 2
    flags[np.isneginf(a)] = 3
    return flags


def _quantised_digest(arrays, quantise) -> str:
    """sha256 (hex) of float arrays, each digested as ``quantise(finite values, NaN/inf set to
    0)`` and its kind flags (``_finite_flags``); None counts as a value."""
    digest = hashlib.sha256()
    for array in arrays:
        if array is None:
            _update_array(digest, None)
            continue
        a = np.asarray(array, float)
        finite = np.isfinite(a)
        _update_array(digest, quantise(np.where(finite, a, 0.0)))
        _update_array(digest, _finite_flags(a))
    return digest.hexdigest()


def grid_digest(*arrays: Any, step: float) -> str:
    """sha256 (hex) of float arrays rounded to multiples of ``step`` (their shapes included;
    None counts as a value): equal for arrays that differ by noise far below ``step``."""
    if not step > 0:
        raise ValueError(f"step must be positive, got {step}")
    # Non-finite entries are 0 here (and told apart by their flags).
    return _quantised_digest(arrays, lambda a: np.round(a / step))


def significant_digest(*arrays: Any, bits: int) -> str:
    """sha256 (hex) of float arrays rounded to ``bits`` significant bits (a relative step of
    2^-bits to 2^(1-bits)); zero, NaN and infinities kept apart."""

    def rounded(a: np.ndarray) -> np.ndarray:
        mantissa, exponent = np.frexp(a)
        q = np.round(mantissa * 2.0**bits).astype(np.int64)
        carry = np.abs(q) == 2**bits  # rounded up to the next power of two: one spelling
        q = np.where(carry, q // 2, q)
        exponent = np.where(carry, exponent + 1, exponent)
        return np.stack([q, exponent.astype(np.int64)])

    return _quantised_digest(arrays, rounded)


def mapping_digest(arrays: Mapping[str, Any]) -> str:
    """sha256 (hex) of name -> array, in sorted name order (names are part of it)."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        digest.update(f"{name}=".encode())
        _update_array(digest, arrays[name])
    return digest.hexdigest()


def _canonical(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return _canonical(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # NaN and inf have no JSON spelling
    return value


def value_digest(value: Any) -> str:
    """sha256 (hex) of a JSON-like value (dicts in sorted key order; dataclasses as dicts)."""
    text = json.dumps(_canonical(value), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex): for inputs read whole (a checkpoint, a model file)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def object_digests(obj: Any) -> dict[str, str]:
    """The parts of an object a lift reads: "mesh" (vertices m in W, on ``POSE_STEP``; faces
    exactly) and "mass_properties" (centre of mass m on ``POSE_STEP``, inertia kg m^2 on
    ``INERTIA_STEP``, mass kg and friction to ``MASS_BITS``)."""
    return {
        "mesh": value_digest(
            [
                grid_digest(np.asarray(obj.mesh.vertices, float), step=POSE_STEP),
                array_digest(np.asarray(obj.mesh.faces, np.int64)),
            ]
        ),
        "mass_properties": value_digest(
            [
                grid_digest(np.asarray(obj.com, float), step=POSE_STEP),
                grid_digest(np.asarray(obj.inertia, float), step=INERTIA_STEP),
                significant_digest(np.float64(obj.mass), np.float64(obj.friction), bits=MASS_BITS),
            ]
        ),
    }


def source_digests(source: Any) -> dict[str, str]:
    """The parts of a grasp file that an evaluation of it reads, not the file's bytes.

    A generated file's ``meta/config`` records where its checkpoint or data set file lay and
    that file's sha256; no score reads them, and a file sampled again from a re-saved
    checkpoint, or written from a data set in another folder, must find its scores.

    Args:
        source: an ``evaluation.sources.EvaluationSource`` (``load_source``).

    Returns:
        "grasps" (pairs or single grasps and their X_WG on ``POSE_STEP``), "object" (the row's
        name), "mesh" and "mass_properties" (``object_digests`` of the object as loaded),
        "grippers" (``gripper_digest``) and "preset" (``preset_key``).
    """
    kind = "pairs" if source.data.dual_arm else "singles"
    return {
        "grasps": f"{kind}:{grid_digest(source.data.X_WG, step=POSE_STEP)}",
        "object": str(source.name),
        **object_digests(source.obj),
        "grippers": gripper_digest(source.gripper_names),
        "preset": preset_key(source.preset),
    }


def preset_key(preset: str) -> str:
    """A preset's name, with ":object_tilt" where its label adds the object's tilt on the pads
    (`physical` since issue 23: its FCE differs from the point-contact label's of the same
    name, so records measured before do not hit)."""
    from drake_grasp.stability import get_preset

    return f"{preset}:object_tilt" if get_preset(preset).object_tilt else str(preset)


def gripper_digest(names: tuple[str, str] | list[str]) -> str:
    """sha256 (hex) of the grippers' names and their SDF models' bytes (the pads' geometry,
    compliance and force limits live there)."""
    from drake_grasp.grippers import resolve_gripper_path

    return value_digest([[str(n), file_digest(resolve_gripper_path(n))] for n in names])


def lift_physics_key(lift: Any) -> str:
    """sha256 (hex) of a ``LiftConfig``'s settings that can change an outcome: every field and
    every plant field but ``IGNORED_PLANT_FIELDS``."""
    fields = {f.name: getattr(lift, f.name) for f in dataclasses.fields(lift) if f.name != "plant"}
    plant = {
        f.name: getattr(lift.plant, f.name)
        for f in lift.plant.__fields__
        if f.name not in IGNORED_PLANT_FIELDS
    }
    return value_digest({**fields, "plant": plant})


def changed_parts(stored: Mapping | None, key: Mapping) -> list[str]:
    """The names of the parts of ``key`` that ``stored`` lacks or holds with another value,
    then those only ``stored`` has, in ``key``'s order."""
    stored = stored if isinstance(stored, Mapping) else {}
    changed = [name for name in key if name not in stored or stored[name] != key[name]]
    return changed + [name for name in stored if name not in key]


def miss_reason(stored: Mapping | None, key: Mapping) -> str:
    """Why a record keyed ``stored`` is not valid for ``key``: "" when it is."""
    if stored is None:
        return "no cached record"
    if stored.get("version") != key.get("version"):
        return f"cached with key version {stored.get('version')}, now {key.get('version')}"
    changed = changed_parts(stored, key)
    return f"{', '.join(changed)} changed" if changed else ""


@dataclass(frozen=True)
class CacheLookup:
    """The result of looking a key up in a cache file.

    Attributes:
        record: the cached JSON record when its key matches; None on a miss.
        reason: "" on a hit; why it missed otherwise (``miss_reason``, or the record unreadable).
        value: on a hit, the record as ``read_cached``'s ``parse`` read it (the record itself
            without ``parse``); None on a miss.
    """

    record: dict | None
    reason: str
    value: Any = None

    @property
    def hit(self) -> bool:
        return self.record is not None


def read_cached(
    path: str | os.PathLike | None,
    key: Mapping,
    *,
    parse: Callable[[dict], Any] | None = None,
) -> CacheLookup:
    """The record at ``path`` when its ``"key"`` equals ``key``, or why not.

    ``parse`` (e.g. a dataclass's ``from_json``) reads a matching record into ``value``; a
    record it cannot read (ValueError, TypeError, KeyError) is a miss, measured again and
    never trusted.
    """
    found = _read_record(path, key)
    if not found.hit:
        return found
    if parse is None:
        return CacheLookup(found.record, "", found.record)
    try:
        return CacheLookup(found.record, "", parse(found.record))
    except (ValueError, TypeError, KeyError) as error:
        return CacheLookup(None, f"cached record unreadable ({error})")


def _read_record(path: str | os.PathLike | None, key: Mapping) -> CacheLookup:
    if path is None:
        return CacheLookup(None, "no cache")
    path = Path(path)
    if not path.is_file():
        return CacheLookup(None, "no cached record")
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        return CacheLookup(None, f"cached record unreadable ({type(error).__name__})")
    if not isinstance(record, dict):
        return CacheLookup(None, "cached record is not a JSON object")
    stored = record.get("key")
    reason = miss_reason(stored if isinstance(stored, Mapping) else None, key)
    return CacheLookup(record, "") if not reason else CacheLookup(None, reason)


def write_cached(path: str | os.PathLike, record: Mapping, *, indent: int | None = None) -> Path:
    """Writes one record (with its ``"key"``) as strict JSON, atomically."""
    if "key" not in record:
        raise ValueError(f"cache record for '{path}' has no 'key'")
    text = json_text(dict(record), indent=indent)
    return write_text_atomic(path, text if indent is None else text + "\n")


def cached_record(
    path: str | os.PathLike, key: Mapping, compute: Callable[[], dict], *, indent: int = 2
) -> dict:
    """The record at ``path`` if it was made with ``key``; else ``compute()`` (a record holding
    ``key``), written and returned."""
    found = read_cached(path, key)
    if found.hit:
        return found.record
    record = compute()
    write_cached(path, record, indent=indent)
    return record
