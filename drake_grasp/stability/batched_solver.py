"""A vectorised, certified solver for many force-closure SOCPs at once.

Every pair is the convex program of :mod:`socp_mathematicalprogram`, here in its squared form
(thesis eq. 4.4): minimise 1/2 ||G x + w||^2 over contact-frame forces x_i in K_i, the friction
cone capped by the force ball (``force_bound="norm"``) or cut by the plane x_n = f_max
(``force_bound="normal"``). All pairs advance together through a primal-dual interior-point
method with Nesterov-Todd scaling and Mehrotra's predictor-corrector (the algorithm of CVXOPT's
``coneqp``, L. Vandenberghe 2010), written as numpy operations over a trailing batch axis:

* x (12) in units of the largest force bound; per contact a friction cone
  s_f = (mu x_n, x_t1, x_t2) in Q^3 and a force-bound cone, kept exactly as s = h + E x, so the
  iterates are primal feasible throughout: the ball s_b = (f_max, x) in Q^4 for "norm", the
  linear inequality s_b = f_max - x_n >= 0 for "normal" (stored as (f_max - x_n, 0, 0, 0) in
  Q^4, whose zero coordinates stay exactly zero: on that subspace the Nesterov-Todd scaling is
  the scalar sqrt(s_b / z_b) of the nonnegative orthant);
* the Newton system (G^T G + E^T W^-2 E) dx = E^T t - G^T (G x + w) is 12 x 12, the sum of the
  per-pair G^T G and one 3 x 3 block per contact, solved by a vectorised Cholesky factorisation
  (labels only, through the Woodbury identity: four 3 x 3 factorisations and one 6 x 6, without
  G^T G; see :class:`~drake_grasp.stability._batched_linalg.GramPlusBlocks`);
* the start: each contact force between a squeeze along its normal and its strongest push
  against the external wrench, and z = 0.003 e, of the order of the optimal multipliers
  (forces are in units of f_max, residual gradients a few percent of it). Both are tuned for
  speed only (labels are certified whatever the start): on the library pairs they cut the mean
  iteration count from 8.8 (x_i = f_max n_i / 2, z = e) to 6.9 (2.6 for stable pairs, 7.3 for
  unstable ones, whose residuals must be accurate); labels only, see LABELS_START.

The interior-point iterates are never trusted as such. After each iteration every pair still
running that may be certified (its iterate nearly balances the wrench, or its complementarity
says the residual may be accurate enough) is given certified bounds lb <= r* <= ub
(:mod:`certificates`), always in float64: ub from the iterate made exactly admissible (and,
once its residual is small, corrected toward zero residual), lb from a dual direction
y / ||y||, y = G f + w at the admissible forces (labels only: at the full Newton step, which
proves "unstable" sooner). A pair stops as soon as

* ub <= (1 - stable_margin) * threshold: certified stable, or
* lb > threshold and ub - lb <= gap_atol + gap_rtol * ub: certified unstable, residual accurate
  (with gap_atol = inf, labels only: lb > threshold suffices, 1.23 iterations per library pair
  instead of 6.9, and the residual returned is only an upper bound).

Labels only, the iterations run in float32 (twice as fast in numpy) for up to
FLOAT32_ITERATIONS, which certify 98.6 % of the library pairs; the others go on in float64 from
their iterates (or afresh, where the float32 iteration broke down). The precision of the
iteration only decides how soon a pair is certified, never its label: the bounds are computed
in float64 from the float64 grasp matrices, whatever iterate they start from.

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

from drake_grasp.stability._batched_linalg import BlockCholesky, GramPlusBlocks, cholesky
from drake_grasp.stability._second_order_cone import (
    NTScaling,
    corrector_target,
    jdot,
    jordan_inverse_product,
    max_step,
    mehrotra_centring,
    nt_scaling,
)
from drake_grasp.stability.certificates import (
    lower_bound_last,
    upper_bound_last,
)
from drake_grasp.stability.force_sets import force_set

__all__ = ["BatchedSolution", "solve_force_closure_batched"]


@dataclass(frozen=True)
class _Start:
    """The interior-point start: each contact force (1 - push) * (0, 0, squeeze * f_max_i) +
    push * its strongest push against the external wrench, and z = dual * e (see the module
    docstring). Speed only: labels are certified whatever the start."""

    squeeze: float
    push: float
    dual: float


# Tuned on library pairs: with exact residuals 6.9 iterations per pair; labels only, a smaller
# dual start and a start nearer the squeeze prove "unstable" sooner: 1.23 iterations per pair
# instead of 1.31 from the exact-residual start with z = 0.001 e (flat from 0.0005 to 0.003).
EXACT_START = _Start(squeeze=0.5, push=0.5, dual=0.003)
LABELS_START = _Start(squeeze=0.7, push=0.2, dual=0.001)
# The correction toward zero residual is tried once a pair's residual is below this fraction of
# the largest force bound; above it the pair is far from balanced and the correction cannot
# produce a stable certificate.
CORRECTION_BELOW = 1e-2
# Labels only, the first pass iterates in float32 for at most this many iterations.
FLOAT32_ITERATIONS = 4
# Interior-point iterations (in float64) before a pair is given up as uncertified, by default.
MAX_ITERATIONS = 40


@dataclass
class BatchedSolution:
    """Certified answers of the batched solver.

    Attributes:
        certified: (N,) whether the pair's label is proven (see the module docstring).
        stable: (N,) the proven label (False where not certified).
        residual: (N,) ||G f_C + w|| at the returned forces (N): an upper bound on the optimal
            residual, within the gap tolerance of it for certified unstable pairs.
        lower_bound: (N,) a proven lower bound on the optimal residual (N); with
            ``torque_reach``, on the residual with the reach's torques too.
        f_C: (N, 4, 3) contact-frame forces (N), each exactly admissible.
        iterations: (N,) interior-point iterations used.
    """

    certified: np.ndarray
    stable: np.ndarray
    residual: np.ndarray
    lower_bound: np.ndarray
    f_C: np.ndarray
    iterations: np.ndarray


@dataclass
class _Handover:
    """Pairs a pass left uncertified, and their last iterates (batch last, in units of the
    largest force bound): resume says whether the iterate is usable (its iteration did not
    break down)."""

    index: np.ndarray
    resume: np.ndarray
    x: np.ndarray
    z: np.ndarray
    iterations: np.ndarray

    @staticmethod
    def concatenate(parts: list[_Handover]) -> _Handover:
        if not parts:
            no = np.zeros(0, dtype=np.int64)
            return _Handover(no, no.astype(bool), np.zeros((4, 3, 0)), np.zeros((4, 8, 0)), no)
        return _Handover(
            index=np.concatenate([p.index for p in parts]),
            resume=np.concatenate([p.resume for p in parts]),
            x=np.concatenate([p.x for p in parts], axis=-1),
            z=np.concatenate([p.z for p in parts], axis=-1),
            iterations=np.concatenate([p.iterations for p in parts]),
        )

    def take(self, mask: np.ndarray, resume: np.ndarray) -> _Handover:
        """Returns the pairs in `mask`, with `resume` (over them) replacing the flags."""
        return _Handover(
            index=self.index[mask],
            resume=resume,
            x=_select(self.x, mask),
            z=_select(self.z, mask),
            iterations=self.iterations[mask],
        )

    def slice(self, first: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns (resume, x, z) of pairs first:stop."""
        return self.resume[first:stop], self.x[..., first:stop], self.z[..., first:stop]


