"""Generation checked by Drake (issue 25 item 3): what the file holds passes the evaluator's query.

The shipped ``small`` checkpoints on the bar (where their samples pass often enough to keep the
file quick): every checked single closes on the object with its gripper clear of it, every
checked pair passes what FCE asks before its force-closure program, as the evaluator itself
finds on the written file; a bare cloud says that nothing was checked. The DAGDiff checkpoint
shipped until issue 25's item 4 (``tests/fixtures``, the released recipe: every chain kept,
about 1 pair in 40 passing on the bucket): ``raw`` is the sampler's output as before, and the
cap's shortfall is said; the same for the older CGDF's raw pairs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from conftest import fingertip_pose

import drake_grasp as dg
import learning.generation.checked as checked
from drake_grasp.cli import build_parser, main
from drake_grasp.evaluation import evaluate_file
from drake_grasp.evaluation.metrics import REASONS
from learning.cgdf.generate import generate as generate_cgdf
from learning.cgdf.sampler import sample_grasps
from learning.dagdiff.generate import generate as generate_dagdiff
from learning.dagdiff.sampler import sample_pairs
from learning.diffusion.schedule import FINAL_PHASE
from learning.generation.checked import next_round
from learning.generation.objects import object_cloud
from learning.generation.pairs import farthest_region_pairs
from learning.registry import shipped_checkpoint
from learning.training.loop import load_checkpoint

torch.set_num_threads(1)
OLDER_DAGDIFF = Path(__file__).resolve().parent / "fixtures" / "dagdiff_small_2026_12_16.pt"
OLDER_CGDF = OLDER_DAGDIFF.with_name("cgdf_small_2026_12_16.pt")


def meta_of(path) -> dict:
    with h5py.File(path) as f:
        return json.loads(f["meta/config"][()])


def mid_plane_offsets(contacts: dg.Contacts, X_WG: np.ndarray, arm: int) -> np.ndarray:
    """(N,) m, gripper ``arm``'s contacts' midpoint along its x_G from its centre (the Franka
    hand's pads are symmetric about x_G = 0)."""
    p_WM = 0.5 * (contacts.points[:, 2 * arm] + contacts.points[:, 2 * arm + 1])
    return np.einsum("ni,ni->n", p_WM - X_WG[:, arm, :3, 3], X_WG[:, arm, :3, 0])


def dagdiff_copy(path: Path, **sampler) -> Path:
    """The shipped DAGDiff under a copy of its config with ``sampler``'s fields."""
    from learning.training.checkpoints import read_checkpoint, save_checkpoint

    state = read_checkpoint(shipped_checkpoint("dagdiff"))
    state["config"]["sampler"] |= sampler
    return save_checkpoint(path, state)


def test_checked_dagdiff_pairs_pass_the_evaluators_own_query(tmp_path):
    out = tmp_path / "d.h5"
    # The shipped sampler without its 1,024-chain pool (sampler.checked_chains): seconds, not
    # minutes, of chains.
    ckpt = dagdiff_copy(tmp_path / "s.pt", checked_chains=0)
    result = generate_dagdiff(ckpt, object="bar", n=6, seed=1, out=out)
    assert result.checked and result.shortfall is None and len(result.pairs) == 6
    evaluation = evaluate_file(out, metrics=("fce", "gcr"))
    assert evaluation.rates["gcr"].count == 0 and evaluation.rates["gcr"].total == 6
    assert not set(evaluation.outcomes.fce_reason) & set(REASONS)
    meta = meta_of(out)
    counts = meta["check"]["counts"]["pairs"]
    assert meta["checked"] is True and counts["passed"] >= 6
    # The samples depend on the thread count as well as the seed: the file says which.
    assert meta["torch_threads"] == torch.get_num_threads() == 1
    # Each gripper was centred on its contacts before the check, and is written so.
    scene = dg.GraspScene(dg.load_object("bar"), ("panda_hand", "panda_hand"))
    contacts = scene.contacts(result.pairs)
    for arm in (0, 1):
        np.testing.assert_allclose(mid_plane_offsets(contacts, result.pairs, arm), 0, atol=1e-6)
    # Chains drawn, in units of ceil(n / q) at the checked path's own quantile (the shipped
    # sampler's raw quantile is stricter): the first round's factor at least; the pairs the
    # energy filter keeps of them reach the check.
    _, config, _ = load_checkpoint(shipped_checkpoint("dagdiff"), learner="dagdiff")
    assert config.sampler.checked_energy_quantile > config.sampler.energy_quantile
    base = math.ceil(6 / config.sampler.checked_energy_quantile)
    assert meta["sampled"] >= 4 * base and 0 < counts["sampled"] <= meta["sampled"]
    assert counts["passed"] <= min(counts["closing"], counts["object_clear"])
    assert meta["check"]["factor"] == meta["sampled"] / base
    if meta["check"]["ranked_by"] == "energy":
        assert np.all(np.diff(result.energy) >= 0)


def test_checked_dagdiff_pairs_are_ranked_by_a_trained_fc_head(monkeypatch, tmp_path):
    # The shipped FC head predates today's head (loaded as untrained): mark the fresh head
    # trained, sample without its guidance, and the kept pairs come highest logit first.
    import learning.dagdiff.generate as dagdiff_generate

    loaded = {}

    def with_fc_head(*args, **kwargs):
        generator = load_generator(*args, **kwargs)
        generator.model.heads_trained[0] = True
        loaded["model"] = generator.model
        return generator

    load_generator = dagdiff_generate.load_generator
    monkeypatch.setattr(dagdiff_generate, "load_generator", with_fc_head)
    ckpt = dagdiff_copy(tmp_path / "s.pt", checked_chains=0)
    result = generate_dagdiff(ckpt, object="bar", n=6, seed=1, fc_guidance=False)
    assert result.check["ranked_by"] == "fc_head" and len(result.pairs) == 6
    model = loaded["model"]
    with torch.no_grad():
        context = model.encode(torch.as_tensor(result.cloud, dtype=torch.float32)[None])
        X = torch.as_tensor(result.pairs, dtype=torch.float32)[None]
        t = torch.full((1, 6), FINAL_PHASE)
        logits = model.fc_logit(context, X, t)[0].numpy()
    assert np.all(np.diff(logits) <= 1e-6)


def test_checked_cgdf_singles_and_pairs_pass_the_evaluators_own_query(tmp_path):
    pairs_file, singles_file = tmp_path / "p.h5", tmp_path / "s.h5"
    paired = generate_cgdf(None, object="bar", n=4, pairs=True, seed=2, out=pairs_file)
    assert paired.checked and len(paired.pairs) == 4
    evaluation = evaluate_file(pairs_file, metrics=("fce", "gcr"))
    assert evaluation.rates["gcr"].count == 0 and evaluation.rates["gcr"].total == 4
    assert not set(evaluation.outcomes.fce_reason) & set(REASONS)
    singles = generate_cgdf(None, object="bar", n=5, seed=2, out=singles_file)
    assert singles.checked and len(singles.singles) == 5
    assert np.all(np.diff(singles.energy) >= 0)  # the best n: lowest energy first
    single_arm = evaluate_file(singles_file, metrics=("gcr",))
    assert single_arm.rates["gcr"].count == 0 and single_arm.rates["gcr"].total == 5
    # The evaluator scores single-arm files by GCR only: "closes on the object" is the
    # scene's own query, run here on the poses as written.
    scene = dg.GraspScene(dg.load_object("bar"), ("panda_hand", "panda_hand"))
    with h5py.File(singles_file) as f:
        written = f["singles/transforms"][()]
    contacts = scene.single_contacts(written, arm=0)
    assert contacts.found[:, 0].all()
    # One move: where it brings other surface between the pads the contacts move with it (one
    # single here, by 0.6 mm), against offsets of up to 29 mm before.
    offsets = mid_plane_offsets(contacts, written[:, None], 0)
    assert np.abs(offsets).max() < 1e-3 and np.median(np.abs(offsets)) < 1e-6
    counts = meta_of(singles_file)["check"]["counts"]["grasps"]
    assert counts["passed"] >= 5 and counts["sampled"] >= 4 * 5


def test_the_check_keeps_contacts_inside_the_fingertips(box_object):
    # Two Franka hands grasp the box's 0.06 m thickness at either end, each pad reaching
    # `reach` onto the box past its end face: the contact is the centre of the pad's face patch,
    # reach / 2 inside the pad's fingertip edge.
    obj, X_WB = box_object
    R_WB, p_WB = X_WB[:3, :3], X_WB[:3, 3]
    panda = dg.load_gripper("panda_hand")
    tip_beyond_tcp = (
        panda.closing_region_center_G[2] + 0.5 * panda.closing_region_size[2] - panda.tcp_offset
    )

    def pair(reach: float) -> np.ndarray:
        overhang = tip_beyond_tcp - reach  # fingertip centre outside the end face
        return np.stack(
            [
                fingertip_pose(
                    panda,
                    R_WB @ [side * (0.15 + overhang), 0, 0] + p_WB,
                    -side * R_WB[:, 0],
                    R_WB[:, 2],
                )
                for side in (1.0, -1.0)
            ]
        )

    poses = np.stack([pair(2 * checked.TIP_MARGIN - 1e-3), pair(2 * checked.TIP_MARGIN + 1e-3)])
    evaluators = checked.DrakeCheck.of(obj, (panda, panda))
    strict = checked.DrakeCheck.of(obj, (panda, panda), tip_margin=checked.TIP_MARGIN)
    assert evaluators.pairs(poses).tolist() == [True, True]
    assert strict.pairs(poses).tolist() == [False, True]
    assert strict.pairs_counts.inside_tips == 1 and strict.pairs_counts.closing == 2
    assert strict.singles(poses[:, 0], arm=0).tolist() == [False, True]


def test_raw_is_the_sampler_output_as_before(tmp_path):
    """--raw: DAGDiff's n lowest-energy chains and CGDF's farthest pairs of its 2 n singles,
    rebuilt here from the samplers themselves with the same seed."""
    n, seed = 5, 3
    out = tmp_path / "raw.h5"
    argv = ["generate", "dagdiff", "--object", "bar", "--n", str(n), "--sample-seed", str(seed)]
    argv += ["--ckpt", str(OLDER_DAGDIFF)]
    assert main([*argv, "--raw", "--threads", "1", "--no-progress", "--out", str(out)]) == 0
    model, config, _ = load_checkpoint(OLDER_DAGDIFF, learner="dagdiff")
    cloud = object_cloud(dg.load_object("bar"), config.data.num_points, seed)
    trained = [bool(v) for v in model.heads_trained]
    X, energy = sample_pairs(
        model,
        cloud,
        n,
        config=config,
        seed=seed,
        fc_guidance=trained[0] and config.fc_head,
        collision_guidance=trained[1] and config.collision_head,
    )
    order = np.argsort(energy, kind="stable")
    with h5py.File(out) as f:
        np.testing.assert_array_equal(f["grasps/grasps"][()], X[order])
    assert meta_of(out)["checked"] is False

    raw = generate_cgdf(OLDER_CGDF, object="bar", n=n, pairs=True, seed=seed, raw=True)
    model, config, _ = load_checkpoint(OLDER_CGDF, learner="cgdf")
    cloud = object_cloud(dg.load_object("bar"), config.data.num_points, seed)
    singles, energy = sample_grasps(model, cloud, 2 * n, config=config, seed=seed)
    gripper = dg.load_gripper("panda_hand")
    pairs, _ = farthest_region_pairs(
        singles, energy, cloud, (gripper, gripper), n, regions=config.sampler.regions
    )
    assert not raw.checked
    np.testing.assert_array_equal(raw.singles, singles)
    np.testing.assert_array_equal(raw.pairs, pairs)


def test_a_bare_cloud_says_that_nothing_was_checked(tmp_path, capsys):
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, object_cloud(dg.load_object("bar"), 1000, 0))
    out = tmp_path / "c.h5"
    argv = ["generate", "dagdiff", "--points", str(cloud), "--n", "2", "--threads", "1"]
    assert main([*argv, "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "nothing was checked" in err and "2 pairs ->" in err
    meta = meta_of(out)
    assert meta["checked"] is False and "nothing was checked" in meta["check_note"]


def test_the_cap_says_the_shortfall(tmp_path, capsys, monkeypatch):
    # At the cap of 1x the raw path's samples, 8 pairs of the older DAGDiff on the bucket
    # (about 1 in 40 passes) cannot all pass.
    monkeypatch.setattr(checked, "MAX_FACTOR", 1.0)
    out = tmp_path / "b.h5"
    argv = ["generate", "dagdiff", "--object", "bucket", "--n", "8", "--threads", "1"]
    argv += ["--ckpt", str(OLDER_DAGDIFF)]
    assert main([*argv, "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    meta = meta_of(out)
    assert meta["sampled"] == 8 and meta["pairs_made"] < 8
    assert meta["check_short"].startswith(f"only {meta['pairs_made']} of 8 pairs passed")
    assert meta["pairs_short"] == meta["check_short"]
    assert f"drake-grasp: generate: {meta['check_short']}" in err
    with h5py.File(out) as f:
        assert len(f["grasps/grasps"]) == meta["pairs_made"]


def test_rounds_start_at_the_factor_grow_by_the_pass_rate_and_stop_at_the_cap():
    assert next_round(10, 10, 0, 0) == 40  # START_FACTOR
    assert next_round(10, 10, 40, 0) == 40  # nothing passed: double
    assert next_round(10, 10, 40, 5) == 50  # 1.25 x the 40 the pass rate asks for
    assert next_round(10, 10, 120, 5) == 40  # what is left under the 16x cap
    assert next_round(10, 10, 160, 5) == 0  # the cap
    assert next_round(10, 10, 40, 10) == 0  # done
    # A pool for the ranking: the first round at least ``first``, the cap at least as high.
    assert next_round(10, 10, 0, 0, first=300) == 300
    assert next_round(10, 10, 0, 0, first=20) == 40
    assert next_round(10, 10, 300, 5, first=300) == 0
    assert next_round(10, 10, 150, 5, first=300) == 150


def test_raw_flag_parses():
    base = ["generate", "cgdf", "--object", "bar", "--n", "2", "--out", "g.h5"]
    assert build_parser(base).parse_args(base).raw is False
    assert build_parser(base).parse_args([*base, "--raw"]).raw is True
    with pytest.raises(SystemExit):
        build_parser(base).parse_args([*base, "--raw=1"])


def test_cgdf_with_an_energy_quantile_runs_n_over_q_chains_and_keeps_the_n_lowest(tmp_path):
    # As DAGDiff's pairs: n asked is n written, from ceil(n / q) chains (the shipped checkpoint
    # under a copy of its config with q = 0.25 and a short schedule).
    from learning.training.checkpoints import read_checkpoint, save_checkpoint

    state = read_checkpoint(shipped_checkpoint("cgdf"))
    state["config"]["sampler"] |= {"energy_quantile": 0.25, "steps": 4, "fit_steps": 2}
    ckpt = save_checkpoint(tmp_path / "q.pt", state)
    n, seed = 5, 2
    result = generate_cgdf(ckpt, object="bar", n=n, seed=seed, raw=True)
    model, config, _ = load_checkpoint(ckpt, learner="cgdf")
    cloud = object_cloud(dg.load_object("bar"), config.data.num_points, seed)
    X, energy = sample_grasps(model, cloud, 20, config=config, seed=seed)
    lowest = np.sort(np.argsort(energy, kind="stable")[:n])
    assert len(result.singles) == n
    np.testing.assert_array_equal(result.singles, X[lowest])
    np.testing.assert_array_equal(result.energy, energy[lowest])


def short_dagdiff(path: Path, **sampler) -> Path:
    """The shipped DAGDiff under a copy of its config with a short schedule, no minimum pool
    for the checked path, and ``sampler``."""
    short = {"steps": 3, "fit_steps": 1, "refine_steps": 2, "checked_chains": 0}
    return dagdiff_copy(path, **short | sampler)


def test_dagdiff_raw_and_checked_paths_filter_at_their_own_quantiles(tmp_path):
    # Raw q = 0.25 (one candidate a pair) and checked q = 0.5: raw runs ceil(4 / 0.25) = 16
    # chains; checked, START_FACTOR x ceil(4 / 0.5) = 32 in its first round, its factor in
    # units of 8.
    ckpt = short_dagdiff(
        tmp_path / "q.pt", energy_quantile=0.25, checked_quantile=0.5, raw_candidates=1.0
    )
    raw = generate_dagdiff(ckpt, object="bar", n=4, seed=0, raw=True, out=tmp_path / "r.h5")
    assert len(raw.pairs) == 4 and meta_of(tmp_path / "r.h5")["sampled"] == 16
    assert meta_of(tmp_path / "r.h5")["ranked_by"] == "fc_head"
    generate_dagdiff(ckpt, object="bar", n=4, seed=0, out=tmp_path / "c.h5")
    meta = meta_of(tmp_path / "c.h5")
    assert meta["sampled"] >= checked.START_FACTOR * 8
    assert meta["check"]["factor"] == meta["sampled"] / 8
    # sampler.checked_chains: a first round of at least that many, whatever n.
    pool = short_dagdiff(
        tmp_path / "p.pt", energy_quantile=0.25, checked_quantile=0.5, checked_chains=48
    )
    generate_dagdiff(pool, object="bar", n=4, seed=0, out=tmp_path / "p.h5")
    assert meta_of(tmp_path / "p.h5")["sampled"] >= 48
    assert meta["sampler"]["checked_quantile"] == 0.5


def test_dagdiff_raw_candidates_are_ranked_by_the_fc_head(tmp_path):
    # No energy filter (q = 1) and 2 candidates a pair: 8 chains for 4 pairs, the 4 whose
    # FC logit at the final phase is highest written, best first; the chains rebuilt here
    # with the same seed and chunk.
    from learning.dagdiff.generate import default_guidance, sample_chains
    from learning.generation.chunks import DEFAULT_CHUNK

    ckpt = short_dagdiff(tmp_path / "c2.pt", energy_quantile=1.0, raw_candidates=2.0)
    result = generate_dagdiff(ckpt, object="bar", n=4, seed=5, raw=True, out=tmp_path / "r.h5")
    assert meta_of(tmp_path / "r.h5")["sampled"] == 8 and len(result.pairs) == 4

    model, config, _ = load_checkpoint(ckpt, learner="dagdiff")
    cloud = object_cloud(dg.load_object("bar"), config.data.num_points, 5)
    specs = [dg.load_gripper(g) for g in result.grippers]
    fc, collision = default_guidance(model, config)
    assert (fc, collision) == (result.fc_guidance, result.collision_guidance)
    X, _ = sample_chains(
        model,
        cloud,
        8,
        config=config,
        seed=5,
        fc=fc,
        collision=collision,
        grippers=specs,
        chunk=DEFAULT_CHUNK,
        progress=False,
    )
    with torch.no_grad():
        context = model.encode(torch.as_tensor(cloud, dtype=torch.float32)[None])
        t = torch.full((1, 8), FINAL_PHASE)
        logits = model.fc_logit(context, torch.as_tensor(X, dtype=torch.float32)[None], t)[0]
    best = np.argsort(-logits.numpy(), kind="stable")[:4]
    assert len(set(best.tolist())) == 4 and logits.std() > 0
    np.testing.assert_allclose(result.pairs, X[best], atol=1e-12)
