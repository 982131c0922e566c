"""The label's contact patches against the lift simulation's own contact surfaces.

For a seeded draw of each file's kept pairs, the fingers are closed on the weightless object as
a lift episode does (``LiftSimulator.closed_contacts``) and each pad's hydroelastic contact
surface is read: its area, area centroid and centre of pressure, in the object's frame. The
same pair's contact patches (``GraspScene.contact_patches``) are computed under each contact
model: the pressed patch (the default ``SceneConfig``) and fixed bands (``--bands``, m). Printed
per model: the median (5-95 %) distance from the label's contact point to the simulated centre
of pressure, from the patch's area centroid to the simulated surface's centroid, and the ratio
of the patch's area to the simulated one, over the pads that touch in both.

Usage: PYTHONPATH=. python analysis/contact_patches_vs_simulation.py DATA_DIR [--pairs 20]
           [--seed 0] [--bands 1e-4 1e-3] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.label_fidelity import (
    QUANTITIES,
    model_name,
    patches_against_simulation,
)
from drake_grasp.evaluation.measurements import data_set_files
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic


def compare_file(path: Path, *, pairs: int, seed: int, bands: list[float | None]) -> dict:
    """Per-pad rows [model][quantity] of one file's drawn kept pairs, and what was skipped."""
    source = load_source(path)
    index = np.sort(np.random.default_rng(seed).permutation(len(source.data))[:pairs])
    rows, skipped = patches_against_simulation(source, index, bands)
    return {"name": source.name, "pairs": len(index), "skipped": skipped, "rows": rows}


def summary(values: list[float], scale: float = 1.0) -> str:
    if not values:
        return "-"
    q = np.percentile(np.asarray(values) * scale, [50, 5, 95])
    return f"{q[0]:.3g} ({q[1]:.3g}-{q[2]:.3g})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data_dir", type=Path)
    parser.add_argument("--pairs", type=int, default=20, help="kept pairs drawn per file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--bands", type=float, nargs="*", default=[1.0e-4, 1.0e-3])
    parser.add_argument("--json", type=Path, default=None, help="write the per-pad rows here")
    args = parser.parse_args(argv)
    if args.pairs < 1:
        print(f"--pairs {args.pairs}: must be at least 1", file=sys.stderr)
        return 2
    try:
        files = data_set_files(args.data_dir)
    except (FileNotFoundError, ValueError) as error:
        print(f"{args.data_dir}: {error}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    bands: list[float | None] = [None, *args.bands]
    per_file = [compare_file(f, pairs=args.pairs, seed=args.seed, bands=bands) for f in files]
    pooled = {model_name(b): {q: [] for q in QUANTITIES} for b in bands}
    for result in per_file:
        for name, rows in result["rows"].items():
            for quantity, values in rows.items():
                pooled[name][quantity] += values
    pads = len(pooled["pressed"]["area_ratio"])
    print(
        f"{len(files)} files, {sum(r['pairs'] for r in per_file)} pairs drawn "
        f"({sum(r['skipped'] for r in per_file)} overlapping when open), {pads} pads touching; "
        "median (5-95 %):"
    )
    print(
        f"{'model':14s} {'point to sim. pressure centre, mm':>34s} "
        f"{'centroid to sim. centroid, mm':>30s} {'area / sim. area':>18s} "
        f"{'at rest: point to pressure centre, mm':>38s}"
    )
    for name, rows in pooled.items():
        print(
            f"{name:14s} {summary(rows['point_to_pressure'], 1e3):>34s} "
            f"{summary(rows['centroid'], 1e3):>30s} {summary(rows['area_ratio']):>18s} "
            f"{summary(rows['at_rest'], 1e3):>38s}"
        )
    print(f"{time.perf_counter() - start:.0f} s")
    if args.json is not None:
        write_text_atomic(args.json, json.dumps({"files": per_file, "pooled": pooled}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
