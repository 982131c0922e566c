"""A vectorised, certified solver for many force-closure SOCPs at once.

Every pair is the convex program of :mod:`socp_mathematicalprogram`, here in its squared form
(thesis eq. 4.4): minimise 1/2 ||G x + w||^2 over contact-frame forces x_i in K_i, the friction
cone capped by the force ball. All pairs advance together through a primal-dual interior-point
method with Nesterov-Todd scaling and Mehrotra's predictor-corrector (the algorithm of CVXOPT's
``coneqp``, L. Vandenberghe 2010), written as numpy operations over a trailing batch axis:

* x (12) in units of the largest force bound; per contact a friction cone
  s_f = (mu x_n, x_t1, x_t2) in Q^3 and a force-ball cone s_b = (f_max, x) in Q^4, kept exactly
  as s = h + E x, so the iterates are primal feasible throughout;
* the Newton system (G^T G + E^T W^-2 E) dx = E^T t - G^T (G x + w) is 12 x 12, the sum of the
  per-pair G^T G and one 3 x 3 block per contact, solved by a vectorised Cholesky factorisation;
* the start: each contact force halfway between a mid-range squeeze and its strongest push
  against the external wrench, and z = 0.003 e, of the order of the optimal multipliers
  (forces are in units of f_max, residual gradients a few percent of it). Both are tuned for
  speed only (labels are certified whatever the start): on the library pairs they cut the mean
  iteration count from 8.8 (x_i = f_max n_i / 2, z = e) to 6.9 (2.6 for stable pairs, 7.3 for
  unstable ones, whose residuals must be accurate).

The interior-point iterates are never trusted as such. After each iteration every pair still
running that may be certified (its iterate nearly balances the wrench, or its complementarity
says the residual may be accurate enough) is given certified bounds lb <= r* <= ub
(:mod:`certificates`): ub from the iterate made exactly admissible (and, once its residual is
small, corrected toward zero residual), lb from the dual direction y = (G f + w) / ||G f + w||.
A pair stops as soon as

* ub <= (1 - stable_margin) * threshold: certified stable, or
* lb > threshold and ub - lb <= gap_atol + gap_rtol * ub: certified unstable, residual accurate
  (with gap_atol = inf, labels only: lb > threshold suffices, 1.8 iterations per library pair
  instead of 6.9 from a larger dual start, and the residual returned is only an upper bound).

Pairs not certified within ``max_iterations`` (optimum within the margin of the threshold, or
numerically hard) are returned uncertified; :func:`force_closure` sends them to the
MathematicalProgram path. Why the margin is one-sided: the reference path reports the residual
achieved by admissible forces, which is never below r*, so lb > threshold already guarantees
that it says "unstable" too; a certified "stable" pair must leave room for the reference
solver's suboptimality, and stable_margin = 0.5 leaves 5e-6 N at the DG16M threshold, over a
thousand times the largest excess of Clarabel's residual over the certified one on stable library
pairs (3e-9 N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_grasp.stability._batched_linalg import cholesky, cholesky_solve
from drake_grasp.stability._second_order_cone import (
    NTScaling,
    jdot,
    jordan_inverse_product,
    jordan_product,
    max_step,
    nt_scaling,
)
from drake_grasp.stability.bounded_cone import bounded_cone_support_point
from drake_grasp.stability.certificates import (
    lower_bound_last,
    upper_bound_last,
)

__all__ = ["BatchedSolution", "solve_force_closure_batched"]

# The dual start z = INITIAL_DUAL * e (see the module docstring). When only labels are asked
# for (an infinite gap tolerance) a larger start, LABELS_INITIAL_DUAL, proves "unstable" sooner:
# 1.77 instead of 2.03 iterations per library pair (flat from 0.01 to 0.1), while it would cost
# exact residuals 0.3 iterations more. Speed only, as for the rest of the start.
INITIAL_DUAL = 0.003
LABELS_INITIAL_DUAL = 0.03
# The correction toward zero residual is tried once a pair's residual is below this fraction of
# the largest force bound; above it the pair is far from balanced and the correction cannot
# produce a stable certificate.
CORRECTION_BELOW = 1e-2


@dataclass
class BatchedSolution:
    """Certified answers of the batched solver.

    Attributes:
        certified: (N,) whether the pair's label is proven (see the module docstring).
        stable: (N,) the proven label (False where not certified).
        residual: (N,) ||G f_C + w|| at the returned forces (N): an upper bound on the optimal
            residual, within the gap tolerance of it for certified unstable pairs.
        lower_bound: (N,) a proven lower bound on the optimal residual (N).
        f_C: (N, 4, 3) contact-frame forces (N), each exactly admissible.
        iterations: (N,) interior-point iterations used.
    """

    certified: np.ndarray
    stable: np.ndarray
    residual: np.ndarray
    lower_bound: np.ndarray
    f_C: np.ndarray
    iterations: np.ndarray


def _select(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Returns a[..., mask] (np.compress is several times faster along the last axis)."""
    return np.compress(mask, a, axis=-1)


