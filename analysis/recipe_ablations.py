"""The learners' recipe on the fit gate (issue 25, item 2): one ablation row per config.

Each variant is a YAML config, ``analysis/recipe_ablations/configs/NAME.yaml`` (the ``small``
preset and the changes it makes). The script trains it on the gate objects of ``--data`` with
``learning.fit_gate.train_snapshots`` (one uninterrupted run, training seed 0, one thread,
snapshots at each of ``--steps``), runs the fit gate over the snapshots (``learning.fit_gate.
fit_gate``: the learner's own samples, energy selection included, judged by the scene's exact
query), and writes the variant's record to ``--out/NAME.json`` with the command and the wall
time. A variant whose snapshots are already in ``--runs`` is measured without training again,
and ``--weights-of OTHER`` measures another variant's trained snapshots under this variant's
sampler (the sampler is not trained: its section of the config is all such a variant changes).
The page ``README.md`` is rebuilt from every record in ``--out``: what each variant changes
against the released ``small`` preset, its last checkpoints' closing-and-clear shares, their
lowest-energy quarter, the per-t loss against the zero score, and the gate's verdict; its
hand-written ``## Notes`` section is kept.

Usage:
    python analysis/recipe_ablations.py --data DATA --runs RUNS --variants recipe score \\
        --steps 1200 2400 2700 3000 --n 256 --out recipe_ablations
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import yaml

from drake_grasp.evaluation.report import json_text
from drake_grasp.files import write_text_atomic
from drake_grasp.reporting.command_lines import analysis_folder, command_line, shown_path
from drake_grasp.reporting.plot_helpers import new_figure, rate_label, save_figure
from learning.fit_gate import (
    MAX_PAIR_GCR,
    MIN_SHARE,
    WINDOW,
    fit_gate,
    gate_objects,
    train_snapshots,
)
from learning.registry import learner_spec
from learning.training.checkpoints import read_checkpoint, save_checkpoint
from learning.training.loop import stored_config
from learning.vcgs.posterior_fit import posterior_fit

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = "python analysis/recipe_ablations.py"
CONFIGS = ROOT / "analysis" / "recipe_ablations" / "configs"
NOTES = "\n## Notes\n"


def config_changes(learner: str, config_path: Path, reference: Path | None = None) -> list[str]:
    """``section.field: value`` for every field where the variant differs from ``reference``
    (a variant's YAML; None: the variant's preset)."""
    spec = learner_spec(learner)
    variant = spec.load_config(str(config_path)).to_dict()
    released = spec.load_config(str(reference) if reference else variant["preset"]).to_dict()

    def flat(values: dict, prefix: str = "") -> dict:
        out = {}
        for key, value in values.items():
            if isinstance(value, dict):
                out |= flat(value, f"{prefix}{key}.")
            else:
                out[f"{prefix}{key}"] = value
        return out

    a, b = flat(variant), flat(released)
    return [f"{k}: {a[k]}" for k in sorted(a) if k != "preset" and a[k] != b.get(k)]


def snapshot_paths(run: Path, steps: list[int]) -> list[Path]:
    return [run / "snapshots" / f"step_{s}.pt" for s in steps]


def with_sampler(paths: list[Path], config_path: Path, learner: str, folder: Path) -> list[Path]:
    """Copies of checkpoints whose config samples with ``config_path``'s sampler section.

    Raises:
        ValueError: the variant differs from the checkpoints' config beyond the sampler.
    """
    sampler = learner_spec(learner).load_config(str(config_path)).to_dict()
    folder.mkdir(parents=True, exist_ok=True)
    copies = []
    for path in paths:
        state = read_checkpoint(path)
        stored = stored_config(learner_spec(learner), state).to_dict()
        trained = {k: v for k, v in stored.items() if k != "sampler"}
        wanted = {k: v for k, v in sampler.items() if k != "sampler"}
        if trained != wanted:
            raise ValueError(f"{config_path.name} differs from {path}'s config beyond the sampler")
        state["config"]["sampler"] = sampler["sampler"]
        copies.append(save_checkpoint(folder / path.name, state))
    return copies


def with_backbone(config_path: Path, backbone: Path, folder: Path) -> Path:
    """A copy of a head stage's variant config (``stage: fc`` or ``collision``) that names its
    frozen backbone checkpoint, in ``folder``: the committed YAML cannot hold a scratch path."""
    values = yaml.safe_load(config_path.read_text()) | {"backbone": str(backbone)}
    folder.mkdir(parents=True, exist_ok=True)
    resolved = folder / "variant.yaml"
    write_text_atomic(resolved, yaml.safe_dump(values, sort_keys=False))
    return resolved


def measure_variant(args, name: str, command) -> dict:
    """Trains (unless its snapshots exist) and gates one variant; its record."""
    config_path = Path(args.configs) / f"{name}.yaml"
    if not config_path.is_file():
        raise FileNotFoundError(f"variant {name!r}: no config {config_path}")
    run = Path(args.runs) / (args.weights_of or name)
    paths = snapshot_paths(run, args.steps)
    backbone = None
    if args.backbone_of:
        backbone_name, _, backbone_step = args.backbone_of.partition(":")
        backbone = snapshot_paths(Path(args.runs) / backbone_name, [int(backbone_step)])[0]
        if not backbone.is_file():
            raise FileNotFoundError(f"--backbone-of {args.backbone_of}: no snapshot {backbone}")
        config_path = with_backbone(config_path, backbone, Path(args.runs) / name)
    started = time.monotonic()
    if args.weights_of:
        paths = with_sampler(paths, config_path, args.learner, Path(args.runs) / name / "sampler")
    elif not all(p.is_file() for p in paths):
        print(f"{name}: training to {args.steps} steps", file=sys.stderr, flush=True)
        paths = train_snapshots(
            args.data,
            run,
            args.steps,
            learner=args.learner,
            config=str(config_path),
            seed=0,
            threads=args.threads,
        )
    trained = time.monotonic()

    def say(fit) -> None:
        print(
            f"{name} step {fit.step}: {fit.closing_clear}/{fit.singles} closing and clear, "
            f"quarter {fit.quarter_share:.3f}, pair GCR {fit.pair_gcr:.3f}",
            file=sys.stderr,
            flush=True,
        )

    gate = fit_gate(args.learner, paths, gate_objects(args.data), n=args.n, progress=say)
    record = gate.to_dict() | {
        "variant": name,
        "config": shown_path(Path(args.configs) / f"{name}.yaml", ROOT),
        "weights_of": args.weights_of,
        "backbone_of": args.backbone_of,
        # A head stage's backbone is a scratch path: "backbone_of" names it.
        "changes": [
            change
            for change in config_changes(
                args.learner,
                config_path,
                Path(args.configs) / f"{args.reference}.yaml" if args.reference else None,
            )
            if not change.startswith("backbone:")
        ],
        "reference": args.reference,
        "preset": learner_spec(args.learner).load_config(str(config_path)).preset,
        "train_wall_seconds": trained - started,
        "gate_wall_seconds": time.monotonic() - trained,
        "command": {"text": command.text, "variables": command.variables_line()},
    }
    if args.learner == "vcgs":
        fits = posterior_fit(paths[-1], gate_objects(args.data))
        record["posterior_fit"] = {"step": args.steps[-1], "objects": [asdict(f) for f in fits]}
    for row in record["checkpoints"]:
        row["checkpoint"] = Path(row["checkpoint"]).name
    return record


def posterior_table(records: list[dict]) -> str:
    """VCGS rows: its last checkpoint's training grasps encoded and decoded back
    (``learning.vcgs.posterior_fit``), or "" where no record has them."""
    rows = [r for r in records if r.get("posterior_fit")]
    if not rows:
        return ""
    lines = [
        "VCGS's own training grasps through its encoder and decoder (the last checkpoint's "
        "posterior means, `learning.vcgs.posterior_fit`): whether the VAE can give back what it "
        "was trained on, apart from its prior.",
        "",
        "| variant | step | posterior-mean decodes closing and clear | median translation "
        "error, mm (per object) | KL per latent dimension, nats (mean of the objects) |",
        "|---|---|---|---|---|",
    ]
    for record in rows:
        fit = record["posterior_fit"]
        objects = fit["objects"]
        clear = rate_label(
            sum(o["reconstructed_clear"] for o in objects), sum(o["grasps"] for o in objects)
        )
        errors = ", ".join(
            f"{o['object']} {1000 * o['median_translation_error']:.0f}" for o in objects
        )
        kl = " / ".join(
            f"{v:.2f}" for v in np.mean([o["kl_per_dimension"] for o in objects], axis=0)
        )
        lines.append(f"| `{record['variant']}` | {fit['step']} | {clear} | {errors} | {kl} |")
    return "\n".join(lines) + "\n"


def _share(fit: dict, count: str, total: str) -> str:
    total_count = sum(s[total] for s in fit["scores"])
    return rate_label(sum(s[count] for s in fit["scores"]), total_count) if total_count else "n/a"


def ablation_table(records: list[dict]) -> str:
    """One row per variant: its changes, the last checkpoints' shares, loss, verdict."""
    references = {r.get("reference") or "its preset" for r in records}
    against = ", ".join(f"`{r}`" if r != "its preset" else r for r in sorted(references))
    head = ["variant", "preset", f"changes against {against}", "steps", "training min"]
    head += ["closing-and-clear singles, last checkpoints", "pair GCR, last checkpoints"]
    head += ["lowest-energy quarter, last", "loss ratio 1e-3 <= t < 1e-2, last", "meets gate"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for record in records:
        fits = record["checkpoints"][-WINDOW:]
        last = fits[-1]
        band = next((b for b in last["bands"] or [] if b["t_low"] == 1e-3), None)
        dual = record["kind"] == "dual-arm"
        row = [
            f"`{record['variant']}`",
            record["preset"],
            "<br>".join(
                ([f"weights of `{record['weights_of']}`"] if record.get("weights_of") else [])
                + ([f"backbone `{record['backbone_of']}`"] if record.get("backbone_of") else [])
                + record["changes"]
            )
            or "(none: the released recipe)",
            " / ".join(str(f["step"]) for f in fits),
            f"{last['seconds'] / 60:.1f}",
            " / ".join(_share(f, "closing_clear", "singles") for f in fits),
            " / ".join(_share(f, "pairs_colliding", "pairs") for f in fits) if dual else "n/a",
            _share(last, "quarter_closing_clear", "quarter_singles"),
            f"{band['ratio']:.3f}" if band else "n/a",
            "yes" if record["passed"] else "no",
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def plot(records: list[dict], path: Path) -> None:
    """The gate's metric of every checkpoint against its training steps, one line a variant,
    one panel a learner (its legend beside it: a page holds dozens of variants)."""
    learners = list(dict.fromkeys(record["learner"] for record in records))
    fig = new_figure(9, 2.6 * max(len(learners), 1))
    axes = fig.subplots(max(len(learners), 1), 1, squeeze=False)[:, 0]
    for axis, learner in zip(axes, learners, strict=False):
        own = [record for record in records if record["learner"] == learner]
        for k, record in enumerate(own):
            fits = record["checkpoints"]
            steps = [f["step"] for f in fits]
            color = f"C{k % 10}"
            style = "-" if k < 10 else ":"
            if record["kind"] == "dual-arm":
                gcr = [f["pair_gcr"] for f in fits]
                label = f"{record['variant']}: pair GCR"
                axis.plot(steps, gcr, "s--", color=color, label=label)
            share = [f["share"] for f in fits]
            label = f"{record['variant']}: singles"
            axis.plot(steps, share, marker="o", ls=style, color=color, label=label)
        axis.axhline(MIN_SHARE, color="0.4", lw=0.8, ls=":", label="gate: singles at least")
        if any(record["kind"] == "dual-arm" for record in own):
            axis.axhline(MAX_PAIR_GCR, color="0.4", lw=0.8, ls="-.", label="gate: pair GCR at most")
        axis.set(ylabel="share of samples", ylim=(0, 1), title=learner_spec(learner).display_name)
        axis.legend(fontsize=5, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes[-1].set(xlabel="training steps")
    save_figure(fig, path)


def write_page(out: Path) -> None:
    records = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    records.sort(key=lambda r: r.get("order", 0))
    plot(records, out / "recipe_ablations.png")
    commands = sorted({r["command"]["text"] for r in records})
    learners = ", ".join(sorted({learner_spec(r["learner"]).display_name for r in records}))
    objects = ", ".join(records[0]["objects"])
    counts = sorted({r["samples_per_object"] for r in records})
    n = " or ".join(str(c) for c in counts) + (" (each row's `--n`)" if len(counts) > 1 else "")
    seed = records[0]["sample_seed"]
    rule = (
        f">= {100 * MIN_SHARE:.0f} % closing-and-clear singles (DAGDiff: pair GCR <= "
        f"{100 * MAX_PAIR_GCR:.0f} %) on each of the last {WINDOW} checkpoints"
    )
    text = f"""# The learners' recipe on the fit gate (issue 25, item 2)

Each variant trains {learners} from scratch on the gate objects ({objects}) on this 2-core CPU,
one thread, training seed 0; the gate (`learning.fit_gate`, page `analysis/fit_gate`) samples
{n} per object and checkpoint (sampler seed {seed}) as `generate --raw` does, the energy filter
of the variant's config included, and judges them with the scene's exact query: {rule}. Rates
with Wilson 95 % intervals; the loss ratio is the model's denoising loss over a zero score's in
the band where the sampler ends (1: nothing of the score learnt there).

{ablation_table(records)}

{posterior_table(records)}
![the gate's metric of every checkpoint against training steps](recipe_ablations.png)

## Commands

```
{chr(10).join(commands)}
```

{records[0]["command"]["variables"]}
"""
    page = out / "README.md"
    if page.is_file() and NOTES in page.read_text():
        text += NOTES + page.read_text().split(NOTES, 1)[1]
    write_text_atomic(page, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="folder of the gate objects' files")
    parser.add_argument("--runs", required=True, help="folder of the variants' training runs")
    parser.add_argument("--variants", nargs="+", required=True, help="names under configs/")
    parser.add_argument("--learner", default="cgdf")
    parser.add_argument("--steps", nargs="+", type=int, default=[1200, 2400, 2700, 3000])
    parser.add_argument("--n", type=int, default=256, help="samples per object and checkpoint")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--weights-of", help="a variant whose trained snapshots to sample")
    parser.add_argument(
        "--backbone-of",
        help="VARIANT:STEP, a head stage's frozen backbone: that variant's snapshot at STEP",
    )
    parser.add_argument("--configs", default=str(CONFIGS), help="folder of the variants' YAML")
    parser.add_argument("--reference", help="the variant the changes are listed against")
    parser.add_argument("--out", required=True, help="folder, or a name under analysis/")
    args = parser.parse_args(argv)
    # The gate samples in float32, whose sums depend on the thread count: sampling a run's
    # snapshots again (--weights-of, or snapshots already in --runs) must use --threads as
    # its training did, or a few pairs of 256 come out otherwise.
    torch.set_num_threads(args.threads)
    out = analysis_folder(args.out, ROOT)
    out.mkdir(parents=True, exist_ok=True)
    command = command_line(
        PROGRAM,
        sys.argv[1:] if argv is None else argv,
        root=ROOT,
        described={
            "DATA": "the gate objects' data set (analysis/fit_gate's)",
            "RUNS": "a scratch folder for the training runs",
        },
    )
    for index, name in enumerate(args.variants):
        record = measure_variant(args, name, command)
        previous = out / f"{name}.json"
        record["order"] = (
            json.loads(previous.read_text()).get("order", index)
            if previous.is_file()
            else len(list(out.glob("*.json")))
        )
        write_text_atomic(previous, json_text(record) + "\n")
        write_page(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