def _select(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Returns a[..., mask] (np.compress is several times faster along the last axis)."""
    return np.compress(mask, a, axis=-1)


def _torque_reach(reach: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(M,) the most that torques [0; R u], ||u|| <= 1, lower a bound along y: the maximum of
    -y^ . [0; R u], y^ = y / ||y||, which is ||R^T y^_tau||, for batch-last R (3, 3, M) and
    y (6, M)."""
    y = np.asarray(y, dtype=float)
    norm = np.sqrt(np.einsum("an,an->n", y, y))
    t = np.einsum("bam,bm->am", reach, y[3:])
    return np.sqrt(np.einsum("am,am->m", t, t)) / np.where(norm > 0, norm, np.inf)


def _gram_factor(G_last: np.ndarray) -> np.ndarray:
    """Returns the lower Cholesky factor of G G^T, (6, 6, M), for grasp matrices G (6, 12, M)
    (needed by few pairs, so computed where needed rather than kept for every pair)."""
    return cholesky(np.einsum("aim,bim->abm", G_last, G_last))[0]


class _Problem:
    """The per-pair data and interior-point state of the pairs still running (batch last).

    The eight cones of a pair are stacked as one (4, 8, N) array: cones 0-3 are the friction
    cones s = (mu x_n, x_t1, x_t2, 0) of the four contacts (3-dimensional, padded with a
    coordinate that stays exactly zero), cones 4-7 their force bounds: the balls
    s = (f_max, x_t1, x_t2, x_n) under ``force_bound="norm"``, the normal bounds
    s = (f_max - x_n, 0, 0, 0) (a nonnegative scalar, padded) under "normal".
    In the conic form s = h + E x, s in cones, the dual variables z live in the same cones.

    The iteration runs in `dtype` (float32 for the labels-only first pass); the grasp matrices
    the bounds are computed from, and the bounds, are always float64.
    """

    # What keep and extend carry (s = h + E x is recomputed, and e_full is set by every
    # iteration before the bounds read it).
    _STATE = ("G_last", "x", "z", "e", "ub", "lb", "f_best")

    def __init__(
        self,
        G: np.ndarray,
        w: np.ndarray,
        mu: float,
        f_max: np.ndarray,
        index: np.ndarray,
        start_point: _Start,
        *,
        woodbury: bool,
        force_bound: str = "norm",
        dtype: type = np.float64,
        start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        torque_reach: np.ndarray | None = None,
    ) -> None:
        n = G.shape[0]
        # (3, 3, N) float64: the torques R u, ||u|| <= 1, that the lower bounds also minimise over.
        self.reach = None if torque_reach is None else np.moveaxis(torque_reach, 0, -1).copy()
        self.force_bound = force_bound
        self.normal_bound = force_bound == "normal"
        K = force_set(force_bound)
        self.scale = float(np.max(f_max))  # forces are solved in units of the largest bound
        self.mu = float(mu)
        # The external wrench in N (float64, for the bounds) and in units of the largest bound
        # (the iteration's dtype): (6,) shared by every pair, or (6, N) one per pair.
        w = np.asarray(w, dtype=float)
        self.per_pair_wrench = w.ndim == 2
        self.w_last = np.ascontiguousarray(w.T) if self.per_pair_wrench else w
        self.w = (self.w_last / self.scale).astype(dtype)
        self.index = index
        self.iterations = np.zeros(n, dtype=np.int64)
        self.G_last = np.ascontiguousarray(np.moveaxis(G, 0, -1))  # (6, 12, N), float64
        self.G_ipm = self.G_last if dtype == np.float64 else self.G_last.astype(dtype)
        # G^T G (12, 12, N), kept for the Newton matrix unless it is factorised by Woodbury.
        self.P = None if woodbury else np.einsum("aim,ajm->ijm", self.G_ipm, self.G_ipm)
        self.h = np.zeros((4, 8, 1), dtype=dtype)
        self.h[0, 4:, 0] = np.asarray(f_max, dtype=float) / self.scale
        # Start each contact between a squeeze along its normal and its strongest push against
        # the external wrench, the support point of K_i in the direction -G_i^T w (a point of
        # the boundary): strictly inside both cones.
        r = np.broadcast_to(self.h[0, 4:], (4, n))
        x_squeeze = np.zeros((4, 3, n), dtype=dtype)
        x_squeeze[:, 2] = start_point.squeeze * r
        if self.per_pair_wrench:
            w_norm = np.sqrt(np.einsum("an,an->n", self.w, self.w))
            up = -np.einsum("ajn,an->jn", self.G_ipm, self.w / np.where(w_norm > 0, w_norm, 1.0))
        else:
            w_norm = np.linalg.norm(self.w)
            up = -np.einsum("ajn,a->jn", self.G_ipm, self.w / w_norm) if w_norm > 0 else None
        self.x = x_squeeze
        if np.any(w_norm > 0):
            x_push = K.support_point(up.reshape(4, 3, n), self.mu, r, axis=1)
            push = start_point.push
            pushed = ((1.0 - push) * x_squeeze + push * x_push).astype(dtype)
            self.x = np.where(w_norm > 0, pushed, x_squeeze) if self.per_pair_wrench else pushed
        self.z = np.zeros((4, 8, n), dtype=dtype)
        self.z[0] = start_point.dual
        if start is not None:
            # Resume the pairs of a previous pass where `resume` holds (iterates in units of
            # the largest force bound), the others from the start above.
            resume, x, z = start
            self.x[..., resume] = x[..., resume]
            self.z[..., resume] = z[..., resume]
        self.e = self.wrench_error()
        self.e_full = self.e  # the wrench error of the last full Newton step
        # Certified bounds lb <= r* <= ub (N) and the admissible forces achieving ub (N).
        self.ub = np.full(n, np.inf)
        self.lb = np.full(n, -np.inf)
        self.f_best = np.zeros((4, 3, n))

    def wrench_of(self, mask: np.ndarray | None) -> np.ndarray:
        """The external wrench (N, float64) of the pairs in `mask` (None: all), (6,) or (6, M)."""
        if not self.per_pair_wrench or mask is None:
            return self.w_last
        return _select(self.w_last, mask)

    def tighten_upper(
        self, mask: np.ndarray, f_max: np.ndarray, *, correct: bool
    ) -> np.ndarray | None:
        """Tightens the upper bounds of the pairs in `mask` from their current iterates.

        The iterate is made exactly admissible (it is strictly inside its cones up to rounding;
        the projection settles that exactly) and, with `correct`, also corrected toward zero
        residual.

        Returns:
            (6, M) the wrench errors G f + w (N) at the admissible forces found for the M pairs
            in `mask` (dual directions for their lower bounds), None if it selects none.
        """
        if not mask.any():
            return None
        sel = np.flatnonzero(mask)
        G = _select(self.G_last, mask)
        ub, f, e = upper_bound_last(
            G,
            self.wrench_of(mask),
            _select(self.x, mask).astype(float) * self.scale,
            self.mu,
            f_max,
            gram_factor=_gram_factor(G) if correct else None,
            force_bound=self.force_bound,
        )
        better = ub < self.ub[sel]
        self.ub[sel[better]] = ub[better]
        self.f_best[..., sel[better]] = f[..., better]
        return e

    def tighten_lower(
        self,
        mask: np.ndarray | None,
        f_max: np.ndarray,
        y: np.ndarray | None = None,
    ) -> None:
        """Tightens the lower bounds of the pairs in `mask` (None: all) by the dual directions
        y (6, M), by default those of their last full Newton step, y = G (x + dx) + w."""
        if mask is None:
            y = self.e_full if y is None else y
            lb = lower_bound_last(self.G_last, self.w_last, y, self.mu, f_max, self.force_bound)
            if self.reach is not None:
                lb -= _torque_reach(self.reach, y)
            np.fmax(self.lb, lb, out=self.lb)  # fmax: ignore a NaN bound
            return
        if not mask.any():
            return
        sel = np.flatnonzero(mask)
        y = _select(self.e_full, mask) if y is None else y
        lb = lower_bound_last(
            _select(self.G_last, mask), self.wrench_of(mask), y, self.mu, f_max, self.force_bound
        )
        if self.reach is not None:
            lb -= _torque_reach(_select(self.reach, mask), y)
        self.lb[sel] = np.fmax(self.lb[sel], lb)

    def wrench_error(self) -> np.ndarray:
        """Returns G x + w, (6, N), in units of the largest force bound."""
        n = self.x.shape[-1]
        w = self.w if self.per_pair_wrench else self.w[:, None]
        return np.einsum("ajm,jm->am", self.G_ipm, self.x.reshape(12, n)) + w

    def __len__(self) -> int:
        return self.index.shape[0]

    def _state(self) -> list[str]:
        names = list(self._STATE)
        if self.G_ipm is not self.G_last:
            names.append("G_ipm")
        if self.P is not None:
            names.append("P")
        if self.per_pair_wrench:
            names += ["w", "w_last"]
        if self.reach is not None:
            names.append("reach")
        return names

    def keep(self, mask: np.ndarray) -> None:
        """Drops the pairs where `mask` is False."""
        self.index = self.index[mask]
        self.iterations = self.iterations[mask]
        shared = self.G_ipm is self.G_last
        for name in self._state():
            setattr(self, name, _select(getattr(self, name), mask))
        if shared:
            self.G_ipm = self.G_last

    def extend(self, other: _Problem) -> None:
        """Appends the pairs of another problem with the same physics."""
        self.index = np.concatenate([self.index, other.index])
        self.iterations = np.concatenate([self.iterations, other.iterations])
        shared = self.G_ipm is self.G_last
        for name in self._state():
            setattr(self, name, np.concatenate([getattr(self, name), getattr(other, name)], -1))
        if shared:
            self.G_ipm = self.G_last

    def slack(self) -> np.ndarray:
        """Returns s = h + E x, (4, 8, N)."""
        return self.E(self.x) + self.h

    def E(self, x: np.ndarray) -> np.ndarray:
        """Returns E x, (4, 8, N), for contact-frame forces x (4, 3, N)."""
        out = np.zeros((4, 8) + x.shape[2:], dtype=x.dtype)
        out[0, :4] = self.mu * x[:, 2]
        out[1, :4] = x[:, 0]
        out[2, :4] = x[:, 1]
        if self.normal_bound:
            out[0, 4:] = -x[:, 2]
        else:
            out[1, 4:] = x[:, 0]
            out[2, 4:] = x[:, 1]
            out[3, 4:] = x[:, 2]
        return out

    def E_T(self, z: np.ndarray) -> np.ndarray:
        """Returns E^T z, (4, 3, N)."""
        if self.normal_bound:
            return np.stack([z[1, :4], z[2, :4], self.mu * z[0, :4] - z[0, 4:]], axis=1)
        return np.stack(
            [z[1, :4] + z[1, 4:], z[2, :4] + z[2, 4:], self.mu * z[0, :4] + z[3, 4:]], axis=1
        )

    def newton_blocks(self, W: NTScaling) -> np.ndarray:
        """Returns the 3 x 3 diagonal blocks of E^T W^-2 E, (3, 3, 4, N), one per contact."""
        mu = self.mu
        w = W.w
        inv_beta2 = 1.0 / W.beta**2
        # E_k^T W_k^-2 E_k = (2 a a^T - E_k^T J E_k) / beta^2 with a = E_k^T J w for each cone
        # (W^-2 u = (2 Jw (Jw . u) - J u) / beta^2).
        if self.normal_bound:
            # Friction cones as below; the normal bound's E_k = -e_0 e_n^T adds only
            # (2 w0^2 - 1) / beta^2 (= z_b / s_b on the zero-padded subspace) to the nn entry.
            a = np.empty((3, 4) + w.shape[2:], dtype=w.dtype)
            a[0], a[1], a[2] = -w[1, :4], -w[2, :4], mu * w[0, :4]
            a *= np.sqrt(2.0 * inv_beta2[:4])
            D = a[:, None] * a[None, :]  # (3, 3, 4, N)
            D[0, 0] += inv_beta2[:4]
            D[1, 1] += inv_beta2[:4]
            D[2, 2] += (2.0 * w[0, 4:] ** 2 - 1.0) * inv_beta2[4:] - mu * mu * inv_beta2[:4]
            return D
        a = np.empty((3,) + w.shape[1:], dtype=w.dtype)
        a[0, :4], a[1, :4], a[2, :4] = -w[1, :4], -w[2, :4], mu * w[0, :4]
        a[:, 4:] = w[1:, 4:]
        a *= np.sqrt(2.0 * inv_beta2)
        outer = a[:, None] * a[None, :]  # (3, 3, 8, N)
        D = outer[:, :, :4] + outer[:, :, 4:]  # (3, 3, 4, N): friction + ball of each contact
        both = inv_beta2[:4] + inv_beta2[4:]
        D[0, 0] += both
        D[1, 1] += both
        D[2, 2] += inv_beta2[4:] - mu * mu * inv_beta2[:4]
        return D


def _newton_step(problem, K, W, r_x, u):
    """Solves the Newton system for the scaled target ds~ + dz~ = u, keeping s = h + E x.

    In the scaled variables ds~ = W^-1 ds, dz~ = W dz, with t = W^-1 u:
    H dx = E^T t - r_x, ds~ = W^-1 E dx, dz~ = u - ds~ (and ds = E dx, dz = W^-1 dz~).

    Returns:
        (dx (4, 3, N), ds~ (4, 8, N), dz~ (4, 8, N)).
    """
    dx = K.solve(problem.E_T(W.apply_inverse(u)) - r_x)
    ds = W.apply_inverse(problem.E(dx))
    return dx, ds, u - ds


def _step_bound(lam, lam_jdot, ds, dz, *, normal_bound: bool = False) -> np.ndarray:
    """Returns the largest step keeping lambda + alpha ds~ and lambda + alpha dz~ in the cones.

    With `normal_bound`, cones 4-7 are scalars (zero-padded): their step is the linear
    -lambda_0 / d_0 where d_0 < 0. (max_step's quadratic has a double root there, and a
    discriminant that rounds below zero would report no crossing at all.)"""
    if not normal_bound:
        return np.minimum(
            max_step(lam, ds, lam_jdot).min(axis=0), max_step(lam, dz, lam_jdot).min(axis=0)
        )
    f = slice(0, 4)
    step = np.minimum(
        max_step(lam[:, f], ds[:, f], lam_jdot[f]).min(axis=0),
        max_step(lam[:, f], dz[:, f], lam_jdot[f]).min(axis=0),
    )
    lam_b = lam[0, 4:]
    for d in (ds[0, 4:], dz[0, 4:]):
        with np.errstate(divide="ignore", invalid="ignore"):
            linear = np.where(d < 0.0, -lam_b / np.where(d < 0.0, d, -1.0), np.inf)
        step = np.minimum(step, linear.min(axis=0))
    return step


def _interior_point_iteration(problem: _Problem) -> np.ndarray:
    """Advances every pair by one predictor-corrector step; returns (N,) whether it could.

    Also sets problem.e_full, the wrench error G (x + dx) + w of the full (undamped) Newton
    step: a dual direction that often proves "unstable" an iteration before the iterate does.
    """
    n = problem.x.shape[-1]
    W = nt_scaling(problem.slack(), problem.z)
    lam = W.lam
    lam_jdot = jdot(lam)
    G = problem.G_ipm
    r_x = np.einsum("ajm,am->jm", G, problem.e).reshape(4, 3, n)
    r_x -= problem.E_T(problem.z)
    gap = np.einsum("kcn,kcn->n", lam, lam) / 8.0  # s . z / 8, the mean complementarity
    # The Newton matrix G^T G + E^T W^-2 E.
    D = problem.newton_blocks(W)
    if problem.P is None:
        K = GramPlusBlocks(G.reshape(6, 4, 3, n), D)
    else:
        K = BlockCholesky(problem.P, D)
    # Predictor (affine scaling): ds~ + dz~ = -lambda.
    _, ds_a, dz_a = _newton_step(problem, K, W, r_x, -lam)
    linear = problem.normal_bound
    sigma = mehrotra_centring(_step_bound(lam, lam_jdot, ds_a, dz_a, normal_bound=linear))
    r_c = corrector_target(lam, ds_a, dz_a, sigma * gap)
    dx, ds, dz = _newton_step(problem, K, W, r_x, jordan_inverse_product(lam, r_c))
    alpha = np.minimum(1.0, 0.99 * _step_bound(lam, lam_jdot, ds, dz, normal_bound=linear))
    ok = K.ok & np.isfinite(alpha) & np.isfinite(dx).all(axis=(0, 1))
    alpha = np.where(ok, alpha, 0.0)
    G_dx = np.einsum("ajm,jm->am", G, dx.reshape(12, n))
    problem.e_full = problem.e + G_dx
    problem.x += alpha * dx
    problem.z += alpha * W.apply_inverse(dz)
    problem.e = problem.wrench_error()
    return ok


def _stream(
    G: np.ndarray,
    pairs: np.ndarray,
    out: BatchedSolution,
    *,
    w_ext: np.ndarray,
    mu: float,
    f_max: np.ndarray,
    force_bound: str,
    threshold: float,
    stable_below: float,
    gap_atol: float,
    gap_rtol: float,
    max_iterations: int,
    window: int,
    dtype: type,
    start: _Handover | None = None,
    torque_reach: np.ndarray | None = None,
) -> _Handover:
    """Streams the pairs `pairs` (indices into G) through the interior-point method.

    Writes every pair's answer into `out` and returns the pairs left uncertified with their
    last iterates. With `start` (aligned with `pairs`), the pairs resume from its iterates
    where it says so, and their iterations count on from its counts.
    """
    labels_only = bool(np.isinf(gap_atol))
    start_point = LABELS_START if labels_only else EXACT_START

    def admit(first: int, stop: int) -> _Problem:
        chosen = pairs[first:stop]
        problem = _Problem(
            G[chosen],
            w_ext[chosen] if w_ext.ndim == 2 else w_ext,
            mu,
            f_max,
            chosen,
            start_point,
            woodbury=labels_only,
            force_bound=force_bound,
            dtype=dtype,
            start=None if start is None else start.slice(first, stop),
            torque_reach=None if torque_reach is None else torque_reach[chosen],
        )
        if start is not None:
            problem.iterations = start.iterations[first:stop].copy()
        return problem

    n = pairs.shape[0]
    left = []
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
        # Bounds are computed only where they may certify this iteration: the upper bound by
        # the correction toward zero residual for the pairs whose iterate nearly balances the
        # wrench (it may prove "stable"). Labels only, the lower bound of every pair comes
        # from the dual direction of the full Newton step (a better direction than the
        # damped iterate's: 1.2 instead of 1.6 iterations per library pair). With exact
        # residuals, both bounds come from the admissible iterate (its upper bound must be
        # within the gap tolerance of the lower one, and a direction from the same forces
        # closes the gap), and only once the complementarity s . z (times f_max^2, in N^2, an
        # estimate of the squared objective's suboptimality: the residual is about s . z / r
        # from its optimum) says that the residual may be accurate enough. That test is only
        # a filter (a pair it holds back is checked again after the next iteration), so it is
        # generous by a factor of 100.
        r = np.sqrt(np.einsum("an,an->n", problem.e, problem.e)) * scale
        near = r <= CORRECTION_BELOW * scale
        if labels_only:
            # The dual bound first: a pair it proves unstable needs no correction.
            problem.tighten_lower(None, f_max)
            problem.tighten_upper(near & ~(problem.lb > threshold), f_max, correct=True)
        else:
            suboptimality = np.einsum("kcn,kcn->n", problem.slack(), problem.z) * scale**2
            hopeful = (r > stable_below) & (
                suboptimality <= 100.0 * (gap_atol + gap_rtol * r) * np.maximum(r, threshold)
            )
            e = problem.tighten_upper(hopeful & ~near, f_max, correct=False)
            problem.tighten_lower(hopeful & ~near, f_max, e)
            e = problem.tighten_upper(near, f_max, correct=True)
            if e is not None:
                problem.tighten_lower(near & hopeful, f_max, _select(e, hopeful[near]))
        stable = problem.ub <= stable_below
        unstable = (problem.lb > threshold) & (
            problem.ub - problem.lb <= gap_atol + gap_rtol * problem.ub
        )
        done = stable | unstable
        running = ~done & ok & (problem.iterations < max_iterations)
        if not running.all():
            # Pairs leaving keep the best upper bound found, their iterate's included (labels
            # only, that of a pair proven unstable is computed here, once).
            problem.tighten_upper(~running & ~stable, f_max, correct=False)
            leaving = ~running
            idx = problem.index[leaving]
            out.certified[idx] = done[leaving]
            out.stable[idx] = stable[leaving]
            out.residual[idx] = problem.ub[leaving]
            out.lower_bound[idx] = problem.lb[leaving]
            out.f_C[idx] = np.moveaxis(_select(problem.f_best, leaving), -1, 0)
            out.iterations[idx] = problem.iterations[leaving]
            given_up = ~running & ~done
            left.append(
                _Handover(
                    index=problem.index[given_up],
                    resume=ok[given_up],
                    x=_select(problem.x, given_up),
                    z=_select(problem.z, given_up),
                    iterations=problem.iterations[given_up],
                )
            )
            problem.keep(running)
        if queued < n and len(problem) < 0.75 * window:
            stop = min(n, queued + window - len(problem))
            problem.extend(admit(queued, stop))
            queued = stop
    return _Handover.concatenate(left)


def solve_force_closure_batched(
    G: np.ndarray,
    w_ext: np.ndarray,
    *,
    mu: float,
    f_max: np.ndarray,
    threshold: float,
    force_bound: str = "norm",
    stable_margin: float = 0.5,
    gap_atol: float = 1e-7,
    gap_rtol: float = 1e-6,
    max_iterations: int = MAX_ITERATIONS,
    window: int = 1024,
    torque_reach: np.ndarray | None = None,
) -> BatchedSolution:
    """Solves and certifies the force-closure SOCP of many pairs at once.

    The pairs stream through a rolling window: ``window`` pairs iterate together, and pairs
    that finish are replaced by new ones, so every numpy operation works on arrays of about the
    same, cache-friendly size. Labels only, a first pass iterates in float32 (see the module
    docstring) and the pairs it leaves uncertified are solved again from the start in float64.

    Args:
        G: (N, 6, 12) grasp matrices of full row rank (run the rank filter first).
        w_ext: (6,) external wrench about Cm in W ([N; N*m]), or (N, 6) one per pair.
        mu: Friction coefficient.
        f_max: (4,) per-contact force bounds (N).
        threshold: Stability threshold on the residual norm (N).
        force_bound: What f_max bounds: "norm" (||f_i|| <= f_max_i, the released DG16M bound)
            or "normal" (f_i,n <= f_max_i, a jaw squeezing with its grip force).
        stable_margin: A pair is certified stable when its residual is at most
            (1 - stable_margin) * threshold.
        gap_atol: Absolute accuracy (N) required of the residual of a certified unstable pair;
            np.inf certifies the label only (lb > threshold), leaving the residual an upper bound.
        gap_rtol: Relative accuracy required of the residual of a certified unstable pair.
        max_iterations: Interior-point iterations (in float64) before a pair is given up as
            uncertified.
        window: Number of pairs iterated together (1024: the arrays of a window stay small
            enough to be reused by the allocator instead of being mapped afresh each
            iteration, 7% faster than 2048 per CPU second).
        torque_reach: Optional (N, 3, 3) R: labels only, the pairs' wrench may also take any
            torque R u, ||u|| <= 1 (N m; a relaxation of the object's tilt on the pads,
            :mod:`~drake_grasp.stability.object_tilt`). A pair is then certified unstable when
            no admissible forces and torque come within the threshold (the lower bound
            phi(y) - ||R^T y_tau|| along a unit y exceeds it); stable still means that the
            forces alone balance the wrench, as a torque of zero is one of them. Pairs
            stable only with the torque stay uncertified.

    Returns:
        The BatchedSolution; uncertified pairs carry the best bounds found. Its iterations
        count those of both passes.
    """
    G = np.asarray(G, dtype=float)
    n = G.shape[0]
    out = BatchedSolution(
        certified=np.zeros(n, dtype=bool),
        stable=np.zeros(n, dtype=bool),
        residual=np.full(n, np.inf),
        lower_bound=np.full(n, -np.inf),
        f_C=np.zeros((n, 4, 3)),
        iterations=np.zeros(n, dtype=np.int64),
    )
    w_ext = np.asarray(w_ext, dtype=float)
    if w_ext.shape not in ((6,), (n, 6)):
        raise ValueError(f"w_ext must have shape (6,) or ({n}, 6), got {w_ext.shape}")
    if torque_reach is not None:
        torque_reach = np.asarray(torque_reach, dtype=float)
        if torque_reach.shape != (n, 3, 3):
            raise ValueError(f"torque_reach must have shape ({n}, 3, 3), got {torque_reach.shape}")
        if not np.isinf(gap_atol):
            raise ValueError("torque_reach certifies labels only: pass gap_atol=np.inf")
    if n == 0:
        return out
    kwargs = {
        "w_ext": w_ext,
        "mu": mu,
        "f_max": np.asarray(f_max, dtype=float),
        "force_bound": force_set(force_bound).force_bound,  # validated here
        "threshold": threshold,
        "stable_below": (1.0 - stable_margin) * threshold,
        "gap_atol": gap_atol,
        "gap_rtol": gap_rtol,
        "window": window,
        "torque_reach": torque_reach,
    }
    if np.isinf(gap_atol):
        left = _stream(
            G,
            np.arange(n),
            out,
            max_iterations=min(FLOAT32_ITERATIONS, max_iterations),
            dtype=np.float32,
            **kwargs,
        )
        # Pairs still running go on in float64 from their iterates; pairs whose float32
        # iteration broke down start afresh. Both keep counting their iterations.
        resume = left.resume & (left.iterations < max_iterations)
        if resume.any() or (~left.resume).any():
            keep = resume | ~left.resume
            _stream(
                G,
                left.index[keep],
                out,
                max_iterations=max_iterations,
                dtype=np.float64,
                start=left.take(keep, resume[keep]),
                **kwargs,
            )
    else:
        _stream(G, np.arange(n), out, max_iterations=max_iterations, dtype=np.float64, **kwargs)
    return out
