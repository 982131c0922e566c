"""The fit gate of the generative learners on their own training objects (issue 25, item 1).

For each learner asked, ``learning.fit_gate.fit_gate`` over its checkpoints (a run's periodic
snapshots given with ``--ckpt``, or the shipped ``small`` one) on the library objects of
``--data``: closing-and-clear single grasps of the learner's own samples (DAGDiff: pair GCR and
the singles of its pairs), judged by ``GraspScene.contacts``, and the per-t denoising loss
against a zero score. Each learner's record goes to ``--out/fit_gate_LEARNER.json`` (with the
command and its wall time); the page ``README.md`` and the plot ``fit_gate.png`` are rebuilt
from every record in the folder, so learners measured by separate commands share one page, and
the page's hand-written ``## Notes`` section is kept.

Usage:
    python analysis/fit_gate.py --data DATA --learners cgdf dagdiff --out fit_gate
    python analysis/fit_gate.py --data DATA --learners cgdf --ckpt RUN/step_*.pt --out DIR
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.evaluation.report import json_text
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line, shown_path
from drake_grasp.reporting.plot_helpers import new_figure, rate_label, save_figure
from learning.fit_gate import MAX_PAIR_GCR, MIN_SHARE, WINDOW, fit_gate, gate_objects
from learning.registry import learner_spec, shipped_checkpoint

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = "python analysis/fit_gate.py"
NOTES = "\n## Notes\n"


def _number(value) -> float:
    """A record's number (strict JSON stores NaN as null) as a float."""
    return np.nan if value is None else float(value)


def _percent(count: int, total: int) -> str:
    return f"{100 * count / total:.1f} % ({count}/{total})" if total else "n/a"


def _rate(scores: list[dict], count: str, total: str, label=_percent) -> str:
    """A count over a total, summed over the objects' scores ("n/a" without any)."""
    return label(sum(s[count] for s in scores), sum(s[total] for s in scores))


def _name(record: dict) -> str:
    return learner_spec(record["learner"]).display_name


def _band_label(band: dict) -> str:
    if band["t_low"] is None:
        return "training t"
    return f"{band['t_low']:g} <= t < {band['t_high']:g}"