def _gram_inverse(G_last: np.ndarray) -> np.ndarray:
    """Returns (G G^T)^-1, (6, 6, M), for grasp matrices G (6, 12, M) (needed by few pairs, so
    computed where needed rather than kept for every pair)."""
    gram = np.einsum("aim,bim->mab", G_last, G_last)
    return np.ascontiguousarray(np.moveaxis(np.linalg.inv(gram), 0, -1))


class _Problem:
    """The per-pair data and interior-point state of the pairs still running (batch last).

    The eight cones of a pair are stacked as one (4, 8, N) array: cones 0-3 are the friction
    cones s = (mu x_n, x_t1, x_t2, 0) of the four contacts (3-dimensional, padded with a
    coordinate that stays exactly zero), cones 4-7 their force balls s = (f_max, x_t1, x_t2, x_n).
    In the conic form s = h + E x, s in cones, the dual variables z live in the same cones.
    """

    _STATE = ("G_last", "P", "x", "s", "z", "e", "ub", "lb", "f_best")

    def __init__(
        self,
        G: np.ndarray,
        w: np.ndarray,
        mu: float,
        f_max: np.ndarray,
        index: np.ndarray,
        initial_dual: float = INITIAL_DUAL,
    ) -> None:
        n = G.shape[0]
        self.scale = float(np.max(f_max))  # forces are solved in units of the largest bound
        self.mu = mu
        self.w = w / self.scale
        self.index = index
        self.iterations = np.zeros(n, dtype=np.int64)
        self.G_last = np.ascontiguousarray(np.moveaxis(G, 0, -1))  # (6, 12, N)
        self.P = np.einsum("aim,ajm->ijm", self.G_last, self.G_last)  # G^T G, (12, 12, N)
        self.h = np.zeros((4, 8, 1))
        self.h[0, 4:, 0] = np.asarray(f_max, dtype=float) / self.scale
        # Start each contact halfway between a mid-range squeeze, (0, 0, f_max_i / 2), and its
        # strongest push against the external wrench, the support point of K_i in the
        # direction -G_i^T w (a point of the boundary): strictly inside both cones.
        r = np.broadcast_to(self.h[0, 4:], (4, n))
        x_squeeze = np.zeros((4, 3, n))
        x_squeeze[:, 2] = 0.5 * r
        w_norm = np.linalg.norm(self.w)
        if w_norm > 0:
            up = -np.einsum("ajn,a->jn", self.G_last, self.w / w_norm)
            x_push = bounded_cone_support_point(up.reshape(4, 3, n), mu, r, axis=1)
            self.x = 0.5 * (x_squeeze + x_push)
        else:
            self.x = x_squeeze
        self.s = self.E(self.x) + self.h
        self.z = np.zeros((4, 8, n))
        self.z[0] = initial_dual
        self.e = self.wrench_error()
        # Certified bounds lb <= r* <= ub (N) and the admissible forces achieving ub (N).
        self.ub = np.full(n, np.inf)
        self.lb = np.full(n, -np.inf)
        self.f_best = np.zeros((4, 3, n))

    def update_bounds(
        self,
        mask: np.ndarray,
        w_ext: np.ndarray,
        f_max: np.ndarray,
        *,
        correct: bool,
        dual: bool | np.ndarray,
    ) -> None:
        """Tightens the certified bounds of the pairs in `mask` from their current iterates.

        The upper bound comes from the iterate made exactly admissible (it is strictly inside
        its cones up to rounding; the projection settles that exactly) and, with `correct`,
        also corrected toward zero residual; the lower bound, for the pairs where `dual` holds
        (a bool or a mask over the selected pairs), from the dual direction y = G f + w at the
        admissible forces.
        """
        if not mask.any():
            return
        sel = np.flatnonzero(mask)
        G = _select(self.G_last, mask)
        ub, f, e = upper_bound_last(
            G,
            w_ext,
            _select(self.x, mask) * self.scale,
            self.mu,
            f_max,
            _gram_inverse(G) if correct else None,
        )
        better = ub < self.ub[sel]
        self.ub[sel[better]] = ub[better]
        self.f_best[..., sel[better]] = f[..., better]
        dual = np.broadcast_to(dual, sel.shape)
        if dual.any():
            lb = lower_bound_last(_select(G, dual), w_ext, _select(e, dual), self.mu, f_max)
            self.lb[sel[dual]] = np.fmax(self.lb[sel[dual]], lb)  # fmax: ignore a NaN bound

    def wrench_error(self) -> np.ndarray:
        """Returns G x + w, (6, N), in units of the largest force bound."""
        n = self.x.shape[-1]
        return np.einsum("ajm,jm->am", self.G_last, self.x.reshape(12, n)) + self.w[:, None]

    def __len__(self) -> int:
        return self.index.shape[0]

    def keep(self, mask: np.ndarray) -> None:
        """Drops the pairs where `mask` is False."""
        self.index = self.index[mask]
        self.iterations = self.iterations[mask]
        for name in self._STATE:
            setattr(self, name, _select(getattr(self, name), mask))

    def extend(self, other: _Problem) -> None:
        """Appends the pairs of another problem with the same physics."""
        self.index = np.concatenate([self.index, other.index])
        self.iterations = np.concatenate([self.iterations, other.iterations])
        for name in self._STATE:
            setattr(self, name, np.concatenate([getattr(self, name), getattr(other, name)], -1))

    def E(self, x: np.ndarray) -> np.ndarray:
        """Returns E x, (4, 8, N), for contact-frame forces x (4, 3, N)."""
        out = np.zeros((4, 8) + x.shape[2:])
        out[0, :4] = self.mu * x[:, 2]
        out[1, :4] = out[1, 4:] = x[:, 0]
        out[2, :4] = out[2, 4:] = x[:, 1]
        out[3, 4:] = x[:, 2]
        return out

    def E_T(self, z: np.ndarray) -> np.ndarray:
        """Returns E^T z, (4, 3, N)."""
        return np.stack(
            [z[1, :4] + z[1, 4:], z[2, :4] + z[2, 4:], self.mu * z[0, :4] + z[3, 4:]], axis=1
        )

    def newton_blocks(self, W: NTScaling) -> np.ndarray:
        """Returns the 3 x 3 diagonal blocks of E^T W^-2 E, (4, 3, 3, N)."""
        mu = self.mu
        w = W.w
        # E_k^T W_k^-2 E_k = (2 a a^T + diag) / beta^2 with a = E_k^T J w for each cone.
        a = np.empty((3,) + w.shape[1:])
        a[0, :4], a[1, :4], a[2, :4] = -w[1, :4], -w[2, :4], mu * w[0, :4]
        a[:, 4:] = w[1:, 4:]
        inv_beta2 = 1.0 / W.beta**2
        a *= np.sqrt(2.0 * inv_beta2)
        outer = a[:, None] * a[None, :]  # (3, 3, 8, N)
        D = outer[:, :, :4] + outer[:, :, 4:]  # (3, 3, 4, N): friction + ball of each contact
        both = inv_beta2[:4] + inv_beta2[4:]
        D[0, 0] += both
        D[1, 1] += both
        D[2, 2] += inv_beta2[4:] - mu * mu * inv_beta2[:4]
        return np.moveaxis(D, 2, 0)


