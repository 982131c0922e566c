"""The admissible contact-force set of each force bound, as one set of functions.

``force_bound="norm"`` is the ball-capped friction cone of :mod:`bounded_cone` (||f|| <= f_max,
the released DG16M bound); ``force_bound="normal"`` the truncated cone of :mod:`truncated_cone`
(f_n <= f_max, a jaw squeezing with its grip force). The certificates and both solver paths pick
their geometry here, so the two bounds share every other line of code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from drake_grasp.stability.bounded_cone import (
    bounded_cone_contains,
    bounded_cone_project,
    bounded_cone_support,
    bounded_cone_support_point,
)
from drake_grasp.stability.presets import FORCE_BOUNDS
from drake_grasp.stability.truncated_cone import (
    truncated_cone_contains,
    truncated_cone_project,
    truncated_cone_support,
    truncated_cone_support_point,
)

__all__ = ["ForceSet", "force_set"]


@dataclass(frozen=True)
class ForceSet:
    """The functions of one admissible set K(mu, f_max), each ``(x, mu, f_max, *, axis)``.

    Attributes:
        force_bound: "norm" or "normal".
        support: h_K(d) = max over f in K of d . f.
        support_point: A maximiser of d . f over K.
        project: The Euclidean projection onto K.
        contains: Membership (with an optional ``slack=``).
    """

    force_bound: str
    support: Callable
    support_point: Callable
    project: Callable
    contains: Callable


_SETS = {
    "norm": ForceSet(
        "norm",
        bounded_cone_support,
        bounded_cone_support_point,
        bounded_cone_project,
        bounded_cone_contains,
    ),
    "normal": ForceSet(
        "normal",
        truncated_cone_support,
        truncated_cone_support_point,
        truncated_cone_project,
        truncated_cone_contains,
    ),
}


def force_set(force_bound: str) -> ForceSet:
    """Returns the ForceSet of "norm" (||f|| <= f_max) or "normal" (f_n <= f_max).

    Raises:
        ValueError: If `force_bound` is neither.
    """
    try:
        return _SETS[force_bound]
    except (KeyError, TypeError):
        raise ValueError(
            f"force_bound={force_bound!r} is not known; choose one of {FORCE_BOUNDS}"
        ) from None
