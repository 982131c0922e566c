"""A batched primal certificate of the object's tilt: pairs stable only with the pads' moments.

A pair that the point contacts leave unstable may still be stable with the object's tilt on the
pads (:mod:`drake_grasp.stability.object_tilt`): forces f in the contacts' admissible sets and a
rotation theta admissible at those forces (in its ball, every pressure centre on its patch) with

    ||G f + w + [0; M theta]|| <= threshold.

Any such (f, theta) proves it, whatever found them. The MathematicalProgram reference finds them
one pair at a time (about 0.4-0.9 ms a pair); here they are looked for in batches instead:

1. The point contacts' residual direction y = (G f_p + w) / ||G f_p + w|| at forces f_p near
   their optimum says which torque helps most: the rotation theta = -s M y_tau / ||M y_tau||
   lowers y . wrench by s ||M y_tau||, and s_min = ||G f_p + w|| / ||M y_tau|| is the least
   rotation that can close the point residual along y.
2. For a few rotations s = min(rotation, c s_min), c in ROTATION_FACTORS, the point contacts
   are solved again by the batched solver with the external wrench w + [0; M theta] of each pair;
   a pair it certifies stable has forces f with ||G f + w + [0; M theta]|| <= threshold / 2.
3. theta is scaled into its limits at those forces (``ObjectTilt.admissible_scale``) and the
   residual of (f, scaled theta) recomputed: where it is still within threshold / 2, the pair
   is certified stable (the same margin as the batched solver's, so that the reference, which
   reports its optimum to well within it, says "stable" too).

A pair the certificate cannot find (f, theta) for is not proven unstable; it goes on to the
reference. Of the pairs the batched pass leaves it certifies 84-90 % (tray, bucket, crate;
benchmarks/RESULTS.md, 2026-12-25); on the bucket 6,284 of the 6,769 of them that are stable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_grasp.stability.batched_solver import solve_force_closure_batched
from drake_grasp.stability.object_tilt import ObjectTilt

__all__ = ["ROTATION_FACTORS", "TiltCertificate", "certify_stable_with_tilt"]

ROTATION_FACTORS = (4.0, 1.3, 1.05)
"""Multiples of the least rotation that can close the point residual, tried in turn (each later
one only on the pairs the earlier ones left), capped at the largest rotation. Speed only (a pair
not certified goes to the reference): on the bucket's labelling (85,691 pairs) these certify
6,284 of the pairs that are stable only with the tilt and leave 772 to the reference, in 1.38 s
for the whole labelling against 1.60 s for (1.05, 1.3, 2, 4, inf) (6,299 and 757) and 1.28 s
for (2,) alone (6,052 and 1,004)."""


@dataclass(frozen=True)
class TiltCertificate:
    """Stable-with-the-tilt certificates of N pairs.

    Attributes:
        certified: (N,) whether admissible forces and rotation were found within
            threshold / 2.
        residual: (N,) ||G f + w + [0; M theta]|| at them (N); inf where not certified.
        f_C: (N, 4, 3) the contact-frame forces (N), exactly admissible; NaN where not certified.
        theta: (N, 3) the rotation of the object on the pads in W (rad), admissible at f_C.
    """

    certified: np.ndarray
    residual: np.ndarray
    f_C: np.ndarray
    theta: np.ndarray


def certify_stable_with_tilt(
    G: np.ndarray,
    f_point: np.ndarray,
    w_ext: np.ndarray,
    tilt: ObjectTilt,
    *,
    mu: float,
    f_max: np.ndarray,
    threshold: float,
    force_bound: str = "normal",
    stable_margin: float = 0.5,
) -> TiltCertificate:
    """Looks for admissible forces and rotations that hold N pairs (see the module docstring).

    Args:
        G: (N, 6, 12) grasp matrices of full row rank.
        f_point: (N, 4, 3) contact-frame forces of the point contacts (N), near their optimum
            (they set each pair's trial rotations; NaN rows are not tried).
        w_ext: (6,) external wrench about Cm in W ([N; N*m]).
        tilt: The N pairs' ObjectTilt.
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        threshold: Stability threshold on the residual norm (N).
        force_bound: What f_max bounds ("normal" under the `physical` preset).
        stable_margin: Certified only within (1 - stable_margin) * threshold.

    Returns:
        The TiltCertificate of the N pairs.
    """
    n = len(G)
    w_ext = np.asarray(w_ext, dtype=float)
    certified = np.zeros(n, dtype=bool)
    residual = np.full(n, np.inf)
    f_C = np.full((n, 4, 3), np.nan)
    theta = np.zeros((n, 3))
    e = np.einsum("nab,nb->na", G, np.asarray(f_point, float).reshape(n, 12)) + w_ext
    r = np.linalg.norm(e, axis=1)
    M = tilt.torque_map()
    pull = np.einsum("nab,nb->na", M, e[:, 3:] / np.where(r > 0, r, np.inf)[:, None])
    reach = np.linalg.norm(pull, axis=1)
    tried = np.isfinite(r) & (reach > 0)
    direction = -pull / np.where(tried, reach, 1.0)[:, None]
    least = r / np.where(tried, reach, np.inf)
    stable_below = (1.0 - stable_margin) * threshold
    for factor in ROTATION_FACTORS:
        rows = np.flatnonzero(tried & ~certified)
        if not rows.size:
            break
        angle = np.minimum(tilt.rotation[rows], factor * least[rows])
        trial = direction[rows] * angle[:, None]
        torque = np.einsum("nab,nb->na", M[rows], trial)
        w_trial = np.concatenate(
            [np.broadcast_to(w_ext[:3], (rows.size, 3)), w_ext[3:] + torque], 1
        )
        solution = solve_force_closure_batched(
            G[rows],
            w_trial,
            mu=mu,
            f_max=f_max,
            threshold=threshold,
            force_bound=force_bound,
            stable_margin=stable_margin,
            gap_atol=np.inf,
        )
        found = solution.certified & solution.stable
        rows, f_found, trial = rows[found], solution.f_C[found], trial[found]
        if not rows.size:
            continue
        trial = trial * tilt.take(rows).admissible_scale(trial, f_found[:, :, 2])[:, None]
        wrench = np.einsum("nab,nb->na", G[rows], f_found.reshape(-1, 12)) + w_ext
        wrench[:, 3:] += np.einsum("nab,nb->na", M[rows], trial)
        held = np.linalg.norm(wrench, axis=1)
        good = held <= stable_below
        rows = rows[good]
        certified[rows] = True
        residual[rows] = held[good]
        f_C[rows] = f_found[good]
        theta[rows] = trial[good]
    return TiltCertificate(certified=certified, residual=residual, f_C=f_C, theta=theta)