def _newton_step(problem, L, W, r_x, u):
    """Solves the Newton system for the scaled target ds~ + dz~ = u, keeping s = h + E x.

    In the scaled variables ds~ = W^-1 ds, dz~ = W dz, with t = W^-1 u:
    H dx = E^T t - r_x, ds~ = W^-1 E dx, dz~ = u - ds~ (and ds = E dx, dz = W^-1 dz~).

    Returns:
        (dx (4, 3, N), ds~ (4, 8, N), dz~ (4, 8, N)).
    """
    n = r_x.shape[-1]
    rhs = (problem.E_T(W.apply_inverse(u)) - r_x).reshape(12, n)
    dx = cholesky_solve(L, rhs).reshape(4, 3, n)
    ds = W.apply_inverse(problem.E(dx))
    return dx, ds, u - ds


def _step_bound(lam, lam_jdot, ds, dz) -> np.ndarray:
    """Returns the largest step keeping lambda + alpha ds~ and lambda + alpha dz~ in the cones."""
    return np.minimum(
        max_step(lam, ds, lam_jdot).min(axis=0), max_step(lam, dz, lam_jdot).min(axis=0)
    )


def _interior_point_iteration(problem: _Problem) -> np.ndarray:
    """Advances every pair by one predictor-corrector step; returns (N,) whether it could."""
    n = problem.x.shape[-1]
    W = nt_scaling(problem.s, problem.z)
    lam = W.lam
    lam_jdot = jdot(lam)
    r_x = np.einsum("ajm,am->jm", problem.G_last, problem.e).reshape(4, 3, n)
    r_x -= problem.E_T(problem.z)
    gap = np.einsum("kcn,kcn->n", lam, lam) / 8.0  # s . z / 8, the mean complementarity
    L, ok = cholesky(problem.P, problem.newton_blocks(W))
    # Predictor (affine scaling): ds~ + dz~ = -lambda.
    _, ds_a, dz_a = _newton_step(problem, L, W, r_x, -lam)
    sigma = (1.0 - np.minimum(1.0, _step_bound(lam, lam_jdot, ds_a, dz_a))) ** 3
    # Corrector: lambda o (ds~ + dz~) = -lambda o lambda - ds~_a o dz~_a + sigma * gap * e.
    r_c = jordan_product(lam, lam)
    r_c += jordan_product(ds_a, dz_a)
    r_c *= -1.0
    r_c[0] += sigma * gap
    dx, ds, dz = _newton_step(problem, L, W, r_x, jordan_inverse_product(lam, r_c))
    alpha = np.minimum(1.0, 0.99 * _step_bound(lam, lam_jdot, ds, dz))
    ok &= np.isfinite(alpha) & np.isfinite(dx).all(axis=(0, 1))
    alpha = np.where(ok, alpha, 0.0)
    problem.x += alpha * dx
    problem.s = problem.E(problem.x) + problem.h
    problem.z += alpha * W.apply_inverse(dz)
    problem.e = problem.wrench_error()
    return ok