def checkpoint_table(records: list[dict]) -> str:
    """The page's table: one row per learner and checkpoint."""
    first = next((c["bands"] for r in records for c in r["checkpoints"] if c["bands"]), [])
    bands = [_band_label(b) for b in first]
    head = ["learner", "checkpoint", "steps", "training min", "closing-and-clear singles [95 %]"]
    head += ["pair GCR [95 %]", "per object (closing-and-clear)"]
    head += ["lowest-energy quarter: singles", "lowest-energy quarter: pair GCR"]
    head += [f"loss ratio, {b}" for b in bands]
    head += ["meets gate"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for record in records:
        for fit in record["checkpoints"]:
            scores = fit["scores"]
            objects = ", ".join(
                f"{s['object']} {s['closing_clear']}/{s['singles']}" for s in scores
            )
            ratios = [f"{b['ratio']:.3f}" for b in fit["bands"] or []] or ["n/a"] * len(bands)
            row = [
                _name(record),
                f"`{fit['checkpoint']}`",
                str(fit["step"]),
                f"{fit['seconds'] / 60:.1f}",
                _rate(scores, "closing_clear", "singles", rate_label),
                _rate(scores, "pairs_colliding", "pairs", rate_label),
                objects,
                _rate(scores, "quarter_closing_clear", "quarter_singles"),
                _rate(scores, "quarter_pairs_colliding", "quarter_pairs"),
                *ratios,
                "yes" if fit["passes"] else "no",
            ]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def loss_table(records: list[dict]) -> str:
    """Model and zero-score denoising losses per band of each learner's last checkpoint."""
    lines = ["| learner | t | model loss | zero-score loss | ratio | examples |", "|---" * 6 + "|"]
    for record in records:
        for band in record["checkpoints"][-1]["bands"] or []:
            lines.append(
                f"| {_name(record)} | {_band_label(band)} | {band['model']:.3f} | "
                f"{band['zero']:.3f} | {band['ratio']:.3f} | {band['examples']} |"
            )
    return "\n".join(lines)


def verdict(record: dict) -> str:
    """One line: the learner, the gate's rule, the checkpoints it was judged over."""
    held = record["window_held"]
    rule = (
        f"pair GCR <= {100 * MAX_PAIR_GCR:.0f} %"
        if record["kind"] == "dual-arm"
        else f">= {100 * MIN_SHARE:.0f} % closing-and-clear singles"
    )
    outcome = "passes" if record["passed"] else "fails"
    window = f"over its last {held} checkpoint{'s' * (held != 1)}"
    if held < WINDOW:
        standing = "it stands" if held == 1 else "they stand"
        window += f" (the run gave {held}: {standing} for the last {WINDOW})"
    return f"- **{_name(record)} {outcome}** the gate ({rule}) {window}."


def plot(records: list[dict], path: Path) -> None:
    """Gate metric and loss ratios against training time, one colour per learner."""
    fig = new_figure(11, 4)
    share_ax, ratio_ax = fig.subplots(1, 2)
    markers = "osD^v"
    for k, record in enumerate(records):
        colour, name = f"C{k}", _name(record)
        fits = record["checkpoints"]
        minutes = [c["seconds"] / 60 for c in fits]
        share = [_number(c["share"]) for c in fits]
        share_ax.plot(minutes, share, "o-", color=colour, label=f"{name}: closing-and-clear")
        if record["kind"] == "dual-arm":
            gcr = [_number(c["pair_gcr"]) for c in fits]
            share_ax.plot(minutes, gcr, "s--", color=colour, label=f"{name}: pair GCR")
        for j, band in enumerate(fits[0]["bands"] or []):
            ratios = [_number(c["bands"][j]["ratio"]) for c in fits]
            marker = markers[j % len(markers)]
            label = f"{name}: {_band_label(band)}"
            ratio_ax.plot(minutes, ratios, marker=marker, color=colour, label=label)
    share_ax.axhline(MIN_SHARE, color="0.4", lw=0.8, ls=":", label="gate: singles at least")
    if any(record["kind"] == "dual-arm" for record in records):
        share_ax.axhline(MAX_PAIR_GCR, color="0.4", lw=0.8, ls="-.", label="gate: pair GCR at most")
    share_ax.set(xlabel="training time (min)", ylabel="share", ylim=(0, 1), title="samples")
    ratio_ax.axhline(1.0, color="0.4", lw=0.8, ls=":", label="zero score")
    ratio_ax.set(xlabel="training time (min)", ylabel="loss / zero-score loss", title="loss")
    share_ax.legend(fontsize=7)
    ratio_ax.legend(fontsize=6, ncol=2)
    save_figure(fig, path)


def commands_text(records: list[dict]) -> str:
    """Each distinct command, with the learners it measured and their wall time."""
    by_command: dict[str, list[dict]] = {}
    for record in records:
        by_command.setdefault(record["command"]["text"], []).append(record)
    blocks = []
    for text, measured in by_command.items():
        times = ", ".join(f"{_name(r)} {r['wall_seconds'] / 60:.1f} min" for r in measured)
        blocks.append(f"{times}:\n\n```\n{text}\n```\n\n{measured[0]['command']['variables']}")
    return "\n\n".join(blocks)


def write_page(out: Path) -> None:
    """README.md and fit_gate.png from every ``fit_gate_*.json`` record in ``out``."""
    records = [json.loads(p.read_text()) for p in sorted(out.glob("fit_gate_*.json"))]
    plot(records, out / "fit_gate.png")
    objects = ", ".join(records[0]["objects"])
    text = f"""# Fit gate: do the learners fit their own training objects? (issue 25, item 1)

Each learner's own samples (its sampler as `generate --raw` runs it, energy selection included
where its config has one, and DAGDiff's ranking by its FC head; no Drake check) on training
objects ({objects}; {records[0]["samples_per_object"]} samples per object and checkpoint, pairs
for DAGDiff, sampler
seed {records[0]["sample_seed"]}), judged by the object's geometry with the scene's exact query
(`GraspScene.contacts`: the gripper closes on the object and the open gripper is clear of it;
pair GCR: either gripper hits the object or the two hit each other), and the denoising loss on
those objects' training data per band of t against a model that outputs a zero score (same
batches, same t; t uniform in each band, "training t" the training draw's U(t_min, 1)). The gate
(`learning.fit_gate`): >= {100 * MIN_SHARE:.0f} % closing-and-clear singles (DAGDiff: pair GCR
<= {100 * MAX_PAIR_GCR:.0f} %) on every one of the last {WINDOW} checkpoints.

{chr(10).join(verdict(r) for r in records)}

{checkpoint_table(records)}

Denoising loss of each learner's last checkpoint (mean L1 over grasps and coordinates;
examples: grasps, DAGDiff pairs):

{loss_table(records)}

![gate metric and loss ratio against training time](fit_gate.png)

## Commands

{commands_text(records)}

{records[0]["data"]}
"""
    page = out / "README.md"
    if page.is_file() and NOTES in page.read_text():
        text += NOTES + page.read_text().split(NOTES, 1)[1]  # the hand-written notes stay
    write_text_atomic(page, text)


def data_line(objects) -> str:
    """How the gate objects' files were built, from their ``meta/config``."""
    builds = set()
    for obj in objects:
        with h5py.File(obj.path, "r") as f:
            build = json.loads(f["meta/config"][()])["build"]
        builds.add(
            f"preset {build['labels']['preset']}, {build['sampling']['num_grasps']} singles per "
            f"gripper, grippers {' and '.join(build['grippers'])}, build seed {build['seed']}"
        )
    names = ", ".join(f"`{o.path.name}`" for o in objects)
    return f"`$DATA` holds {names}, built by `drake-grasp build` with {'; '.join(sorted(builds))}."


def _say(fit) -> None:
    print(
        f"{fit.checkpoint}: {fit.closing_clear}/{fit.singles} closing and clear, pair GCR "
        f"{fit.pair_gcr:.3f}",
        file=sys.stderr,
        flush=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="folder of the training objects' files")
    parser.add_argument("--objects", nargs="+", help="object names of --data (default: all)")
    parser.add_argument("--learners", nargs="+", default=["cgdf", "dagdiff"])
    parser.add_argument("--ckpt", nargs="+", help="checkpoints of the one learner (a run's)")
    parser.add_argument("--n", type=int, default=64, help="samples per object (DAGDiff: pairs)")
    parser.add_argument("--sample-seed", type=int, default=0)
    parser.add_argument("--loss-batches", type=int, default=8)
    parser.add_argument("--out", required=True, help="folder, or a name under analysis/")
    args = parser.parse_args(argv)
    if args.ckpt and len(args.learners) != 1:
        parser.error("--ckpt names one learner's checkpoints: give one --learners")
    out = analysis_folder(args.out, ROOT)
    out.mkdir(parents=True, exist_ok=True)
    objects = gate_objects(args.data)
    if args.objects:
        objects = [o for o in objects if o.name in args.objects]
    command = command_line(
        PROGRAM,
        sys.argv[1:] if argv is None else argv,
        root=ROOT,
        described={"DATA": "the gate objects' data set folder (below)"},
    )
    for learner in args.learners:
        started = time.monotonic()
        checkpoints = args.ckpt or [shipped_checkpoint(learner)]
        gate = fit_gate(
            learner,
            checkpoints,
            objects,
            n=args.n,
            sample_seed=args.sample_seed,
            loss_batches=args.loss_batches,
            progress=_say,
        )
        record = gate.to_dict() | {
            "wall_seconds": time.monotonic() - started,
            "data": data_line(objects),
            "command": {"text": command.text, "variables": command.variables_line()},
        }
        for row in record["checkpoints"]:
            # The record names a checkpoint as the page does (relative, or $NAME), never by a
            # path of the machine it was measured on.
            row["checkpoint"] = command.shown.get(
                row["checkpoint"], shown_path(row["checkpoint"], ROOT)
            )
        write_text_atomic(out / f"fit_gate_{learner}.json", json_text(record) + "\n")
    write_page(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
