"""analysis/dagdiff_sampler_steps.py's scaled schedules."""

from __future__ import annotations

import pytest

from learning.dagdiff.config import preset_config
from learning.dagdiff.sampler import guidance_schedule


@pytest.fixture(scope="module")
def steps(analysis_script):
    return analysis_script("dagdiff_sampler_steps")


def test_a_scaled_schedule_moves_as_far_in_fewer_steps(steps):
    config = preset_config("small")
    same, label = steps.scaled(config, 1.0, 1.0, 1.0)
    assert same == config and label == "60_8_30"
    half, label = steps.scaled(config, 0.5, 0.5, 0.5)
    assert label == "30_4_15"
    full = guidance_schedule(config.sampler, config.diffusion)
    short = guidance_schedule(half.sampler, half.diffusion)
    assert len(short) == 49 and len(full) == 98

    def moved(schedule, stage):
        """Summed drift multipliers (refinement: of its energy and collision terms) and noise
        variance of one stage."""
        chosen = [s for s in schedule if s.stage == stage]
        drift = sum(s.step * (s.energy_weight + s.collision_weight) for s in chosen)
        return drift, sum(s.noise**2 for s in chosen)

    for stage, tolerance in (("anneal", 0.1), ("fit", 1e-9), ("refine", 0.1)):
        # Each stage's summed drift and noise variance are the full schedule's (annealing and
        # refinement to their sums' discretisation: half the steps, each twice as large).
        for a, b in zip(moved(short, stage), moved(full, stage), strict=True):
            assert a == pytest.approx(b, rel=tolerance)
