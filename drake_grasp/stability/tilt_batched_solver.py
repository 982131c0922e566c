"""A vectorised, certified solver of the force-closure SOCP with the object's tilt on the pads.

The label with the tilt (:mod:`~drake_grasp.stability.object_tilt`) asks, per pair, for

    r* = min ||G f + w + [0; M theta]||  over  f_i in K_i (the truncated cones, f_n <= F_i),
         ||theta|| <= rho,  and  -r-_ij f_n,i <= k_ij . theta <= r+_ij f_n,i,

k_ij = K_ij u_ij the patch moment per rotation and r+-_ij its reach (``ObjectTilt.moment_reach``).
The MathematicalProgram reference (``ForceClosureProgram(object_tilt=True)``, Clarabel) solves
it one pair at a time, about 0.4 ms a pair; here all pairs advance together through the
primal-dual interior-point method of :mod:`batched_solver` (Nesterov-Todd scaling, Mehrotra's
predictor-corrector, iterates kept primal feasible as s = h + E x), on 15 variables instead
of 12: x = (f / F_max, theta / rho). Its cones are the four friction cones and the ball of
theta (second-order), the four normal bounds and the 16 pressure-centre limits (linear, each
row divided by its reach so that its coefficient on f_n is one). The Newton matrix
A^T A + E^T W^-2 E (A = [G, [0; M] rho / F_max]) is a dense 15 x 15 per pair, factorised by the
vectorised Cholesky of :mod:`_batched_linalg`.

As in :mod:`batched_solver`, the iterates are never trusted as such; every iteration bounds the
optimum from both sides, in float64:

* upper: the iterate made exactly admissible (the forces projected onto their sets, theta
  scaled into its ball and limits at those forces, ``ObjectTilt.admissible_scale``), and once
  it nearly balances the wrench, also the iterate moved by the minimum-norm correction
  -A^+ (A x + w) first: r* <= ||G f + w + [0; M theta]|| at either;
* lower (weak duality, with the pressure-centre limits taken into the objective by multipliers
  lambda_ij^+- >= 0): for a unit y,

      r* >= y . w - sum_i h_K(-G_i^T y + Lambda_i e_n) - rho ||M y_tau + sum_ij (lambda_ij^+ -
            lambda_ij^-) k_ij||,   Lambda_i = sum_j (lambda_ij^+ r+_ij + lambda_ij^- r-_ij),

  since every feasible (f, theta) has ||.|| >= y . (.) >= y . (.) - sum lambda s(f, theta)
  (s >= 0 the limits' slacks), and the minimum of the right side over the relaxed set (each f_i
  in K_i, theta in its ball) separates into the truncated cones' support functions and the
  ball's. Any y and lambda >= 0 give a valid bound; the iteration's residual direction and its
  limit multipliers (z / (||A x + w|| reach)) make it tight at the optimum.

A pair stops once ub <= (1 - stable_margin) threshold (stable) or lb > threshold (unstable),
with ``gap_atol`` finite also ub - lb <= gap_atol + gap_rtol ub (its residual accurate). Pairs
not certified within ``max_iterations``, or whose patches have a limit of zero reach (no interior
point), are returned uncertified for the reference to solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_grasp.stability._batched_linalg import cholesky, cholesky_solve
from drake_grasp.stability._second_order_cone import (
    corrector_target,
    jdot,
    jordan_inverse_product,
    max_step,
    mehrotra_centring,
    nt_scaling,
)
from drake_grasp.stability.batched_solver import BatchedSolution
from drake_grasp.stability.certificates import admissible_forces
from drake_grasp.stability.force_sets import force_set
from drake_grasp.stability.object_tilt import ObjectTilt
from drake_grasp.stability.truncated_cone import truncated_cone_support

__all__ = ["MAX_ITERATIONS", "TiltSolution", "solve_tilt_batched", "tilt_residual_lower_bound"]

_TRUNCATED_CONE = force_set("normal")
MAX_ITERATIONS = 40
"""Interior-point iterations before a pair is given up as uncertified, by default."""
# The start: each contact squeezes with this fraction of its bound, theta = 0, z = DUAL_START e.
# Speed only (answers are proven whatever the start): on captured chunks of the bucket's and the
# tray's labelling, chosen on one chunk of each and checked on four others, 3.6-4.6 iterations
# a pair for labels and 8.9-9.7 for exact residuals, against 4.7-5.6 and 9.7-10.3 from (0.5,
# 0.01).
SQUEEZE_START = 0.8
DUAL_START = 3e-4
# The correction toward zero residual is tried below this residual (in units of F_max).
CORRECTION_BELOW = 1e-2
# A limit with less reach than this (m) has no interior point unless its moment is zero too.
REACH_FLOOR = 1e-12
# Degree of the cone: 4 friction cones and the ball (second-order), 20 linear rows.
_DEGREE = 25


@dataclass
class TiltSolution(BatchedSolution):
    """Certified answers of :func:`solve_tilt_batched` for N pairs: the fields of
    ``BatchedSolution`` for the SOCP with the tilt (``residual`` ||G f_C + w + [0; M theta]||
    at the returned, exactly admissible forces and rotation; ``certified`` also proves the
    residual where the gap tolerance is finite), and the rotation.

    Attributes:
        theta: (N, 3) the rotation of the object on the pads in W (rad).
    """

    theta: np.ndarray

    @staticmethod
    def uncertified(n: int) -> TiltSolution:
        """N pairs with nothing proven (the answer before any iteration)."""
        return TiltSolution(
            certified=np.zeros(n, dtype=bool),
            stable=np.zeros(n, dtype=bool),
            residual=np.full(n, np.inf),
            lower_bound=np.full(n, -np.inf),
            f_C=np.full((n, 4, 3), np.nan),
            iterations=np.zeros(n, dtype=np.int64),
            theta=np.zeros((n, 3)),
        )


def _lower_bound_last(G, w, M, k, reach, rho, y, multipliers, mu, f_max) -> np.ndarray:
    """Batch-last :func:`tilt_residual_lower_bound`: G (6, 12, N), w (6,), M (3, 3, N),
    k (4, 2, 3, N), reach and multipliers (4, 2, 2, N), rho (N,), y (6, N)."""
    norm = np.sqrt(np.einsum("an,an->n", y, y))
    y = y / np.where(norm > 0, norm, np.inf)  # a zero direction gives the bound 0
    d = -np.einsum("ajn,an->jn", G, y).reshape(4, 3, -1)
    d[:, 2] += np.einsum("ijsn,ijsn->in", multipliers, reach)
    support = truncated_cone_support(d, mu, np.asarray(f_max, dtype=float)[:, None], axis=1)
    signed = multipliers[:, :, 0] - multipliers[:, :, 1]  # (4, 2, N)
    b = np.einsum("abn,bn->an", M, y[3:]) + np.einsum("ijn,ijcn->cn", signed, k)
    ball = rho * np.sqrt(np.einsum("an,an->n", b, b))
    return w @ y - support.sum(axis=0) - ball


def tilt_residual_lower_bound(
    G: np.ndarray,
    w_ext: np.ndarray,
    tilt: ObjectTilt,
    y: np.ndarray,
    multipliers: np.ndarray,
    *,
    mu: float,
    f_max: np.ndarray,
) -> np.ndarray:
    """The weak-duality bound of the module docstring: a lower bound on the optimal residual
    with the tilt, for any directions y and any multipliers >= 0 of the pressure-centre limits.

    Args:
        G: (N, 6, 12) grasp matrices.
        w_ext: (6,) external wrench about Cm in W ([N; N*m]).
        tilt: The N pairs' ObjectTilt.
        y: (N, 6) directions (normalised here; a zero row gives the bound 0).
        multipliers: (N, 4, 2, 2) lambda >= 0 (1 / m) of the limits k_ij . theta <= r+_ij f_n,i
            ([..., 0]) and -k_ij . theta <= r-_ij f_n,i ([..., 1]).
        mu: Friction coefficient.
        f_max: (4,) per-contact bounds on the normal force (N).

    Returns:
        (N,) lower bounds (N); a bound <= 0 proves nothing.
    """
    if np.any(np.asarray(multipliers) < 0):
        raise ValueError("the limits' multipliers must be >= 0 for the bound to hold")

    def last(a):
        return np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype=float), 0, -1))

    return _lower_bound_last(
        last(G),
        np.asarray(w_ext, dtype=float),
        last(tilt.torque_map()),
        last(tilt.stiffness[..., None] * tilt.u_W),
        last(tilt.moment_reach()),
        np.asarray(tilt.rotation, dtype=float),
        last(y),
        last(multipliers),
        mu,
        f_max,
    )


def _take(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.compress(mask, a, axis=-1)


class _TiltProblem:
    """The pairs still running, batch last.

    x (15, N): forces / F_max (contact i at 3i..3i+2: t1, t2, n), then theta / rho.
    Second-order cones (4, 5, N): the friction cones (mu x_n, x_t1, x_t2, 0), padded with a
    coordinate that stays exactly zero, and the ball (1, theta / rho). Linear rows (20, N): the
    normal bounds F_i / F_max - x_n,i, then per contact i, axis j, sign (+, -) the limit
    x_n,i -+ c_ij . x_theta, c_ij = rho k_ij / (F_max r+-_ij).
    """

    _STATE = ("x", "z_soc", "z_lin", "A", "P", "h_lin", "c", "reach", "rho", "G")
    _STATE += ("gram_factor", "M", "k")
    _STATE += ("e", "e_full", "ub", "lb", "f_best", "theta_best")

    def __init__(self, G, w, tilt: ObjectTilt, mu, f_max, index):
        n = len(G)
        self.mu = float(mu)
        self.f_max = np.asarray(f_max, dtype=float)
        self.scale = float(self.f_max.max())
        self.index = index
        self.iterations = np.zeros(n, dtype=np.int64)
        self.tilt = tilt
        self.G = np.ascontiguousarray(np.moveaxis(G, 0, -1))  # (6, 12, N), N
        self.w = np.asarray(w, dtype=float)  # (6,), N: the same for every pair
        self.rho = np.asarray(tilt.rotation, dtype=float)  # (N,)
        self.M = np.moveaxis(tilt.torque_map(), 0, -1)  # (3, 3, N), N m / rad
        self.A = np.zeros((6, 15, n))
        self.A[:, :12] = self.G
        self.A[3:, 12:] = self.M * (self.rho / self.scale)
        self.P = np.einsum("aim,ajm->ijm", self.A, self.A)
        # The lower Cholesky factor of A A^T (6, 6, N), for the correction toward zero residual.
        self.gram_factor = cholesky(np.einsum("aim,bim->abm", self.A, self.A))[0]
        # k (4, 2, 3, N): the moment about u_ij per rotation; reach (4, 2, 2, N): + then -.
        self.k = k = np.moveaxis(tilt.stiffness[..., None] * tilt.u_W, 0, -1)
        reach = np.moveaxis(tilt.moment_reach(), 0, -1)
        # A limit of zero reach and zero moment is f_n >= 0 (the friction cone implies it).
        self.reach = np.where(reach > REACH_FLOOR, reach, 1.0)
        # c (4, 2, 2, 3, N): the theta coefficients of the limit rows, their sign folded in.
        sign = np.array([1.0, -1.0])[None, None, :, None, None]
        self.c = sign * k[:, :, None] * (self.rho / self.scale) / self.reach[:, :, :, None]
        self.h_lin = np.zeros((20, n))
        self.h_lin[:4] = (self.f_max / self.scale)[:, None]
        self.x = np.zeros((15, n))
        self.x[2:12:3] = SQUEEZE_START * self.h_lin[:4]
        self.z_soc = np.zeros((4, 5, n))
        self.z_soc[0] = DUAL_START
        self.z_lin = np.full((20, n), DUAL_START)
        self.ub = np.full(n, np.inf)
        self.lb = np.full(n, -np.inf)
        self.f_best = np.full((4, 3, n), np.nan)
        self.theta_best = np.zeros((3, n))
        self.e = self.error()
        self.e_full = self.e

    def __len__(self) -> int:
        return len(self.index)

    def keep(self, mask: np.ndarray) -> None:
        """Drops the pairs where `mask` is False."""
        for name in self._STATE:
            setattr(self, name, _take(getattr(self, name), mask))
        self.index = self.index[mask]
        self.iterations = self.iterations[mask]
        self.tilt = self.tilt.take(mask)

    def error(self) -> np.ndarray:
        """A x + w / F_max, (6, N)."""
        return np.einsum("ajn,jn->an", self.A, self.x) + (self.w / self.scale)[:, None]

    def E_soc(self, x: np.ndarray) -> np.ndarray:
        """E x of the second-order cones, (4, 5, N)."""
        out = np.zeros((4, 5) + x.shape[1:])
        f = x[:12].reshape(4, 3, -1)
        out[0, :4] = self.mu * f[:, 2]
        out[1, :4] = f[:, 0]
        out[2, :4] = f[:, 1]
        out[1:, 4] = x[12:]
        return out

    def E_lin(self, x: np.ndarray) -> np.ndarray:
        """E x of the linear rows, (20, N)."""
        x_n = x[2:12:3]
        moments = np.einsum("ijscn,cn->ijsn", self.c, x[12:])
        limits = x_n[:, None, None] - moments
        return np.concatenate([-x_n, limits.reshape(16, -1)])

    def E_T(self, z_soc: np.ndarray, z_lin: np.ndarray) -> np.ndarray:
        """E^T z, (15, N)."""
        n = z_lin.shape[-1]
        out = np.zeros((15, n))
        f = out[:12].reshape(4, 3, n)
        f[:, 0] = z_soc[1, :4]
        f[:, 1] = z_soc[2, :4]
        limits = z_lin[4:].reshape(4, 2, 2, n)
        f[:, 2] = self.mu * z_soc[0, :4] - z_lin[:4] + limits.sum(axis=(1, 2))
        out[12:] = z_soc[1:, 4] - np.einsum("ijscn,ijsn->cn", self.c, limits)
        return out

    def slacks(self) -> tuple[np.ndarray, np.ndarray]:
        """s = h + E x: of the second-order cones (4, 5, N) and of the linear rows (20, N)."""
        s_soc = self.E_soc(self.x)
        s_soc[0, 4] += 1.0
        return s_soc, self.E_lin(self.x) + self.h_lin

    def newton_matrix(self, W, d_lin: np.ndarray) -> np.ndarray:
        """A^T A + E^T W^-2 E, (15, 15, N); d_lin (20, N) = z / s of the linear rows."""
        H = self.P.copy()
        inv_beta2 = 1.0 / W.beta**2
        w = W.w
        # Friction cone i: (2 a a^T + diag(1, 1, -mu^2)) / beta^2, a = (-w1, -w2, mu w0).
        a = np.stack([-w[1, :4], -w[2, :4], self.mu * w[0, :4]])  # (3, 4, N)
        blocks = 2.0 * a[:, None] * a[None, :]
        blocks[0, 0] += 1.0
        blocks[1, 1] += 1.0
        blocks[2, 2] -= self.mu**2
        blocks *= inv_beta2[:4]
        for i in range(4):
            H[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] += blocks[:, :, i]
        # The ball: (2 a a^T + I) / beta^2, a = -w_1.
        b = w[1:, 4]
        ball = 2.0 * b[:, None] * b[None, :]
        ball[np.arange(3), np.arange(3)] += 1.0
        H[12:, 12:] += ball * inv_beta2[4]
        # Linear rows: d v v^T, v the row's coefficients on (x_n,i, theta).
        normal = np.arange(2, 12, 3)
        H[normal, normal] += d_lin[:4]
        d = d_lin[4:].reshape(4, 2, 2, -1)
        H[normal, normal] += d.sum(axis=(1, 2))
        cross = -np.einsum("ijsn,ijscn->icn", d, self.c)  # (4, 3, N)
        H[normal, 12:] += cross
        H[12:, normal] += np.moveaxis(cross, 0, 1)
        H[12:, 12:] += np.einsum("ijsn,ijsan,ijsbn->abn", d, self.c, self.c)
        return H

    def tighten_upper(self, rows: np.ndarray, *, correct: bool) -> None:
        """Tightens ub of the pairs in `rows` from their iterates made admissible (with
        `correct`, moved by the correction toward zero residual first)."""
        if not rows.any():
            return
        x = _take(self.x, rows)
        if correct:
            x = x - self.correction(rows)
        f, theta, e = self.admissible(x, rows)
        ub = np.sqrt(np.einsum("an,an->n", e, e))
        sel = np.flatnonzero(rows)
        better = ub < self.ub[sel]
        self.ub[sel[better]] = ub[better]
        self.f_best[..., sel[better]] = f[..., better]
        self.theta_best[:, sel[better]] = theta[:, better]

    def tighten_lower(self) -> None:
        """Tightens lb along the residual directions of the iterate and of its full Newton
        step, with the current limit multipliers."""
        for y in (self.e, self.e_full):
            np.fmax(self.lb, self.lower_bound(y), out=self.lb)

    def correction(self, rows: np.ndarray) -> np.ndarray:
        """A^+ (A x + w / F_max) of the pairs in `rows`, (15, M): the least step to balance."""
        v = cholesky_solve(_take(self.gram_factor, rows), _take(self.e, rows))
        return np.einsum("ajm,am->jm", _take(self.A, rows), v)

    def admissible(self, x: np.ndarray, rows: np.ndarray):
        """(f (4, 3, M) N, theta (3, M) rad, G f + w + [0; M theta] (6, M) N) of iterates x
        (15, M) of the pairs in `rows`, made exactly admissible: the forces projected, theta
        scaled into its ball and limits at them."""
        f = admissible_forces(
            x[:12].reshape(4, 3, -1) * self.scale, self.mu, self.f_max[:, None], _TRUNCATED_CONE
        )
        rho = _take(self.rho, rows)
        theta = x[12:] * rho
        theta = theta * self.tilt.take(rows).admissible_scale(theta.T, f[:, 2].T)
        e = np.einsum("ajn,jn->an", _take(self.G, rows), f.reshape(12, -1)) + self.w[:, None]
        e[3:] += np.einsum("abn,bn->an", _take(self.M, rows), theta)
        return f, theta, e

    def lower_bound(self, y: np.ndarray) -> np.ndarray:
        """(N,) the dual bound along y (6, N) at the current limit multipliers, N."""
        # lambda_r = z_r / (||A x + w|| reach_r): the norm's multipliers of the limits, 1 / m.
        r = np.sqrt(np.einsum("an,an->n", self.e, self.e))
        z = np.maximum(self.z_lin[4:], 0.0).reshape(4, 2, 2, -1)
        multipliers = z / (np.where(r > 0, r, np.inf) * self.reach)
        return _lower_bound_last(
            self.G,
            self.w,
            self.M,
            self.k,
            self.reach,
            self.rho,
            y,
            multipliers,
            self.mu,
            self.f_max,
        )

    def iterate(self) -> np.ndarray:
        """One predictor-corrector step of every pair; returns (N,) whether it could."""
        s_soc, s_lin = self.slacks()
        W = nt_scaling(s_soc, self.z_soc)
        lam = W.lam
        lam_jdot = jdot(lam)
        w_lin = np.sqrt(s_lin / self.z_lin)
        lam_lin = np.sqrt(s_lin * self.z_lin)
        gap = np.einsum("kcn,kcn->n", lam, lam) + np.einsum("rn,rn->n", lam_lin, lam_lin)
        gap /= _DEGREE
        r_x = np.einsum("ajn,an->jn", self.A, self.e) - self.E_T(self.z_soc, self.z_lin)
        L, ok = cholesky(self.newton_matrix(W, self.z_lin / s_lin))

        def newton(u_soc, u_lin):
            rhs = self.E_T(W.apply_inverse(u_soc), u_lin / w_lin) - r_x
            dx = cholesky_solve(L, rhs)
            ds_soc = W.apply_inverse(self.E_soc(dx))
            ds_lin = self.E_lin(dx) / w_lin
            return dx, (ds_soc, ds_lin), (u_soc - ds_soc, u_lin - ds_lin)

        def step_bound(ds, dz):
            soc = np.minimum(
                max_step(lam, ds[0], lam_jdot).min(axis=0),
                max_step(lam, dz[0], lam_jdot).min(axis=0),
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                for d in (ds[1], dz[1]):
                    linear = np.where(d < 0.0, -lam_lin / np.where(d < 0.0, d, -1.0), np.inf)
                    soc = np.minimum(soc, linear.min(axis=0))
            return soc

        _, ds_a, dz_a = newton(-lam, -lam_lin)
        sigma = mehrotra_centring(step_bound(ds_a, dz_a))
        r_soc = corrector_target(lam, ds_a[0], dz_a[0], sigma * gap)
        r_lin = -lam_lin * lam_lin - ds_a[1] * dz_a[1] + sigma * gap
        dx, ds, dz = newton(jordan_inverse_product(lam, r_soc), r_lin / lam_lin)
        alpha = np.minimum(1.0, 0.99 * step_bound(ds, dz))
        ok &= np.isfinite(alpha) & np.isfinite(dx).all(axis=0)
        alpha = np.where(ok, alpha, 0.0)
        self.e_full = self.e + np.einsum("ajn,jn->an", self.A, dx)
        self.x += alpha * dx
        self.z_soc += alpha * W.apply_inverse(dz[0])
        self.z_lin += alpha * dz[1] / w_lin
        self.e = self.error()
        return ok


def solve_tilt_batched(
    G: np.ndarray,
    w_ext: np.ndarray,
    tilt: ObjectTilt,
    *,
    mu: float,
    f_max: np.ndarray,
    threshold: float,
    stable_margin: float = 0.5,
    gap_atol: float = np.inf,
    gap_rtol: float = 1e-6,
    max_iterations: int = MAX_ITERATIONS,
) -> TiltSolution:
    """Solves and certifies the force-closure SOCP with the object's tilt of many pairs at once.

    Args:
        G: (N, 6, 12) grasp matrices of full row rank.
        w_ext: (6,) external wrench about Cm in W ([N; N*m]).
        tilt: The N pairs' ObjectTilt.
        mu: Friction coefficient.
        f_max: (4,) per-contact bounds on the normal force (N; ``force_bound="normal"``).
        threshold: Stability threshold on the residual norm (N).
        stable_margin: Certified stable when the residual is at most
            (1 - stable_margin) * threshold.
        gap_atol: Absolute accuracy (N) required of the residual of a certified unstable pair;
            np.inf (labels only): lb > threshold suffices.
        gap_rtol: Relative accuracy required of it.
        max_iterations: Iterations before a pair is given up as uncertified.

    Returns:
        The TiltSolution; uncertified pairs carry the best bounds found.
    """
    G = np.asarray(G, dtype=float)
    n = len(G)
    if len(tilt) != n:
        raise ValueError(f"tilt has {len(tilt)} pairs, G {n}")
    w_ext = np.asarray(w_ext, dtype=float)
    if w_ext.shape != (6,):
        raise ValueError(f"w_ext must have shape (6,), got {w_ext.shape}")
    out = TiltSolution.uncertified(n)
    moments = np.abs(tilt.stiffness[..., None] * tilt.u_W).sum(-1)[..., None]
    # A limit of zero reach on a moment that is not zero leaves no interior point.
    solvable = ~((tilt.moment_reach() <= REACH_FLOOR) & (moments > 0)).any(axis=(1, 2, 3))
    index = np.flatnonzero(solvable)
    if not index.size:
        return out
    problem = _TiltProblem(G[index], w_ext, tilt.take(index), mu, f_max, index)
    stable_below = (1.0 - stable_margin) * threshold
    exact = not np.isinf(gap_atol)
    while len(problem):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ok = problem.iterate()
            problem.iterations += 1
            problem.tighten_lower()
            # Upper bounds only where they may certify: a pair that nearly balances the wrench
            # may be stable (the iterate and its correction), and with exact residuals a pair
            # proven unstable needs one to close the gap.
            r = np.sqrt(np.einsum("an,an->n", problem.e, problem.e))
            near = r <= CORRECTION_BELOW
            problem.tighten_upper(near & ~(problem.lb > threshold), correct=True)
            problem.tighten_upper(exact & (near | (problem.lb > threshold)), correct=False)
        stable = problem.ub <= stable_below
        unstable = (problem.lb > threshold) & (
            problem.ub - problem.lb <= gap_atol + gap_rtol * problem.ub
        )
        done = stable | unstable
        running = ~done & ok & (problem.iterations < max_iterations)
        if not running.all():
            leaving = ~running
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                problem.tighten_upper(leaving & ~np.isfinite(problem.ub), correct=False)
            idx = problem.index[leaving]
            out.certified[idx] = done[leaving]
            out.stable[idx] = stable[leaving]
            out.residual[idx] = problem.ub[leaving]
            out.lower_bound[idx] = problem.lb[leaving]
            out.f_C[idx] = np.moveaxis(_take(problem.f_best, leaving), -1, 0)
            out.theta[idx] = _take(problem.theta_best, leaving).T
            out.iterations[idx] = problem.iterations[leaving]
            problem.keep(running)
    return out
