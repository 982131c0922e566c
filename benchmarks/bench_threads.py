"""Torch CPU threads: training speed with torch's default count, the run default, and one.

For each preset (``tiny`` and ``small``) one CGDF training step (encoder, 30 query points per
grasp, the denoising loss's double backward, the SDF loss, Adam; ``bench_learning``'s synthetic
batch of the preset's size) is timed with three thread counts in one process:

- torch's default (one per physical core: the reference, what a run got before
  ``learning.training.threads``);
- the run default, ``learning.training.threads.default_threads()`` (the cores less the 1-minute load
  average, split over the processes, at least 1), taken at the start of the benchmark;
- one thread.

Repeats are interleaved (each repeat times every count once, the order rotating), so a change
of the machine's load during the run falls on all of them alike; the figures are medians over
the repeats, and the ratios are against torch's default within this run. The load average is
printed at the start and the end: on a shared machine the result depends on it (which is the
point of the default).

Usage: python benchmarks/bench_threads.py [--presets tiny small] [--repeats 3] [--steps 1]
       [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import torch
from bench_learning import synthetic_batch

import drake_grasp as dg
from learning.cgdf.config import preset_config
from learning.cgdf.model import CGDF, gripper_query_points
from learning.cgdf.spec import step_losses
from learning.training.threads import TORCH_DEFAULT_THREADS, default_threads


def training_step(name: str):
    """A function running one CGDF training step of the preset (on the CPU)."""
    config = preset_config(name)
    gripper = dg.load_gripper("panda_hand")
    torch.manual_seed(0)
    model = CGDF(config.model, gripper_query_points(gripper, config.model.query_points))
    optimiser = torch.optim.Adam(model.parameters(), lr=config.train.lr)
    batch = synthetic_batch(config, torch.device("cpu"), torch.Generator().manual_seed(0))

    def step() -> None:
        total, _, _ = step_losses(model, batch, config)
        optimiser.zero_grad(set_to_none=True)
        total.backward()
        optimiser.step()

    return step


def time_counts(step, counts: dict[str, int], *, repeats: int, steps: int) -> dict[str, list]:
    """Seconds per step of every labelled thread count, one value per repeat (interleaved)."""
    seconds: dict[str, list] = {label: [] for label in counts}
    labels = list(counts)
    for repeat in range(repeats):
        order = labels[repeat % len(labels) :] + labels[: repeat % len(labels)]
        for label in order:
            torch.set_num_threads(counts[label])
            step()  # warm-up: the thread pool resized, caches refilled
            start = time.perf_counter()
            for _ in range(steps):
                step()
            seconds[label].append((time.perf_counter() - start) / steps)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "small"])
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repeats")
    parser.add_argument("--steps", type=int, default=1, help="timed steps per repeat and count")
    parser.add_argument("--json", help="write the results as JSON here")
    args = parser.parse_args()
    start_load = os.getloadavg()
    counts = {"torch default": TORCH_DEFAULT_THREADS, "run default": default_threads(), "one": 1}
    print(
        f"{platform.machine()} CPU, {os.cpu_count()} logical cores, torch {torch.__version__}; "
        f"load average {start_load[0]:.2f} (1 min) at the start"
    )
    print(
        "threads: "
        + ", ".join(f"{label} {count}" for label, count in counts.items())
        + (" (OMP_NUM_THREADS is set)" if os.environ.get("OMP_NUM_THREADS") else "")
    )
    rows = []
    for name in args.presets:
        seconds = time_counts(training_step(name), counts, repeats=args.repeats, steps=args.steps)
        medians = {label: statistics.median(values) for label, values in seconds.items()}
        rows.append({"preset": name, "seconds_per_step": medians, "all_seconds": seconds})
    end_load = os.getloadavg()[0]
    print(f"{'preset':8} " + " ".join(f"{label + ' (ms/step)':>24}" for label in counts))
    for row in rows:
        medians = row["seconds_per_step"]
        print(
            f"{row['preset']:8} " + " ".join(f"{1e3 * medians[label]:>24.1f}" for label in counts)
        )
    reference = "torch default"
    for row in rows:
        medians = row["seconds_per_step"]
        ratios = ", ".join(
            f"{label} {medians[reference] / medians[label]:.2f}x"
            for label in counts
            if label != reference
        )
        print(f"{row['preset']}: speed vs torch's default ({counts[reference]} threads): {ratios}")
    print(f"load average {end_load:.2f} (1 min) at the end; medians of {args.repeats} repeats")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(
                {"counts": counts, "load": [start_load[0], end_load], "rows": rows},
                handle,
                indent=2,
            )


if __name__ == "__main__":
    main()
