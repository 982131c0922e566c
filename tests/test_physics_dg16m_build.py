"""A `dg16m` build labels with DG16M's own constants, whatever the grippers (issue 10, item 1).

The build passes its grippers to the force-closure test; the `dg16m` preset fixes the force
bound at 60 N, so the grippers' grip force (70 N Franka, 100 N Robotiq) must not replace it.
Each stored pair is recomputed here with an independent formulation in CVXPY (forces in W, no
contact frames, the released DG16M constants: mu 0.4, ||f_i|| <= 60 N, 6 kg, g = 10, inward
normals, moments about the stored centre of mass, stable when the grasp matrix has rank 6 and the
residual is <= 1e-5 N), and the labels must agree on every pair. The same recomputation with
the grip force in place of 60 N disagrees on some pairs: the check would have caught the old
precedence (grippers first).
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest

from drake_grasp.dataset import read_grasp_file
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.sampling import SamplingConfig

MU, F_DG16M, MASS, G, THRESHOLD = 0.4, 60.0, 6.0, 10.0, 1e-5
SINGLES = 30  # about 400 candidate pairs, 230 kept: a few seconds in all


class NormBoundLabeller:
    """min ||sum f_i + m g; sum (p_i - com) x f_i|| over f_i in W with ||f_i - (n_i . f_i) n_i||
    <= mu n_i . f_i and ||f_i|| <= f_bound; one CVXPY problem with parameters, reused."""

    def __init__(self, *, mu: float, f_bound: float) -> None:
        self.f = cp.Variable((4, 3))
        self.normal = [cp.Parameter(3) for _ in range(4)]
        self.tangent = [cp.Parameter((3, 3)) for _ in range(4)]  # I - n n^T
        self.arm = [cp.Parameter((3, 3)) for _ in range(4)]  # [p_i - com]x
        self.weight = cp.Parameter(3)
        constraints = []
        for i in range(4):
            constraints += [
                cp.norm(self.tangent[i] @ self.f[i]) <= mu * (self.normal[i] @ self.f[i]),
                cp.norm(self.f[i]) <= f_bound,
            ]
        force = cp.sum(self.f, axis=0) + self.weight
        moment = sum(self.arm[i] @ self.f[i] for i in range(4))
        self.problem = cp.Problem(cp.Minimize(cp.norm(cp.hstack([force, moment]))), constraints)

    def stable(self, p_WC: np.ndarray, n_WC: np.ndarray, p_WCm: np.ndarray) -> bool:
        """DG16M's label: rank 6 (forces in W to the wrench about p_WCm), then the residual."""
        arms = [p - p_WCm for p in p_WC]
        G_W = np.vstack([np.hstack([np.eye(3)] * 4), np.hstack([skew(r) for r in arms])])
        if np.linalg.matrix_rank(G_W) < 6:
            return False
        residual = self.residual(p_WC, n_WC, p_WCm)
        # An inaccurate solve is trusted only far from the threshold.
        accurate = self.problem.status == cp.OPTIMAL
        assert accurate or abs(np.log10(max(residual, 1e-30) / THRESHOLD)) > 1.0
        return residual <= THRESHOLD

    def residual(self, p_WC: np.ndarray, n_WC: np.ndarray, p_WCm: np.ndarray) -> float:
        for i in range(4):
            n = n_WC[i] / np.linalg.norm(n_WC[i])
            self.normal[i].value = n
            self.tangent[i].value = np.eye(3) - np.outer(n, n)
            self.arm[i].value = skew(p_WC[i] - p_WCm)
        self.weight.value = np.array([0.0, 0.0, -MASS * G])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "may be inaccurate": see stable()
            self.problem.solve(solver=cp.CLARABEL)
        return float(self.problem.value)


def skew(r: np.ndarray) -> np.ndarray:
    """[r]x, with [r]x f = r x f."""
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


@pytest.mark.parametrize("gripper, grip_force", [("panda_hand", 70.0), ("robotiq_2f85", 100.0)])
def test_dg16m_build_labels_use_60_n_not_the_grip_force(tmp_path, gripper, grip_force):
    config = BuildConfig(
        grippers=(gripper, gripper),
        sampling=SamplingConfig(num_grasps=SINGLES),
        labels=LabelConfig(preset="dg16m", max_passing=200, min_failed=200, metrics=()),
    )
    (result,) = run_jobs(library_jobs(["chair"], [0], tmp_path), config)
    assert result.status == "done", result.reason
    data = read_grasp_file(tmp_path / "chair_s0.h5")
    assert data.config["build"]["labels"]["preset"] == "dg16m"
    assert 10 <= data.labels.sum() < len(data)  # both labels are represented
    # The stored forces respect DG16M's bound, not the gripper's.
    assert np.linalg.norm(data.contact_forces[data.labels], axis=-1).max() <= F_DG16M + 1e-6

    def labels(f_bound: float) -> np.ndarray:
        labeller = NormBoundLabeller(mu=MU, f_bound=f_bound)
        pairs = zip(data.contact_points, data.contact_normals, strict=True)
        return np.array([labeller.stable(p, n, data.com) for p, n in pairs])

    recomputed = labels(F_DG16M)
    disagree = np.flatnonzero(recomputed != data.labels)
    assert disagree.size == 0, f"{disagree.size} of {len(data)} pairs disagree: {disagree[:10]}"
    # The check is sensitive to the bug it guards against.
    assert (labels(grip_force) != data.labels).any()
