"""Physics presets for the force-closure test, and their resolution against an object.

A preset is configuration as data: the friction coefficient, the per-contact force bound, the
object's mass, gravity and the residual threshold. Two presets ship with the package (DESIGN.md,
"Physics presets"):

========== ====================== ============================ ============ ====== =========
preset     mu                     f_max per contact            mass         g      threshold
========== ====================== ============================ ============ ====== =========
`dg16m`    0.4                    60 N (norm bound)            6 kg         10     1e-5 N
`physical` ``obj.friction``       the arm's gripper grip force ``obj.mass`` 9.81   1e-5 N
========== ====================== ============================ ============ ====== =========

`dg16m` reproduces the released DG16M labels; `physical` (the default) uses the object's and the
grippers' own numbers. A field left as ``None`` is taken from the object or the grippers when the
preset is resolved by :func:`resolve_physics`, which also validates those inputs and names the
attribute that is missing or wrong. A custom preset loads from YAML like Drake's config structs::

    from pydrake.common.yaml import yaml_load_typed
    preset = yaml_load_typed(schema=StabilityPreset, data="name: heavy\nmass: 12.0\n")
"""

# No `from __future__ import annotations` here: Drake's YAML loader reads the field types of
# StabilityPreset at run time.
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DG16M",
    "PHYSICAL",
    "PRESETS",
    "ContactPhysics",
    "StabilityPreset",
    "get_preset",
    "gravity_wrench",
    "replace_preset",
    "resolve_physics",
]


@dataclass
class StabilityPreset:
    """Physical parameters of the force-closure test (the defaults are the `physical` preset).

    Attributes:
        name: Preset name, recorded in data set metadata.
        mu: Coulomb friction coefficient (-), or None to use ``obj.friction``.
        f_max: Bound on the norm of each contact force (N): [both arms] or [left, right] (a
            number is accepted and stored as [number]); None to use the grippers'
            ``grip_force``.
        mass: Object mass (kg), or None to use ``obj.mass``.
        gravity: Magnitude of gravitational acceleration (m/s^2), acting along -z of W.
        threshold: A pair is stable when the optimal residual wrench norm is at most this (N,
            with torque rows in N*m; DG16M's delta, thesis eq. 4.8).
    """

    name: str = "physical"
    mu: float | None = None
    f_max: list[float] | None = None
    mass: float | None = None
    gravity: float = 9.81
    threshold: float = 1e-5

    def __post_init__(self) -> None:
        if self.f_max is not None:
            self.f_max = [float(v) for v in np.atleast_1d(np.asarray(self.f_max, dtype=float))]


DG16M = StabilityPreset(name="dg16m", mu=0.4, f_max=[60.0], mass=6.0, gravity=10.0)
PHYSICAL = StabilityPreset(name="physical")
PRESETS: dict[str, StabilityPreset] = {DG16M.name: DG16M, PHYSICAL.name: PHYSICAL}


def get_preset(preset: str | StabilityPreset) -> StabilityPreset:
    """Returns a copy of the preset with this name, or `preset` itself if it already is one.

    Raises:
        ValueError: If the name is not a known preset.
    """
    if isinstance(preset, StabilityPreset):
        return preset
    try:
        return dataclasses.replace(PRESETS[preset])  # a copy: the constants stay unchanged
    except (KeyError, TypeError):
        raise ValueError(
            f"preset={preset!r} is not known; choose one of {sorted(PRESETS)} or pass a "
            "StabilityPreset"
        ) from None


@dataclass(frozen=True)
class ContactPhysics:
    """A preset resolved to numbers for one object and one pair of grippers.

    Attributes:
        preset: Name of the preset it came from.
        mu: Friction coefficient (-), the same at the four contacts.
        f_max: (4,) bound on the norm of each contact force (N), ordered [left finger 1,
            left finger 2, right finger 1, right finger 2].
        mass: Object mass (kg).
        gravity: Gravitational acceleration (m/s^2) along -z of W.
        threshold: Residual threshold (N).
        p_WCm: (3,) the object's centre of mass in W (m); moments are taken about it.
    """

    preset: str
    mu: float
    f_max: np.ndarray
    mass: float
    gravity: float
    threshold: float
    p_WCm: np.ndarray

    @property
    def w_ext(self) -> np.ndarray:
        """(6,) the gravity wrench on the object about Cm, [force (N); moment (N*m)] in W."""
        return gravity_wrench(self.mass, self.gravity)


def gravity_wrench(mass: float, gravity: float) -> np.ndarray:
    """Returns the gravity wrench about the centre of mass, expressed in W.

    Args:
        mass: Object mass (kg).
        gravity: Magnitude of gravitational acceleration (m/s^2); gravity acts along -z of W.

    Returns:
        (6,) [0, 0, -mass * gravity, 0, 0, 0]: force in N, zero moment about Cm.
    """
    return np.array([0.0, 0.0, -mass * gravity, 0.0, 0.0, 0.0])


def _positive_finite(value: Any, what: str, fix: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a positive number, got {value!r}; {fix}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"{what} must be positive and finite, got {x}; {fix}")
    return x