def solve_force_closure_batched(
    G: np.ndarray,
    w_ext: np.ndarray,
    *,
    mu: float,
    f_max: np.ndarray,
    threshold: float,
    stable_margin: float = 0.5,
    gap_atol: float = 1e-7,
    gap_rtol: float = 1e-6,
    max_iterations: int = 40,
    window: int = 1024,
) -> BatchedSolution:
    """Solves and certifies the force-closure SOCP of many pairs at once.

    The pairs stream through a rolling window: ``window`` pairs iterate together, and pairs
    that finish are replaced by new ones, so every numpy operation works on arrays of about the
    same, cache-friendly size.

    Args:
        G: (N, 6, 12) grasp matrices of full row rank (run the rank filter first).
        w_ext: (6,) external wrench about Cm in W ([N; N*m]).
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        threshold: Stability threshold on the residual norm (N).
        stable_margin: A pair is certified stable when its residual is at most
            (1 - stable_margin) * threshold.
        gap_atol: Absolute accuracy (N) required of the residual of a certified unstable pair;
            np.inf certifies the label only (lb > threshold), leaving the residual an upper bound.
        gap_rtol: Relative accuracy required of the residual of a certified unstable pair.
        max_iterations: Interior-point iterations before a pair is given up as uncertified.
        window: Number of pairs iterated together (1024: the arrays of a window stay small
            enough to be reused by the allocator instead of being mapped afresh each
            iteration, 7% faster than 2048 per CPU second).

    Returns:
        The BatchedSolution; uncertified pairs carry the best bounds found.
    """
    G = np.asarray(G, dtype=float)
    n = G.shape[0]
    w_ext = np.asarray(w_ext, dtype=float)
    f_max = np.asarray(f_max, dtype=float)
    out = BatchedSolution(
        certified=np.zeros(n, dtype=bool),
        stable=np.zeros(n, dtype=bool),
        residual=np.full(n, np.inf),
        lower_bound=np.full(n, -np.inf),
        f_C=np.zeros((n, 4, 3)),
        iterations=np.zeros(n, dtype=np.int64),
    )
    stable_below = (1.0 - stable_margin) * threshold
    if n == 0:
        return out

    initial_dual = LABELS_INITIAL_DUAL if np.isinf(gap_atol) else INITIAL_DUAL

    def admit(start: int, stop: int) -> _Problem:
        return _Problem(G[start:stop], w_ext, mu, f_max, np.arange(start, stop), initial_dual)

    problem = admit(0, min(window, n))
    queued = len(problem)
    while len(problem):
        # A pair whose iteration breaks down numerically (a non-positive pivot, an iterate
        # leaving its cone by rounding) gets non-finite values: it is flagged and dropped below,
        # uncertified, so the floating-point warnings are expected and silenced.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ok = _interior_point_iteration(problem)
        problem.iterations += 1
        scale = problem.scale
        # Bounds are computed only where they may certify this iteration: for the pairs whose
        # iterate nearly balances the wrench (the correction may prove "stable") and for those
        # whose complementarity s . z (times f_max^2, in N^2, an estimate of the squared
        # objective's suboptimality: the residual is about s . z / r from its optimum) says
        # the residual may be accurate enough to prove "unstable". The latter test is only a
        # filter (a pair it holds back is checked again after the next iteration), so it is
        # generous by a factor of 100.
        r = np.sqrt(np.einsum("an,an->n", problem.e, problem.e)) * scale
        suboptimality = np.einsum("kcn,kcn->n", problem.s, problem.z) * scale**2
        near = r <= CORRECTION_BELOW * scale
        hopeful = (r > stable_below) & (
            suboptimality <= 100.0 * (gap_atol + gap_rtol * r) * np.maximum(r, threshold)
        )
        problem.update_bounds(hopeful & ~near, w_ext, f_max, correct=False, dual=True)
        problem.update_bounds(near, w_ext, f_max, correct=True, dual=hopeful[near])
        stable = problem.ub <= stable_below
        unstable = (problem.lb > threshold) & (
            problem.ub - problem.lb <= gap_atol + gap_rtol * problem.ub
        )
        done = stable | unstable
        running = ~done & ok & (problem.iterations < max_iterations)
        if not running.all():
            # Pairs given up uncertified keep the best bound found, their iterate's included.
            problem.update_bounds(~running & ~done, w_ext, f_max, correct=False, dual=False)
            leaving = ~running
            idx = problem.index[leaving]
            out.certified[idx] = done[leaving]
            out.stable[idx] = stable[leaving]
            out.residual[idx] = problem.ub[leaving]
            out.lower_bound[idx] = problem.lb[leaving]
            out.f_C[idx] = np.moveaxis(_select(problem.f_best, leaving), -1, 0)
            out.iterations[idx] = problem.iterations[leaving]
            problem.keep(running)
        if queued < n and len(problem) < 0.75 * window:
            stop = min(n, queued + window - len(problem))
            problem.extend(admit(queued, stop))
            queued = stop
    return out
