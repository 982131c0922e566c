"""Physics presets for the force-closure test, and their resolution against an object.

A preset is configuration as data: the friction coefficient, the per-contact force bound and
what it bounds, the object's mass, gravity, the residual threshold and the contact convention.
Three presets ship with the package (docs/design.md, "Physics presets"); all three use the friction
cone ||f_t|| <= mu f_n and call a pair stable at a residual of at most 1e-5 N:

================ ================ ============================== ============ ===== =========== ====
preset           mu               force bound per contact        mass         g     contacts    tilt
================ ================ ============================== ============ ===== =========== ====
`physical`       ``obj.friction`` f_n <= F, the arm's grip force ``obj.mass`` 9.81  inward, com yes
`dg16m`          0.4              ||f|| <= 60 N                  6 kg         10    inward, com no
`dg16m_released` 0.4              ||f|| <= 60 N                  6 kg         10    released    no
================ ================ ============================== ============ ===== =========== ====

* `physical` (the default) is the gripper it names: a parallel jaw squeezes with its grip force
  F along the normal and friction adds up to mu F, so the normal component is bounded
  (``force_bound="normal"``). Bounding the whole force instead would leave only
  F mu / sqrt(1 + mu^2) of friction, 7 % less at mu 0.4. The bound is per finger: the lift
  simulation's mimic-coupled fingers push with 2F in total, F each unless a load shifts
  squeeze from one finger to the other; the sum bound f_n1 + f_n2 <= 2F was measured against
  the lift and not taken (docs/design.md, "Physics presets"). Where the caller gives the
  pressed patches (the build and ``evaluate`` always do), each pair's contacts also carry the
  moments of the object's small rotation on the compliant pads
  (:mod:`drake_grasp.stability.object_tilt`), which is what holds most vertical pinches.
* `dg16m` is the released DG16M optimiser's physics (mu 0.4, 60 N on the norm of each contact
  force, ``force_bound="norm"``, 6 kg, g = 10) with physical contacts: inward normals, moments
  about the centre of mass. Its 60 N are never replaced by the grippers' force.
* `dg16m_released` reproduces the labels of the published DG16M data set: the released pipeline
  passes outward face normals to an optimiser that expects inward ones, and takes moments about
  trimesh's ``mesh.centroid`` (the area-weighted surface centroid, not the centre of mass). The
  inward normals given to the test are negated before the solve (``normals="outward"``) and
  moments are taken about ``obj.mesh.centroid`` (``moment_point="mesh_centroid"``). Its labels
  accept pulling (contacts on a top face "hold" the object): use it only to compare with the
  published data.

Precedence of the force bound: an explicit ``f_max=`` argument, then a preset that fixes
``f_max``, then the grippers' ``grip_force``; a preset that fixes a constant is never overridden
by the grippers. A field left as ``None`` is taken from the object or the grippers when the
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

from drake_grasp.protocols import PhysicalObject

__all__ = [
    "DG16M",
    "DG16M_RELEASED",
    "FORCE_BOUNDS",
    "MOMENT_POINTS",
    "NORMALS",
    "PHYSICAL",
    "PRESETS",
    "ContactPhysics",
    "StabilityPreset",
    "get_preset",
    "gravity_wrench",
    "replace_preset",
    "resolve_physics",
]

FORCE_BOUNDS = ("normal", "norm")
"""What f_max bounds at each contact: the normal component f_n, or the norm ||f||."""
NORMALS = ("inward", "outward")
"""How the solve reads the given inward normals: as they are, or negated (released DG16M)."""
MOMENT_POINTS = ("com", "mesh_centroid")
"""About which point moments are taken: ``obj.com``, or ``obj.mesh.centroid`` (released)."""


@dataclass
class StabilityPreset:
    """Physical parameters of the force-closure test (the defaults are the `physical` preset).

    Attributes:
        name: Preset name, recorded in data set metadata.
        mu: Coulomb friction coefficient (-), or None to use ``obj.friction``.
        f_max: Bound on each contact force (N), on the quantity `force_bound` names:
            [both arms] or [left, right] (a number is accepted and stored as [number]); None to
            use the grippers' ``grip_force``.
        mass: Object mass (kg), or None to use ``obj.mass``.
        gravity: Magnitude of gravitational acceleration (m/s^2), acting along -z of W.
        threshold: A pair is stable when the optimal residual wrench norm is at most this (N,
            with torque rows in N*m; DG16M's delta, thesis eq. 4.8).
        force_bound: "normal": f_n <= f_max (a jaw squeezing with its grip force; friction
            adds up to mu f_max); "norm": ||f|| <= f_max (the released DG16M bound).
        normals: "inward": the normals given to the test are used as they are (they point into
            the object); "outward": they are negated before the solve, reproducing the released
            DG16M pipeline, which passes outward face normals to its optimiser.
        moment_point: "com": moments about ``obj.com``; "mesh_centroid": about
            ``obj.mesh.centroid`` (trimesh's area-weighted surface centroid, as released).
        object_tilt: the contacts also carry the moments of the object's tilt on the pressed
            pads (:mod:`drake_grasp.stability.object_tilt`), where the caller gives the patches
            (``force_closure(..., tilt=)``; the build and ``evaluate`` always do). Resolved to False
            unless ``force_bound="normal"`` (the jaw whose pads press with the grip force).
    """

    name: str = "physical"
    mu: float | None = None
    f_max: list[float] | None = None
    mass: float | None = None
    gravity: float = 9.81
    threshold: float = 1e-5
    force_bound: str = "normal"
    normals: str = "inward"
    moment_point: str = "com"
    object_tilt: bool = True

    def __post_init__(self) -> None:
        if self.f_max is not None:
            self.f_max = [float(v) for v in np.atleast_1d(np.asarray(self.f_max, dtype=float))]


DG16M = StabilityPreset(
    name="dg16m",
    mu=0.4,
    f_max=[60.0],
    mass=6.0,
    gravity=10.0,
    force_bound="norm",
    object_tilt=False,
)
DG16M_RELEASED = dataclasses.replace(
    DG16M, name="dg16m_released", normals="outward", moment_point="mesh_centroid"
)
PHYSICAL = StabilityPreset(name="physical")
PRESETS: dict[str, StabilityPreset] = {p.name: p for p in (DG16M, DG16M_RELEASED, PHYSICAL)}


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

    Resolve once per object (:func:`resolve_physics`) and pass it to
    ``force_closure(..., physics=)`` and ``robust_margin(..., physics=)``.

    Attributes:
        preset: Name of the preset it came from.
        mu: Friction coefficient (-), the same at the four contacts.
        f_max: (4,) bound on each contact force (N) on the quantity `force_bound` names,
            ordered [left finger 1, left finger 2, right finger 1, right finger 2].
        mass: Object mass (kg).
        gravity: Gravitational acceleration (m/s^2) along -z of W.
        threshold: Residual threshold (N).
        p_WCm: (3,) the point in W (m) moments are taken about: the object's centre of mass,
            or its mesh centroid under ``moment_point="mesh_centroid"``.
        force_bound: "normal" (f_n <= f_max) or "norm" (||f|| <= f_max).
        normals: "inward" (normals used as given) or "outward" (negated before the solve).
        moment_point: "com" or "mesh_centroid": what p_WCm is.
        object_tilt: whether the label adds the object's tilt on the pads where the patches
            are given (:mod:`drake_grasp.stability.object_tilt`).
    """

    preset: str
    mu: float
    f_max: np.ndarray
    mass: float
    gravity: float
    threshold: float
    p_WCm: np.ndarray
    force_bound: str = "normal"
    normals: str = "inward"
    moment_point: str = "com"
    object_tilt: bool = False

    @property
    def w_ext(self) -> np.ndarray:
        """(6,) the gravity wrench on the object about p_WCm, [force (N); moment (N*m)] in W.

        Under ``moment_point="mesh_centroid"`` this is the released DG16M wrench, pure force
        about the mesh centroid, which is not the weight's moment about that point."""
        return gravity_wrench(self.mass, self.gravity)

    def solver_normals(self, n_WC: np.ndarray) -> np.ndarray:
        """Returns the normals the solve uses for inward normals n_WC: n_WC, or -n_WC under
        ``normals="outward"`` (the released DG16M convention)."""
        n_WC = np.asarray(n_WC, dtype=float)
        return -n_WC if self.normals == "outward" else n_WC

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable record of every number and choice (for data set metadata)."""
        return {
            "preset": self.preset,
            "mu": self.mu,
            "f_max": [float(v) for v in self.f_max],
            "force_bound": self.force_bound,
            "mass": self.mass,
            "gravity": self.gravity,
            "threshold": self.threshold,
            "normals": self.normals,
            "moment_point": self.moment_point,
            "object_tilt": self.object_tilt,
            "p_WCm": [float(v) for v in self.p_WCm],
        }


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


def _point(value: Any, what: str) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (3,) array in m, got {value!r}") from None
    if p.shape != (3,):
        raise ValueError(f"{what} must have shape (3,), got {np.shape(value)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} must be finite, got {p}")
    return p


def _moment_point(obj: Any, preset: StabilityPreset) -> np.ndarray:
    if preset.moment_point == "com":
        return _point(_object_attribute(obj, "com"), "obj.com")
    mesh = getattr(obj, "mesh", None)
    if mesh is None or not hasattr(mesh, "centroid"):
        raise ValueError(
            f"preset {preset.name!r} takes moments about obj.mesh.centroid, but the object "
            f"({type(obj).__name__}) has no trimesh .mesh; pass a GraspObject or use "
            "preset='dg16m'"
        )
    return _point(mesh.centroid, "obj.mesh.centroid")


def _choice(value: str, choices: tuple[str, ...], what: str) -> str:
    if value not in choices:
        raise ValueError(f"preset {what}={value!r} is not known; choose one of {choices}")
    return value


def _per_arm(values: Any, what: str, fix: str) -> np.ndarray:
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if values.shape not in ((1,), (2,)):
        raise ValueError(f"{what} must be a float or a (left, right) pair in N, got {values}")
    values = np.broadcast_to(values, (2,)).copy()
    for v in values:
        _positive_finite(v, what, fix)
    return values


def _resolve_f_max(
    preset: StabilityPreset, grippers: Sequence[Any] | None, f_max: Any
) -> np.ndarray:
    """Returns the (2,) per-arm force bound in N from, in order, f_max=, the preset, grippers=.

    A preset that fixes f_max (dg16m's 60 N) is never overridden by the grippers (docs/design.md,
    "Physics presets"); only an explicit f_max= is.
    """
    if f_max is not None:
        return _per_arm(f_max, "f_max", "pass the per-contact force bound in N")
    if preset.f_max is not None:
        return _per_arm(preset.f_max, f"preset {preset.name!r} f_max", "fix the preset")
    if grippers is None:
        raise ValueError(
            f"preset {preset.name!r} takes the force bound from the grippers: pass "
            "grippers=(left, right) with a .grip_force, or f_max= in N"
        )
    if len(grippers) != 2:
        raise ValueError(f"grippers must be a (left, right) pair, got {len(grippers)} grippers")
    forces = []
    for side, gripper in zip(("left", "right"), grippers, strict=True):
        if not hasattr(gripper, "grip_force"):
            raise ValueError(
                f"grippers[{side!r}] has no .grip_force (N); pass a gripper from "
                "load_gripper or f_max="
            )
        forces.append(_positive_finite(gripper.grip_force, f"{side} gripper's grip_force", "in N"))
    return np.array(forces)


def resolve_physics(
    obj: PhysicalObject,
    preset: str | StabilityPreset = "physical",
    *,
    grippers: Sequence[Any] | None = None,
    f_max: float | Sequence[float] | None = None,
) -> ContactPhysics:
    """Resolves a preset against an object and grippers, validating every number it takes.

    Args:
        obj: The object, duck-typed: ``.com`` (3,) m in W (or ``.mesh.centroid`` for
            `dg16m_released`); ``.mass`` (kg) and ``.friction`` (-) only when the preset leaves
            them to the object.
        preset: A preset name ("physical", "dg16m", "dg16m_released") or a StabilityPreset.
        grippers: Optional (left, right) grippers with a ``.grip_force`` (N), used only when
            the preset leaves f_max to the grippers (`physical`).
        f_max: Optional per-contact force bound (N), a float or a (left, right) pair; overrides
            both the preset and the grippers (what it bounds stays the preset's force_bound).

    Returns:
        The ContactPhysics for this object.

    Raises:
        ValueError: Naming the argument or attribute that is missing, non-finite or
            non-positive.
    """
    preset = get_preset(preset)
    force_bound = _choice(preset.force_bound, FORCE_BOUNDS, "force_bound")
    normals = _choice(preset.normals, NORMALS, "normals")
    moment_point = _choice(preset.moment_point, MOMENT_POINTS, "moment_point")
    p_WCm = _moment_point(obj, preset)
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
        force_bound=force_bound,
        normals=normals,
        moment_point=moment_point,
        # The tilt is that of pads pressing with the grip force.
        object_tilt=bool(preset.object_tilt) and force_bound == "normal",
    )


def replace_preset(preset: str | StabilityPreset, **changes: Any) -> StabilityPreset:
    """Returns a copy of a preset with some fields changed, e.g. ``threshold=1e-4``."""
    return dataclasses.replace(get_preset(preset), **changes)