def _object_attribute(obj: Any, name: str) -> Any:
    if obj is None or not hasattr(obj, name):
        raise ValueError(
            f"obj.{name} is missing: the force-closure test needs an object with .com (3,) m "
            f"in W, .mass kg and .friction (got {type(obj).__name__})"
        )
    return getattr(obj, name)


def _object_com(obj: Any) -> np.ndarray:
    com = _object_attribute(obj, "com")
    try:
        p_WCm = np.asarray(com, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"obj.com must be a (3,) array in m, got {com!r}") from None
    if p_WCm.shape != (3,):
        raise ValueError(f"obj.com must have shape (3,), got {np.shape(com)}")
    if not np.all(np.isfinite(p_WCm)):
        raise ValueError(f"obj.com must be finite, got {p_WCm}")
    return p_WCm


def _resolve_f_max(
    preset: StabilityPreset, grippers: Sequence[Any] | None, f_max: Any
) -> np.ndarray:
    """Returns the (2,) per-arm force bound in N from, in order, f_max=, grippers=, the preset."""
    if f_max is not None:
        values = np.atleast_1d(np.asarray(f_max, dtype=float))
        if values.shape not in ((1,), (2,)):
            raise ValueError(
                f"f_max must be a float or a (left, right) pair in N, got shape {values.shape}"
            )
        per_arm = np.broadcast_to(values, (2,)).copy()
        for v in per_arm:
            _positive_finite(v, "f_max", "pass the per-contact force bound in N")
        return per_arm
    if grippers is not None:
        if len(grippers) != 2:
            raise ValueError(f"grippers must be a (left, right) pair, got {len(grippers)} grippers")
        forces = []
        for side, gripper in zip(("left", "right"), grippers, strict=True):
            if not hasattr(gripper, "grip_force"):
                raise ValueError(
                    f"grippers[{side!r}] has no .grip_force (N); pass a gripper from "
                    "load_gripper or f_max="
                )
            forces.append(
                _positive_finite(gripper.grip_force, f"{side} gripper's grip_force", "in N")
            )
        return np.array(forces)
    if preset.f_max is None:
        raise ValueError(
            f"preset {preset.name!r} takes the force bound from the grippers: pass "
            "grippers=(left, right) with a .grip_force, or f_max= in N"
        )
    values = np.atleast_1d(np.asarray(preset.f_max, dtype=float))
    if values.shape not in ((1,), (2,)):
        raise ValueError(
            f"preset {preset.name!r} f_max must hold one value or (left, right), got {values}"
        )
    values = np.broadcast_to(values, (2,)).copy()
    for v in values:
        _positive_finite(v, f"preset {preset.name!r} f_max", "fix the preset")
    return values


def resolve_physics(
    obj: Any,
    preset: str | StabilityPreset = "physical",
    *,
    grippers: Sequence[Any] | None = None,
    f_max: float | Sequence[float] | None = None,
) -> ContactPhysics:
    """Resolves a preset against an object and grippers, validating every number it takes.

    Args:
        obj: The object, duck-typed: ``.com`` (3,) m in W is always needed; ``.mass`` (kg) and
            ``.friction`` (-) only when the preset leaves them to the object.
        preset: A preset name ("physical", "dg16m") or a StabilityPreset.
        grippers: Optional (left, right) grippers with a ``.grip_force`` (N), used when the
            preset takes f_max from the grippers.
        f_max: Optional per-contact force bound (N), a float or a (left, right) pair; overrides
            both the preset and the grippers.

    Returns:
        The ContactPhysics for this object.

    Raises:
        ValueError: Naming the argument or attribute that is missing, non-finite or
            non-positive.
    """
    preset = get_preset(preset)
    p_WCm = _object_com(obj)
    if preset.mu is None:
        mu = float(_object_attribute(obj, "friction"))
        if not math.isfinite(mu) or mu <= 0.0:
            raise ValueError(f"obj.friction must be positive and finite, got {mu}")
    else:
        mu = _positive_finite(preset.mu, f"preset {preset.name!r} mu", "fix the preset")
    if preset.mass is None:
        mass = _object_attribute(obj, "mass")
        mass = _positive_finite(mass, "obj.mass", "set the object's mass in kg")
    else:
        mass = _positive_finite(preset.mass, f"preset {preset.name!r} mass", "fix the preset")
    gravity = _positive_finite(preset.gravity, f"preset {preset.name!r} gravity", "in m/s^2")
    threshold = _positive_finite(preset.threshold, f"preset {preset.name!r} threshold", "in N")
    per_arm = _resolve_f_max(preset, grippers, f_max)
    return ContactPhysics(
        preset=preset.name,
        mu=mu,
        f_max=np.repeat(per_arm, 2),
        mass=mass,
        gravity=gravity,
        threshold=threshold,
        p_WCm=p_WCm,
    )


def replace_preset(preset: str | StabilityPreset, **changes: Any) -> StabilityPreset:
    """Returns a copy of a preset with some fields changed, e.g. ``threshold=1e-4``."""
    return dataclasses.replace(get_preset(preset), **changes)
