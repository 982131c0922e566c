"""Which length scale makes the robust margin predict a held lift best (issue 23, item 6).

The robust margin (``drake_grasp.stability.robust_margin``) puts forces (N) and moments (N m)
on one scale through a length l: a unit moment direction is a moment of l N m per newton of
margin. For the lifted kept pairs of a lift experiment (the cached measurements: which pairs,
held or not) the margin is solved again from the data set files' stored contacts, with the
files' own physics, at each candidate l:

* fixed lengths from 1 m (the margin before issue 23) down to 1 cm;
* the object's bounding radius about its centre of mass (max |p_WV - p_WCm| over the mesh's
  vertices);
* the object's radius of gyration about its centre of mass, sqrt(tr(I) / (2 m)) (a moment of
  rho l then turns the object as fast as a force rho at that radius moves it);
* the grasp span: the RMS distance of the pair's four contacts from the centre of mass;
* the finger span: half the mean distance between each gripper's two contacts.

Reported per candidate: the ROC AUC for a held lift (Hanley-McNeil 95 %) over the lifted kept
pairs and over those labelled stable, on the objects' two halves (sorted names, alternate
ones: the choice is made on half A and read on half B) and pooled. Margins are 0 for pairs
the label rejects (as the build stores them), so the AUC over all pairs also holds the label.

Usage: PYTHONPATH=. python analysis/margin_length_scale.py DATA_DIR CACHE_DIR [CACHE_DIR ...]
       [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.measurements import ObjectMeasurements
from drake_grasp.evaluation.metrics import INVALID_POSE
from drake_grasp.evaluation.sources import load_source
from drake_grasp.evaluation.summaries import AucEstimate
from drake_grasp.files import write_text_atomic
from drake_grasp.grippers import load_gripper
from drake_grasp.reporting.command_lines import command_line
from drake_grasp.reporting.report_content import auc_text
from drake_grasp.stability.presets import resolve_physics
from drake_grasp.stability.robust_margin import robust_margin

CANDIDATES = (
    "1 m",
    "0.3 m",
    "0.1 m",
    "0.05 m",
    "0.03 m",
    "0.01 m",
    "object radius",
    "radius of gyration",
    "grasp span",
    "finger span",
)


def gyration_radius(obj) -> float:
    """sqrt(tr(I_Cm) / (2 m)), m: the RMS distance of the object's mass from its centre."""
    return float(np.sqrt(np.trace(np.asarray(obj.inertia)) / (2.0 * obj.mass)))


def _scales(candidate: str, obj, p_WC: np.ndarray) -> np.ndarray:
    """(N,) length scales, m, of the candidate for pairs with contacts p_WC (N, 4, 3)."""
    n = len(p_WC)
    if candidate.endswith(" m"):
        return np.full(n, float(candidate[:-2]))
    if candidate == "object radius":
        p_CmV = np.asarray(obj.mesh.vertices) - obj.com
        return np.full(n, np.max(np.linalg.norm(p_CmV, axis=1)))
    if candidate == "radius of gyration":
        return np.full(n, gyration_radius(obj))
    if candidate == "grasp span":
        return np.sqrt(np.mean(np.sum((p_WC - obj.com) ** 2, axis=-1), axis=-1))
    if candidate == "finger span":
        jaw = np.linalg.norm(p_WC[:, [0, 2]] - p_WC[:, [1, 3]], axis=-1)
        return 0.5 * jaw.mean(axis=1)
    raise ValueError(candidate)


def object_margins(record: ObjectMeasurements, data_dir: Path) -> dict:
    """The lifted kept pairs of one record with their margins at each candidate scale."""
    source = load_source(data_dir / Path(record.file).name)
    data, obj = source.data, source.obj
    grippers = [load_gripper(name) for name in source.gripper_names]
    physics = resolve_physics(obj, source.preset, grippers=grippers)
    index = record.sim_index
    p, n = data.contact_points[index], data.contact_normals[index]
    stable = record.sim_label
    margins = {}
    for candidate in CANDIDATES:
        scales = _scales(candidate, obj, p)
        value = np.zeros(len(index))
        for k in np.flatnonzero(stable):
            value[k] = robust_margin(p[k], n[k], obj, physics=physics, length_scale=scales[k])
        margins[candidate] = value
    stored = record.sim_qualities.get("robust_margin")
    return {
        "name": record.name,
        "held": record.sim_gsr,
        "stable": stable,
        "valid": record.sim_reason != INVALID_POSE,
        "margins": margins,
        "stored": stored,
        "radius": gyration_radius(obj),
    }


