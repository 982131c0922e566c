"""The cost of the object's tilt in the build's labelling: point contacts against the tilt label.

On library objects prepared as the build prepares them (its default sampling, pairing and
patches, with seed 0 for the sampling), ``label_pairs`` labels every candidate
pair three ways in one run, alternating, ``--repeats`` times:

* ``point``: point contacts at the pressed patches (``tilt=None``), the reference of issue 23's
  goal (the labelling at most 20 % slower than this);
* ``tilt``: the label of record (`physical` with the object's tilt): the batched pass proves the
  point-stable and the tilt-unstable pairs, the batched primal certificate
  (:mod:`drake_grasp.stability.tilt_certificate`) the pairs stable only with the tilt, the
  MathematicalProgram reference the rest;
* ``tilt_reference``: the same without the primal certificate (``ROTATION_FACTORS = ()``), every
  pair the batched pass leaves solved by the reference, as the label was solved before it.

It prints each object's labelling seconds (all candidates, labels only) and exact seconds (the
kept pairs again with exact residuals) per way, medians over the repeats, the ratios tilt / point
and tilt_reference / tilt, which path answered the tilt's pairs, and checks that the three ways
that carry the tilt write the same labels.

Usage: PYTHONPATH=. python benchmarks/bench_tilt_label.py [--objects tray bucket crate]
           [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import drake_grasp.stability.tilt_certificate as tilt_certificate
from drake_grasp.grippers import load_gripper
from drake_grasp.objects import load_object
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline.jobs import BuildConfig
from drake_grasp.pipeline.labelling import label_pairs, singles_tilt
from drake_grasp.sampling import sample_single_grasps
from drake_grasp.scene import GraspScene
from drake_grasp.stability import resolve_physics

WAYS = ("point", "tilt", "tilt_reference")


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


def label(prepared: dict, way: str, config: BuildConfig):
    """(labelled pairs, timings) of one way."""
    factors = tilt_certificate.ROTATION_FACTORS
    if way == "tilt_reference":
        tilt_certificate.ROTATION_FACTORS = ()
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
        tilt_certificate.ROTATION_FACTORS = factors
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
        seconds = {way: {"labelling": [], "exact": []} for way in WAYS}
        kept = {}
        for _ in range(args.repeats):
            for way in WAYS:
                labelled, timings = label(prepared, way, config)
                for stage in ("labelling", "exact"):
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
        print(f"         without the certificate:  {kept['tilt_reference'].method_counts}")
    for stage in ("labelling", "exact"):
        total = {way: sum(m[stage] for m in totals[way]) for way in WAYS}
        print(
            f"{stage:9s}: point {total['point']:.2f} s, tilt {total['tilt']:.2f} s, "
            f"tilt_reference {total['tilt_reference']:.2f} s; tilt / point "
            f"{total['tilt'] / total['point']:.2f}, tilt_reference / tilt "
            f"{total['tilt_reference'] / total['tilt']:.2f}"
        )


if __name__ == "__main__":
    main()
