"""DA2's released force-closure test on hand-built contacts, its labels in a build, and the
disagreement count.

Every expected value is derived by hand in the comments (eigenvalues of G G^T of symmetric
boxes, ||G c||^2 of tilted jaws), or is a bound proved in drake_grasp/stability/da2.py, never a
value recomputed by the labeller.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.objects import load_object
from drake_grasp.stability import force_closure
from drake_grasp.stability.da2 import (
    DA2_QUALITY,
    da2_force_closure,
    label_disagreement,
)

ORIGIN = np.zeros(3)


def squeeze(y: float, half_width: float, *, tilt: float = 0.0):
    """A parallel-jaw grasp on the x faces of a box at height y, closing along x.

    Contacts (+w, y, +tilt) and (-w, y, -tilt) with the faces' inward normals -x and +x: the jaw
    line is tilted by atan(tilt / w) from the normals, as in a friction-cone antipodal grasp.
    """
    p = np.array([[half_width, y, tilt], [-half_width, y, -tilt]])
    n = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    return p, n


def pair(left, right):
    return np.concatenate([left[0], right[0]])[None], np.concatenate([left[1], right[1]])[None]


def test_symmetric_antipodal_pair_on_a_wide_box_passes_the_strict_rule():
    # Contacts (+-a, +-b, 0) about their mean 0: G G^T = diag(4 I, S) with the second moment
    # S = diag(4 b^2, 4 a^2, 4 (a^2 + b^2)) = diag(0.16, 0.09, 0.25): lambda_min = 0.09 >= 0.01;
    # the normals cancel (sum n = 0) and so do their moments: loss_8b = 0 < 1.
    p, n = pair(squeeze(0.2, 0.15), squeeze(-0.2, 0.15))
    da2 = da2_force_closure(p, n, ORIGIN, rule="strict")
    assert da2.min_eigenvalue[0] == pytest.approx(0.09, abs=1e-12)
    assert da2.loss_8b[0] == pytest.approx(0.0, abs=1e-24)
    assert da2.loss_8a[0] == 0.0 and da2.stable[0]
    # The released batch code writes a failed test as 0, so a value that is exactly 0 reads as
    # failed: this ideal pair (loss_8a = 0: all eigenvalues above eps; loss_8b = 0) is rejected.
    assert not da2_force_closure(p, n, ORIGIN).stable[0]


def test_gripper_sized_antipodal_pair_passes_the_released_rule():
    # A 0.06 m thick box held at y = +-0.15, the right jaw tilted by t = 0.01 m: its moments
    # (0, -t, -0.15) + (0, -t, +0.15) leave (0, -2 t, 0), so loss_8b = 4 t^2 = 4e-4.
    # Untilted, S = diag(4 * 0.15^2, 4 * 0.03^2, 4 (0.03^2 + 0.15^2)): lambda = 0.0036 < eps,
    # loss_8a = (0.01 - 0.0036)^2 = 4.096e-5 (the tilt only raises lambda a little).
    t = 0.01
    p, n = pair(squeeze(0.15, 0.03), squeeze(-0.15, 0.03, tilt=t))
    da2 = da2_force_closure(p, n, ORIGIN)
    assert da2.loss_8b[0] == pytest.approx(4 * t**2, rel=1e-12)
    assert da2.quality[0] == pytest.approx(1 - 4 * t**2, rel=1e-12)
    assert 0 < da2.loss_8a[0] < 0.01 and da2.stable[0]
    untilted = da2_force_closure(*pair(squeeze(0.15, 0.03), squeeze(-0.15, 0.03)), ORIGIN)
    assert untilted.min_eigenvalue[0] == pytest.approx(0.0036, abs=1e-12)
    assert untilted.loss_8a[0] == pytest.approx((0.01 - 0.0036) ** 2, abs=1e-15)


def test_released_rule_fails_a_pair_whose_normals_sum_to_more_than_one():
    # The right jaw's two normals both lean by theta towards +y (a tapered face): sum n =
    # (0, 2 sin theta, 0), and their moments still cancel (each is (0, 0, +-(0.03 sin theta -
    # 0.15 cos theta))), so loss_8b = 4 sin^2 theta: 1 at theta = 30 degrees. The contact points,
    # hence G and lambda_min = 0.0036 < eps, do not change.
    def leaning(theta_deg):
        s, c = np.sin(np.radians(theta_deg)), np.cos(np.radians(theta_deg))
        right = squeeze(-0.15, 0.03)[0], np.array([[-c, s, 0.0], [c, s, 0.0]])
        return da2_force_closure(*pair(squeeze(0.15, 0.03), right), ORIGIN)

    for theta in (29.0, 31.0):
        assert leaning(theta).loss_8b[0] == pytest.approx(4 * np.sin(np.radians(theta)) ** 2)
        assert leaning(theta).min_eigenvalue[0] == pytest.approx(0.0036, abs=1e-12)
    assert leaning(29.0).stable[0] and not leaning(31.0).stable[0]


def test_one_gripper_alone_fails_the_strict_rule_but_not_the_released_one():
    # Two contacts cannot resist a moment about the line through them: G has rank 5 and
    # lambda_min(G G^T) = 0, so the strict rule fails. The released rule asks nothing of the
    # rank (lambda_min < eps is what it requires), so a tilted single grasp passes it: DA2's
    # pairing, not its force-closure test, keeps such pairs out.
    one = squeeze(0.0, 0.03, tilt=0.01)
    p, n = one[0][None], one[1][None]
    strict = da2_force_closure(p, n, ORIGIN, rule="strict")
    assert strict.min_eigenvalue[0] == pytest.approx(0.0, abs=1e-12) and not strict.stable[0]
    assert da2_force_closure(p, n, ORIGIN).stable[0]
    # The same grasp given as both arms of a pair (four contacts, two of them repeated).
    both = pair(one, one)
    assert not da2_force_closure(*both, ORIGIN, rule="strict").stable[0]


@pytest.mark.parametrize("rule", ["released", "strict"])
def test_parallel_normals_on_one_face_fail(rule):
    # Four contacts on the top face z = 0.05, all pushing down: sum n = (0, 0, -4) and the
    # moments cancel about the origin (sum p is on the z axis), so loss_8b = 16 > 1.
    a = 0.1
    p = np.array([[[a, a, 0.05], [-a, a, 0.05], [a, -a, 0.05], [-a, -a, 0.05]]])
    down = np.tile([0.0, 0.0, -1.0], (1, 4, 1))
    da2 = da2_force_closure(p, down, ORIGIN, rule=rule)
    assert da2.loss_8b[0] == pytest.approx(16.0) and not da2.stable[0]
    # Moments about R = (0.1, 0, 0) gain -r x sum n = (0, -0.4, 0): loss_8b = 16 + 0.16.
    shifted = da2_force_closure(p, down, np.array([0.1, 0.0, 0.0]), rule=rule)
    assert shifted.loss_8b[0] == pytest.approx(16.16)


def test_no_parallel_jaw_pair_under_0_1_m_passes_the_strict_rule():
    # The bound of the module docstring: lambda_min(G G^T) <= (d_1^2 + d_2^2) / 2 for contact
    # spans d_1, d_2, below eps = 0.01 for spans up to the 2F-85's 0.085 m; so the strict rule
    # rejects every such pair and the released eigenvalue condition holds for all of them.
    rng = np.random.default_rng(0)
    n_pairs = 500
    mid = rng.uniform(-0.5, 0.5, (n_pairs, 2, 3))
    axis = rng.normal(size=(n_pairs, 2, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    span = rng.uniform(0.005, 0.085, (n_pairs, 2, 1))
    half = 0.5 * span * axis
    p = np.stack([mid[:, 0] + half[:, 0], mid[:, 0] - half[:, 0]], 1)
    p = np.concatenate([p, np.stack([mid[:, 1] + half[:, 1], mid[:, 1] - half[:, 1]], 1)], 1)
    n = np.stack([-axis[:, 0], axis[:, 0], -axis[:, 1], axis[:, 1]], 1)
    da2 = da2_force_closure(p, n, rng.uniform(-0.5, 0.5, 3), rule="strict")
    bound = 0.5 * (span[:, 0, 0] ** 2 + span[:, 1, 0] ** 2)
    assert (da2.min_eigenvalue <= bound + 1e-12).all()
    assert not da2.stable.any() and (da2.loss_8a > 0).all()


def test_a_pair_too_heavy_for_the_grip_passes_da2_and_fails_the_socp():
    # The gripper-sized pair of the released test above. DA2 sees no weight; the SOCP with the
    # `physical` preset must lift m g with friction alone (the normals are horizontal): at most
    # sum_i mu F = 4 * 0.4 * 70 N = 112 N, far below 100 kg * 9.81 = 981 N. At 1 kg it holds.
    p, n = pair(squeeze(0.15, 0.03), squeeze(-0.15, 0.03, tilt=0.01))
    grippers = (SimpleNamespace(grip_force=70.0), SimpleNamespace(grip_force=70.0))
    assert da2_force_closure(p, n, ORIGIN).stable[0]
    heavy = SimpleNamespace(com=ORIGIN, mass=100.0, friction=0.4)
    light = SimpleNamespace(com=ORIGIN, mass=1.0, friction=0.4)
    assert not force_closure(p, n, heavy, preset="physical", grippers=grippers).stable[0]
    assert force_closure(p, n, light, preset="physical", grippers=grippers).stable[0]


def test_bad_inputs_name_the_fix():
    p, n = pair(squeeze(0.15, 0.03), squeeze(-0.15, 0.03))
    with pytest.raises(ValueError, match="rule="):
        da2_force_closure(p, n, ORIGIN, rule="paper")
    with pytest.raises(ValueError, match="leading axis"):
        da2_force_closure(p[0], n[0], ORIGIN)
    with pytest.raises(ValueError, match="zero length"):
        da2_force_closure(p, np.zeros_like(n), ORIGIN)
    with pytest.raises(ValueError, match="NaN"):
        da2_force_closure(np.full_like(p, np.nan), n, ORIGIN)
    empty = da2_force_closure(np.zeros((0, 4, 3)), np.zeros((0, 4, 3)), ORIGIN)
    assert empty.stable.shape == (0,)


def _fake(ours, theirs):
    return SimpleNamespace(
        path="fake.h5", labels=np.array(ours, bool), qualities={DA2_QUALITY: np.array(theirs)}
    )


def test_label_disagreement_counts_a_hand_made_case():
    data = _fake([1, 1, 0, 0, 1], [1, 0, 1, 0, 1])
    counts = label_disagreement(data)
    assert counts == {
        "n": 5,
        "ours_pass_da2_fail": 1,
        "ours_fail_da2_pass": 1,
        "both_pass": 2,
        "both_fail": 1,
        "agreement": pytest.approx(0.6),
    }
    # Summed over files.
    summed = label_disagreement([data, _fake([0, 0], [1, 1])])
    assert summed["n"] == 7 and summed["ours_fail_da2_pass"] == 3
    assert summed["agreement"] == pytest.approx(3 / 7)


def test_label_disagreement_refuses_data_without_da2_labels():
    with pytest.raises(KeyError, match="--labels da2"):
        label_disagreement(SimpleNamespace(path="x.h5", labels=np.ones(2, bool), qualities={}))
    with pytest.raises(ValueError, match="3 values for 2 labels"):
        label_disagreement(_fake([1, 0], [1, 0, 1]))


def test_build_stores_da2_labels_of_the_stored_contacts(tmp_path):
    out = tmp_path / "data"
    argv = ["build", "--objects", "bar", "--out", str(out), "--singles", "30", "--workers", "1"]
    argv += ["--no-progress"]
    assert main([*argv, "--labels", "da2"]) == 0
    data = read_grasp_file(out / "bar_s0.h5")
    stored = data.qualities[DA2_QUALITY]
    assert stored.dtype == bool and stored.shape == data.labels.shape and len(stored) > 0
    assert DA2_QUALITY in data.config["build"]["labels"]["metrics"]
    obj = load_object("bar", seed=0)
    direct = da2_force_closure(data.contact_points, data.contact_normals, obj.mesh.centroid)
    np.testing.assert_array_equal(stored, direct.stable)
    counts = label_disagreement(data)
    assert counts["n"] == len(data.labels)
    assert counts["both_pass"] + counts["ours_pass_da2_fail"] == int(data.labels.sum())
    # A build without DA2 labels does not count the file as its own, nor the reverse: the
    # metrics are part of the stored configuration.
    assert main([*argv, "--resume"]) == 2
    mtime = (out / "bar_s0.h5").stat().st_mtime_ns
    assert main([*argv, "--labels", "da2", "--resume"]) == 0
    assert (out / "bar_s0.h5").stat().st_mtime_ns == mtime


def test_build_without_labels_flag_keeps_the_default_metrics(tmp_path):
    out = tmp_path / "plain"
    argv = ["build", "--objects", "bar", "--out", str(out), "--singles", "30", "--workers", "1"]
    assert main([*argv, "--no-progress"]) == 0
    data = read_grasp_file(out / "bar_s0.h5")
    assert DA2_QUALITY not in data.qualities
    assert DA2_QUALITY not in data.config["build"]["labels"]["metrics"]
    assert main([*argv, "--no-progress", "--labels", "da2", "--resume"]) == 2