def stored_margins_line(check: dict[str, list[float]]) -> str:
    """Which candidate scale the files' stored margins were solved at, and how closely."""
    largest = {c: max(v) for c, v in check.items() if v}
    if not largest:
        return "The files store no robust margins to compare with."
    best = min(largest, key=largest.get)
    return (
        f"The margins the files store are those solved here at the {best} scale: largest "
        f"difference {largest[best]:.2e} N (the next closest scale: "
        f"{sorted(largest.values())[1] if len(largest) > 1 else float('nan'):.2e} N)."
    )


def _auc(parts: list[dict], candidate: str, *, stable_only: bool) -> AucEstimate:
    scores = np.concatenate([p["margins"][candidate] for p in parts])
    held = np.concatenate([p["held"] for p in parts])
    keep = np.concatenate([p["valid"] for p in parts])
    if stable_only:
        keep &= np.concatenate([p["stable"] for p in parts])
    return AucEstimate.of(candidate, scores[keep], held[keep])


def section(name: str, parts: list[dict]) -> list[str]:
    names = sorted(p["name"] for p in parts)
    halves = {"A": names[0::2], "B": names[1::2], "all": names}
    lines = [f"## {name}", ""]
    lines += [f"Half A: {', '.join(halves['A'])}.", f"Half B: {', '.join(halves['B'])}.", ""]
    for stable_only in (False, True):
        what = "lifted pairs labelled stable" if stable_only else "lifted kept pairs"
        lines += [f"AUC for a held lift, {what}:", ""]
        lines += ["| length scale | half A | half B | all |", "|:---|---:|---:|---:|"]
        for candidate in CANDIDATES:
            cells = []
            for half in ("A", "B", "all"):
                chosen = [p for p in parts if p["name"] in halves[half]]
                cells.append(auc_text(_auc(chosen, candidate, stable_only=stable_only).to_dict()))
            lines.append(f"| {candidate} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data_dir", type=Path, help="the data set files the records measured")
    parser.add_argument("caches", type=Path, nargs="+", help="folders of cached measurements")
    parser.add_argument("--out", type=Path, default=None, help="write the tables here (.md)")
    args = parser.parse_args(argv)
    for folder in [args.data_dir, *args.caches]:
        if not folder.is_dir():
            print(f"error: '{folder}' is not a folder", file=sys.stderr)
            return 2
    start = time.perf_counter()
    command = command_line(
        "PYTHONPATH=. python analysis/margin_length_scale.py",
        sys.argv[1:] if argv is None else argv,
        root=Path(__file__).resolve().parent.parent,
        described={"DATA": "the data set folder the cached measurements were made of"},
    )
    lines = ["# The robust margin's length scale against the lift", ""]
    # The largest difference, per candidate, between the margins solved here and those the files
    # store: the stored ones are those of the scale the files were built with.
    check = {candidate: [] for candidate in CANDIDATES}
    for cache in args.caches:
        parts = []
        for path in sorted(cache.glob("*.json")):
            record = ObjectMeasurements.from_json(json.loads(path.read_text()))
            parts.append(object_margins(record, args.data_dir))
            stored = parts[-1]["stored"]
            if stored is not None:
                for candidate, values in parts[-1]["margins"].items():
                    check[candidate].append(np.max(np.abs(values - stored), initial=0.0))
            print(f"{cache}: {record.name}", file=sys.stderr)
        lines += section(str(cache), parts)
    radii = ", ".join(f"{p['name']} {p['radius']:.3f}" for p in parts)
    lines += [
        f"Radii of gyration, m: {radii}.",
        "",
        stored_margins_line(check),
        "",
        f"Command: `{command.text}` ({time.perf_counter() - start:.0f} s). "
        + command.variables_line(),
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
