"""Why checked pairs fail the lift as ``empty_grasp``, and what centring them does (issue 25).

Reads DAGDiff pair files checked by Drake before ``generate`` centred its samples (made at commit
d137937, the command in ``analysis/checked_centring/README.md``) and lifts each pair twice (the
evaluator's GSR: "pass" where it holds): as written, and with each gripper centred on its
contacts (``GraspScene.centred``; a centred pair that the evaluator's query no longer passes
counts as ``not_graspable``). Beside each outcome it records how far the contacts lie off each
gripper's mid-plane before centring and how far inside the pads' fingertip edge they lie after it
(``learning.generation.checked.tip_depths``), from which ``TIP_MARGIN`` was chosen on training
objects. Writes ``OUT/centring.json`` and prints one line per object and the held share of the
centred pairs by tip margin.

Usage: python analysis/checked_centring.py --files FOLDER [--pattern '*.h5'] --out NAME
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.evaluation import evaluate_pairs, load_source
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder
from drake_grasp.scene import GraspScene
from drake_grasp.scene.grasp_scene import mid_plane_offsets
from learning.generation.checked import tip_depths

ROOT = Path(__file__).resolve().parents[1]

TIP_MARGINS_M = (0.0, 0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3, 3.0e-3)


def study(path: Path) -> dict:
    """One file's outcomes as written and centred, offsets and tip depths (m)."""
    source = load_source(path)
    with h5py.File(path) as f:
        X_WG = f["grasps/grasps"][()]
    scene = GraspScene(source.obj, tuple(source.gripper_names))
    before, centred = scene.contacts(X_WG), scene.centred(X_WG)
    contacts = scene.contacts(centred)
    arms = [(arm, scene.grippers[arm], slice(2 * arm, 2 * arm + 2)) for arm in (0, 1)]
    depths = np.concatenate(
        [tip_depths(g, centred[:, arm], contacts.points[:, k]) for arm, g, k in arms], axis=1
    )
    offsets = np.stack(
        [mid_plane_offsets(g, X_WG[:, arm], before.points[:, k]) for arm, g, k in arms], axis=1
    )
    as_written, lifted = (
        evaluate_pairs(scene, X, metrics=("gsr",), workers=1)[0].gsr_reason for X in (X_WG, centred)
    )
    lifted = np.where(contacts.graspable, lifted, "not_graspable")
    return {
        "object": path.stem,
        "as_written": as_written.tolist(),
        "centred": lifted.tolist(),
        "offset_mm": np.round(1e3 * offsets, 2).tolist(),
        "tip_depth_mm": np.round(1e3 * np.nanmin(depths, axis=1), 2).tolist(),
    }


def by_tip_margin(records: list[dict]) -> list[dict]:
    """Held share of the centred pairs kept at each tip margin, and what the margin cuts."""
    outcomes = [o for r in records for o in r["centred"]]
    depths = np.array([d for r in records for d in r["tip_depth_mm"]], float)
    rows = []
    for margin in TIP_MARGINS_M:
        keep = depths >= 1e3 * margin
        kept = [o for o, k in zip(outcomes, keep, strict=True) if k]
        cut = collections.Counter(o for o, k in zip(outcomes, keep, strict=True) if not k)
        held = sum(o == "pass" for o in kept)
        rows.append({"tip_margin_mm": 1e3 * margin, "kept": len(kept), "held": held, "cut": cut})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--files", required=True, type=Path, help="checked pair files' folder")
    parser.add_argument("--pattern", default="*.h5", help="file names to read (glob)")
    parser.add_argument("--out", default="checked_centring", help="folder under analysis/")
    args = parser.parse_args(argv)
    out = analysis_folder(args.out, ROOT)
    records = []
    for path in sorted(args.files.glob(args.pattern)):
        record = study(path)
        records.append(record)
        print(
            f"{record['object']}: as written {dict(collections.Counter(record['as_written']))}; "
            f"centred {dict(collections.Counter(record['centred']))}",
            flush=True,
        )
    for name in ("as_written", "centred"):
        counts = collections.Counter(o for r in records for o in r[name])
        print(f"{name}: held {counts['pass']}/{sum(counts.values())}; {dict(counts)}")
    tip_rows = by_tip_margin(records)
    for row in tip_rows:
        share = 100 * row["held"] / max(row["kept"], 1)
        print(
            f"tip margin {row['tip_margin_mm']:.1f} mm: held {row['held']}/{row['kept']} "
            f"= {share:.1f} %; cut {dict(row['cut'])}"
        )
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(
        out / "centring.json",
        json.dumps({"records": records, "by_tip_margin": tip_rows}, indent=1) + "\n",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
