"""Raw CGDF single grasps on held-out objects that close on the object without collision (issue 25).

The evaluator scores a single-arm file by GCR (and TG) only; issue 25's goal for CGDF is the
share of its raw singles whose gripper closes on the object with the open gripper clear of it,
the test ``generate``'s Drake check keeps singles by (``learning.generation.checked.DrakeCheck.
singles``: ``GraspScene.single_contacts`` found and not ``object_collision``). This
reads the single-grasp files ``analysis/cgdf_held_out.py`` wrote for Table 3.2 (``cgdf_unguided``:
sampled on the whole object; ``cgdf_guided``: part-guided on the first target region), as they
are, and prints the share per method and per object.

Usage: python analysis/cgdf_held_out_singles.py --files FILES [--pattern '*.h5']
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py

from drake_grasp.evaluation.sources import load_source
from learning.generation.checked import DrakeCheck

METHODS = ("cgdf_unguided", "cgdf_guided")


def closing_and_clear(path: Path) -> tuple[int, int]:
    """(closing and clear, singles) of one generated single-grasp file."""
    source = load_source(path)
    with h5py.File(path) as f:
        X_WG = f["singles/transforms"][()]
    good = DrakeCheck.of(source.obj, source.gripper_names).singles(X_WG, arm=0)
    return int(good.sum()), len(X_WG)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--files", required=True, type=Path, help="cgdf_held_out's --files")
    parser.add_argument("--pattern", default="*.h5", help="file names to read (glob)")
    args = parser.parse_args(argv)
    for method in METHODS:
        counts = {
            p.stem: closing_and_clear(p) for p in sorted((args.files / method).glob(args.pattern))
        }
        good = sum(c for c, _ in counts.values())
        total = sum(n for _, n in counts.values())
        share = 100 * good / max(total, 1)
        print(f"{method}: {good}/{total} = {share:.1f} % close on the object without collision")
        print("  " + "; ".join(f"{stem} {c}/{n}" for stem, (c, n) in counts.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
