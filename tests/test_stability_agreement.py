"""The batched path against the MathematicalProgram reference, and Clarabel against SCS.

Pairs come from antipodal grasps sampled on every library object (:mod:`drake_grasp.testing`),
tested with both force bounds: `dg16m` (||f|| <= 60 N) on every other object, `physical` with
f_max = 70 N (f_n <= 70 N) on the others. Labels must agree on every pair; residuals within the
solvers' tolerance:
the batched residual is certified to within 1e-7 N + 1e-6 of itself of the optimum, Clarabel's
(at its default tolerances) measured within about 2e-7 relative, so the test allows
1e-7 N + 2e-6 r.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_grasp.stability import force_closure
from drake_grasp.testing import (
    sample_antipodal_pairs,
    sample_library_pairs,
    validation_objects,
)

F_MAX_PHYSICAL = 70.0  # N, the Franka hand's continuous grip force


def residual_tolerance(r: np.ndarray) -> np.ndarray:
    return 1e-7 + 2e-6 * np.abs(r)


def run_agreement(num_pairs: int, seed: int) -> dict[str, int]:
    counts = {"pairs": 0, "stable": 0, "rank_deficient": 0, "fallback": 0, "normal": 0, "norm": 0}
    for k, (obj, p_WC, n_WC) in enumerate(sample_library_pairs(num_pairs, seed=seed)):
        kwargs = {"preset": "dg16m"} if k % 2 == 0 else {"f_max": F_MAX_PHYSICAL}
        batched = force_closure(p_WC, n_WC, obj, method="batched", **kwargs)
        reference = force_closure(p_WC, n_WC, obj, method="mathematicalprogram", **kwargs)
        np.testing.assert_array_equal(batched.rank, reference.rank)
        np.testing.assert_array_equal(batched.status, reference.status, err_msg=obj.name)
        solved = reference.status != "rank_deficient"
        difference = np.abs(batched.residual - reference.residual)[solved]
        assert np.all(difference <= residual_tolerance(reference.residual[solved])), obj.name
        assert np.all(batched.residual[batched.stable] <= 1e-5)
        counts["pairs"] += len(batched)
        counts["stable"] += int(batched.stable.sum())
        counts["rank_deficient"] += int((~solved).sum())
        counts["fallback"] += int((batched.method == "mathematicalprogram").sum())
        counts[batched.physics.force_bound] += len(batched)
    return counts


def test_batched_labels_agree_with_mathematicalprogram_on_20k_pairs():
    counts = run_agreement(20_000, seed=11)
    assert counts["pairs"] >= 20_000
    assert min(counts["normal"], counts["norm"]) > 5000  # both force bounds
    assert counts["stable"] > 500  # both labels are well represented


@pytest.mark.slow
def test_batched_labels_agree_with_mathematicalprogram_on_100k_pairs():
    counts = run_agreement(100_000, seed=2024)
    print("agreement on", counts)
    assert counts["pairs"] >= 100_000


def test_clarabel_and_scs_agree():
    total = 0
    for k, (obj, p_WC, n_WC) in enumerate(sample_library_pairs(340, seed=5)):
        kwargs = {"preset": "dg16m"} if k % 2 == 0 else {"f_max": F_MAX_PHYSICAL}
        clarabel = force_closure(p_WC, n_WC, obj, method="mathematicalprogram", **kwargs)
        scs = force_closure(p_WC, n_WC, obj, method="mathematicalprogram", solver="scs", **kwargs)
        np.testing.assert_array_equal(clarabel.status, scs.status)
        solved = clarabel.status != "rank_deficient"
        np.testing.assert_allclose(
            scs.residual[solved], clarabel.residual[solved], rtol=1e-5, atol=1e-6
        )
        total += len(clarabel)
    assert total >= 340


def test_worker_processes_give_identical_results():
    obj = validation_objects()[0]
    p_WC, n_WC = sample_antipodal_pairs(obj, 9000, seed=3)
    one = force_closure(p_WC, n_WC, obj, preset="dg16m")
    two = force_closure(p_WC, n_WC, obj, preset="dg16m", workers=2)
    for name in ("rank", "stable", "status", "method"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    # The chunks put pairs into differently composed solver windows, and numpy's vectorised
    # kernels may round a pair's arithmetic differently by its position in an array (a vector
    # lane or the scalar tail): the forces of a pair can then differ at 1e-14 N (seen at HEAD
    # on one of these 9,000 pairs). Anything beyond rounding would be a bug.
    for name in ("residual", "forces"):
        np.testing.assert_allclose(
            getattr(one, name), getattr(two, name), rtol=1e-12, atol=1e-12, err_msg=name
        )
