"""Replays the settled stop on recorded lift episodes: which waits would change an outcome.

The evidence behind ``lift_simulator.SETTLE_WAIT``. Draws ``--pairs-per-object`` saved pairs
of each data set file in ``--dataset`` (seeded), runs each at the default 4 ms step with the
settled stop off (slips still stop once decided) and records every check's motion relative to
the grippers, then replays the stop rule of ``LiftSimulator._decided`` on the records for
several first-check times and windows. A "flip" is an episode the rule would have ended as held
whose outcome at its end is not held.

Usage: python benchmarks/settle_replay.py --dataset DIR [--pairs-per-object 16] [--seed 0]
       [--workers 2] [--records OUT.json]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import multiprocessing
from pathlib import Path

import numpy as np

from drake_grasp.simulation import LiftConfig, LiftSimulator
from drake_grasp.simulation.lift_simulator import SETTLE_MARGIN

# Seconds after the hold starts (1.3 s) at which the rule may first fire; negative ones fall
# in the lift's slow-down.
WAITS = (-0.4, -0.3, -0.2, 0.0, 0.05, 0.1, 0.2, 0.3, 0.4)
WINDOWS = (0.1, 0.2)


def record_episodes(task) -> list[dict]:
    """Runs a chunk of pairs without the settled stop; each check's (t, d, r, pads touching)."""
    body, grippers, X_WG = task
    config = dataclasses.replace(LiftConfig(), stop_when_settled=False)
    simulator = LiftSimulator(body, grippers, config)
    decided = simulator._decided
    records = []
    for pair in X_WG:
        history: list[tuple] = []

        def recording(checks, record_forces, history=history):
            history.append((*checks[-1], bool(simulator._pads_touching().all())))
            return decided(checks, record_forces)

        simulator._decided = recording
        outcome = simulator.run_episode(pair)
        records.append({"reason": outcome.reason, "end": outcome.end_time, "checks": history})
    return records


def first_settled_check(checks: list, config: LiftConfig, first: float, window: float):
    """The time at which the settled rule would end the episode, or None (the rule's terms)."""
    end = config.end_time
    for k, (t, d, r, touching) in enumerate(checks):
        if t < first - 1e-9 or end - t <= 1e-9:
            continue
        t0, d0, r0, _ = next((c for c in checks[: k + 1] if c[0] >= t - window - 1e-9), checks[0])
        span = max(t - t0, config.check_period)
        d_end = d + max((d - d0) / span, 0.0) * (end - t)
        r_end = r + max((r - r0) / span, 0.0) * (end - t)
        if (
            d_end < SETTLE_MARGIN * config.translation_tolerance
            and r_end < SETTLE_MARGIN * config.rotation_tolerance
            and touching
        ):
            return t
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", required=True, help="folder of data set files")
    parser.add_argument("--pairs-per-object", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--records", help="also write the recorded episodes as JSON")
    args = parser.parse_args()

    import drake_grasp as dg
    from drake_grasp.evaluation.sources import load_source
    from drake_grasp.scene.scene_builder import ObjectBody

    rng = np.random.default_rng(args.seed)
    tasks = []
    for path in sorted(Path(args.dataset).glob("*.h5")):
        source = load_source(path)
        X_WG = source.data.X_WG
        picks = np.sort(rng.choice(len(X_WG), min(args.pairs_per_object, len(X_WG)), False))
        scene = dg.GraspScene(source.obj, grippers=source.gripper_names)
        contacts = scene.contacts(X_WG[picks])
        free = X_WG[picks][~(contacts.object_collision.any(axis=1) | contacts.gripper_collision)]
        body = ObjectBody.of(source.obj)
        tasks += [(body, tuple(scene.grippers), free[i : i + 4]) for i in range(0, len(free), 4)]
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(args.workers, mp_context=context) as pool:
        records = [r for chunk in pool.map(record_episodes, tasks) for r in chunk]
    if args.records:
        Path(args.records).write_text(json.dumps(records))

    config = LiftConfig()
    simulated = sum(r["end"] for r in records)
    held = sum(r["reason"] == "held" for r in records)
    print(f"{len(records)} episodes, {held} held at their end, {simulated:.0f} s simulated")
    for wait in WAITS:
        for window in WINDOWS:
            stops, flips, saved = 0, 0, 0.0
            for record in records:
                t = first_settled_check(record["checks"], config, config.hold_start + wait, window)
                if t is not None and t < record["end"] - 1e-9:
                    stops += 1
                    saved += record["end"] - t
                    flips += record["reason"] != "held"
            print(
                f"wait {wait:+.2f} s (first check {config.hold_start + wait:.2f} s), window "
                f"{window:.1f} s: {stops} stops, {flips} flips, {simulated - saved:.0f} s simulated"
            )


if __name__ == "__main__":
    main()
