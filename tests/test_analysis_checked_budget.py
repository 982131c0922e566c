"""analysis/dagdiff_checked_budget.py's replay of generate's checked rounds on fixed chains."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learning.generation.checked import MAX_FACTOR, START_FACTOR


@pytest.fixture(scope="module")
def budget(analysis_script):
    return analysis_script("dagdiff_checked_budget")


def chains(count: int, passed, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "energy": rng.normal(size=count),
        "demoted": np.zeros(count, bool),
        "passed": np.asarray(passed, bool),
        "logit": rng.normal(size=count),
        "fce": rng.random(count) < 0.5,
        "gsr": rng.random(count) < 0.5,
    }


def test_one_round_writes_the_n_the_fc_head_ranks_highest_of_those_kept(budget):
    pool = chains(64, np.arange(64) % 2 == 0)
    fc, held, written = budget.one_round(pool, 5, 32, 1.0, "fc_head")
    passing = np.flatnonzero(pool["passed"][:32])
    top = passing[np.argsort(-pool["logit"][passing])][:5]
    assert (fc, held, written) == (pool["fce"][top].sum(), pool["gsr"][top].sum(), 5)
    # The energy filter keeps the quarter of the 32, of which only the passing ones count.
    kept = budget.kept(pool, 0, 32, 0.25)
    assert len(kept) <= 8 and pool["passed"][kept].all()
    assert (pool["energy"][kept] <= np.quantile(pool["energy"][:32], 0.25)).all()


def test_rounds_follow_generate_first_round_then_the_pass_rate_to_the_cap(budget):
    n = 4
    # Every chain passes: one first round of START_FACTOR ceil(n / q) chains.
    everything = chains(1024, np.ones(1024, bool))
    assert budget.rounds(everything, n, 1.0)[2:] == [n, math.ceil(START_FACTOR * n)]
    # Nothing passes: rounds double up to MAX_FACTOR times the base, then stop short.
    nothing = chains(1024, np.zeros(1024, bool))
    assert budget.rounds(nothing, n, 1.0) == [0, 0, 0, math.floor(MAX_FACTOR * n)]
    # One pass in the first round: the next round is sized from that pass rate.
    one = np.zeros(1024, bool)
    one[[3, 20, 21, 22]] = True
    fc, held, written, sampled = budget.rounds(chains(1024, one), n, 1.0)
    assert written == n and math.ceil(START_FACTOR * n) < sampled <= MAX_FACTOR * n
    # A checkpoint's sampler.checked_chains: a first round of that many, past the cap of n.
    assert budget.rounds(everything, n, 1.0, first=200)[2:] == [n, 200]
