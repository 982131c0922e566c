"""The cost of the object's tilt in the build's labelling: point contacts against the tilt label.

On library objects prepared as the build prepares them (its default sampling, pairing and
patches, with seed 0 for the sampling), ``label_pairs`` labels every candidate
pair three ways in one run, alternating, ``--repeats`` times:

* ``point``: point contacts at the pressed patches (``tilt=None``), the reference of issue 23's
  goal (the labelling at most 20 % slower than this);
* ``tilt``: the label of record (`physical` with the object's tilt): the batched pass proves the
  point-stable and the tilt-unstable pairs, the batched solver of the SOCP with the tilt
  (:mod:`drake_grasp.stability.tilt_batched_solver`) the pairs in between and, in the exact
  pass, the kept unstable pairs' optima; the MathematicalProgram reference the few it leaves;
* ``tilt_reference``: the same with every pair the batched pass leaves solved by the reference
  (``ForceClosureProgram(object_tilt=True)``, Clarabel), one at a time.

It prints each object's labelling seconds (all candidates, labels only) and exact seconds (the
kept pairs again with exact residuals) per way, medians over the repeats, the ratios tilt / point
and tilt_reference / tilt of those and of the whole labelling stage (with the kept pairs'
quality metrics), which path answered the tilt's pairs, and checks that the two ways that carry
the tilt write the same labels.

Usage: PYTHONPATH=. python benchmarks/bench_tilt_label.py [--objects tray bucket crate]
           [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import time

import numpy as np

from drake_grasp.grippers import load_gripper
from drake_grasp.objects import load_object
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline.jobs import BuildConfig
from drake_grasp.pipeline.labelling import label_pairs, singles_tilt
from drake_grasp.sampling import sample_single_grasps
from drake_grasp.scene import GraspScene
from drake_grasp.stability import resolve_physics
from drake_grasp.stability.tilt_batched_solver import TiltSolution

# The module, not the function `drake_grasp.stability.force_closure` that shadows its name.
force_closure_module = importlib.import_module("drake_grasp.stability.force_closure")

WAYS = ("point", "tilt", "tilt_reference")
# The build's labelling stage: labels of every candidate, the kept pairs' exact residuals, their
# quality metrics (the same for every way: the metrics do not read the tilt).
STAGES = ("labelling", "exact", "qualities")


def prepare(name: str, config: BuildConfig) -> dict:
    """One object's singles, candidate pairs and patches, as the build makes them (seed 0)."""
    obj = load_object(name, seed=0)
    grippers = tuple(load_gripper(g) for g in config.grippers)
    scene = GraspScene(obj, grippers, config=config.scene)
    singles = sample_single_grasps(scene, arm=0, config=config.sampling, seed=0)
    pairs = candidate_pairs(
        singles.X_WG, singles.X_WG, grippers, same_set=True, config=config.pairing
    )
    return {
        "obj": obj,
        "grippers": grippers,
        "singles": singles,
        "index": pairs.index,
        "tilt": singles_tilt(scene, singles, singles),
        "physics": resolve_physics(obj, config.labels.preset, grippers=grippers),
    }


def _certifies_none(G, w_ext, tilt, **kwargs) -> TiltSolution:
    """A batched tilt solver that certifies no pair: every one goes to the reference."""
    return TiltSolution.uncertified(len(G))


def label(prepared: dict, way: str, config: BuildConfig):
    """(labelled pairs, timings) of one way."""
    solver = force_closure_module.solve_tilt_batched
    if way == "tilt_reference":
        force_closure_module.solve_tilt_batched = _certifies_none
    timings: dict[str, float] = {}
    try:
        labelled = label_pairs(
            prepared["singles"],
            prepared["singles"],
            prepared["index"],
            prepared["obj"],
            prepared["grippers"],
            config=config.labels,
            physics=prepared["physics"],
            timings=timings,
            tilt=None if way == "point" else prepared["tilt"],
        )
    finally:
        force_closure_module.solve_tilt_batched = solver
    return labelled, timings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", nargs="+", default=["tray", "bucket", "crate"])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    config = BuildConfig()
    print(f"{'object':8s} {'pairs':>7s} " + " ".join(f"{w + ' (s)':>22s}" for w in WAYS))
    totals = {way: [] for way in WAYS}
    for name in args.objects:
        start = time.perf_counter()
        prepared = prepare(name, config)
        prep = time.perf_counter() - start
        seconds = {way: {stage: [] for stage in STAGES} for way in WAYS}
        kept = {}
        for _ in range(args.repeats):
            for way in WAYS:
                labelled, timings = label(prepared, way, config)
                for stage in STAGES:
                    seconds[way][stage].append(timings.get(stage, 0.0))
                kept[way] = labelled
        for way in WAYS[2:]:
            for field in ("index", "stable"):
                a, b = getattr(kept["tilt"], field), getattr(kept[way], field)
                if not np.array_equal(a, b):
                    raise AssertionError(f"{name}: {way} wrote other {field} than tilt")
        medians = {
            way: {stage: statistics.median(v) for stage, v in stages.items()}
            for way, stages in seconds.items()
        }
        for way in WAYS:
            totals[way].append(medians[way])
        cells = " ".join(
            f"{medians[w]['labelling']:10.2f} + {medians[w]['exact']:5.2f} exact" for w in WAYS
        )
        print(f"{name:8s} {len(prepared['index']):7d} {cells}   (prepared in {prep:.1f} s)")
        print(f"         tilt's pairs answered by: {kept['tilt'].method_counts}")
        print(f"         tilt_reference's:         {kept['tilt_reference'].method_counts}")
    for stages in (("labelling",), ("exact",), ("labelling", "exact"), STAGES):
        total = {way: sum(m[s] for m in totals[way] for s in stages) for way in WAYS}
        print(
            f"{' + '.join(stages)}: point {total['point']:.2f} s, tilt {total['tilt']:.2f} s, "
            f"tilt_reference {total['tilt_reference']:.2f} s; tilt / point "
            f"{total['tilt'] / total['point']:.2f}, tilt_reference / tilt "
            f"{total['tilt_reference'] / total['tilt']:.2f}"
        )


if __name__ == "__main__":
    main()
