"""CGDF on held-out objects, in the layout of thesis Tables 3.1 and 3.2 (issue 13).

Every number here comes from objects that training never saw: the held-out instances (seeds
100-101 of the training categories) and the held-out categories (chair, ladder) that
``analysis/build_learning_dataset.py`` builds. Per object, up to seven grasp files are written
(all generated-grasps files, so one evaluator scores every method the same way) and evaluated by
``drake_grasp.evaluation.evaluate_file``, the code behind ``drake-grasp evaluate``:

* ``antipodal_random``, ``antipodal_farthest``: the baselines, random pairs and farthest
  pairs (no single reused) of the data set pipeline's antipodal singles of that object's file;
* ``cgdf_farthest``: CGDF pairs by the farthest-region heuristic (Table 5.1's CGDF row), and
  ``se3dif_farthest`` the same with SE(3)-DiF (CGDF's model with the global encoder: the
  baseline of Table 3.1 and the "w/o conv" ablation) when ``--se3dif-ckpt`` is given;
  ``vcgs_farthest`` the same with VCGS's unconstrained samples (``--vcgs-ckpt``);
* ``cgdf_regions``: the constrained setting, one target region per arm: part-guided sampling
  on each region and pairs across them (TG against both regions, matched in either order);
  ``se3dif_regions`` the same with SE(3)-DiF's part guidance, ``vcgs_regions`` with VCGS
  conditioned on each region's mask;
* ``cgdf_guided`` and ``cgdf_unguided`` (single grasps): the sample-efficiency ablation of
  Table 3.2, the share of sampled grasps within the TG threshold (6 cm) of the first region with
  part guidance, and without it (the naive "sample on the whole object, keep those on the
  region", whose kept share is exactly this rate);
* ``cgdf_chamfer``, ``se3dif_chamfer``: Table 3.2's first row, the Chamfer distance of the SDF
  head's zero level set to the true mesh (``learning.reconstruction``).

The two target regions of an object are its two extremes on the cloud the model sees: the
first two farthest-point samples (the cloud point farthest from the mean, then the point
farthest from it), each grown to the ``sampler.part_points`` nearest cloud points. They are fixed
by the object and the seed, never chosen by looking at results.

Evaluations are cached per method and object (``OUT/evaluations/``), keyed by the grasp file's
hash and the settings, so a rerun (or ``--methods`` in stages) reads them back. Each method's
pooled rates over a split are written as ``OUT/rows/SPLIT/METHOD.json`` in the layout of
``drake-grasp evaluate --json``, and Table 3.1 is made from them by ``analysis/tables.py``'s
code (``OUT/table_3_1_SPLIT.md`` and ``.tex``). ``OUT/README.md`` gets the tables, with the
training budget read from the checkpoints.

Usage: python analysis/cgdf_held_out.py --data DATA_ROOT --out NAME [--ckpt CKPT]
       [--se3dif-ckpt CKPT] [--vcgs-ckpt CKPT] [--pairs 20] [--singles 64] [--methods ...]
       [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation import cache_keys, evaluate_file, json_text
from drake_grasp.evaluation.measurements import file_digest, lift_pool
from drake_grasp.evaluation.metrics import METRICS, Rate
from drake_grasp.evaluation.pairings import table_pairs
from drake_grasp.files import write_text_atomic
from drake_grasp.grippers import load_gripper
from drake_grasp.objects import load_object

ANALYSIS = Path(__file__).resolve().parent
SPLITS = ("held_out_instances", "held_out_categories")
PAIR_METHODS = (
    "antipodal_random",
    "antipodal_farthest",
    "vcgs_farthest",
    "vcgs_regions",
    "se3dif_farthest",
    "se3dif_regions",
    "cgdf_farthest",
    "cgdf_regions",
)
SINGLE_METHODS = ("cgdf_guided", "cgdf_unguided")
CHAMFER_METHODS = ("cgdf_chamfer", "se3dif_chamfer")
METHODS = PAIR_METHODS + SINGLE_METHODS + CHAMFER_METHODS
# Table 3.1's rows: label, unconstrained method, constrained method (None: no such setting).
TABLE_3_1 = (
    ("antipodal random", "antipodal_random", None),
    ("antipodal farthest", "antipodal_farthest", None),
    ("VCGS", "vcgs_farthest", "vcgs_regions"),
    ("SE(3)-DiF", "se3dif_farthest", "se3dif_regions"),
    ("CGDF", "cgdf_farthest", "cgdf_regions"),
)
CACHE_VERSION = 1


def out_folder(text: str) -> Path:
    """``analysis/NAME`` for a bare name, the path itself otherwise."""
    path = Path(text)
    return path if len(path.parts) > 1 or path.is_absolute() else ANALYSIS / path


def held_out_files(data_root: Path) -> list[tuple[str, Path]]:
    """(split, file) of every held-out data set file under ``data_root``."""
    found = []
    for split in SPLITS:
        folder = data_root / split
        if not folder.is_dir():
            raise FileNotFoundError(
                f"no folder {folder}: build it with analysis/build_learning_dataset.py"
            )
        found += [(split, path) for path in sorted(folder.glob("*.h5"))]
    return found


def object_regions(cloud: np.ndarray, part_points: int) -> list[np.ndarray]:
    """The two target regions of an object: its two cloud extremes, part_points points each."""
    from learning.samplers import TargetRegion, farthest_point_sampling

    first, second = farthest_point_sampling(cloud, 2)
    return [TargetRegion(centre=cloud[i]).part(cloud, part_points) for i in (first, second)]


def write_baselines(
    data, folder: Path, *, pairs: int, seed: int, pairings=("random", "farthest")
) -> dict[str, Path]:
    """The pipeline's pairs of one data set file (a ``GraspDataset``) as generated files.

    ``pairings``: of ``drake_grasp.evaluation.pairings.table_pairs``; "random" and "farthest"
    pair the antipodal singles (methods ``antipodal_random``, ``antipodal_farthest``),
    "fc_selected" takes the file's force-closure passing pairs (method ``fc_selected``).
    """
    data_file = Path(data.path)
    names = tuple(data.config["build"]["grippers"])
    grippers = tuple(load_gripper(n) for n in names)
    chosen = table_pairs(data, grippers, count=pairs, seed=seed, pairings=tuple(pairings))
    out = {}
    for pairing, X_WG in chosen.items():
        method = pairing if pairing == "fc_selected" else f"antipodal_{pairing}"
        path = folder / method / data_file.name
        if not path.exists():
            write_generated_file(
                path,
                GeneratedGrasps(
                    object_file=data.category,
                    object_seed=data.object_seed,
                    category=data.category,
                    gripper_names=names,
                    pairs=X_WG,
                    config={
                        "generator": method,
                        "source": str(data_file),
                        "source_sha256": file_digest(data_file),
                        "seed": seed,
                    },
                ),
            )
        out[method] = path
    return out


def write_generated(
    data,
    folder: Path,
    regions: list[np.ndarray],
    *,
    checkpoints: dict[str, Path],
    methods: set[str],
    pairs: int,
    singles: int,
    seed: int,
) -> dict[str, Path]:
    """The learners' files of one held-out object (``data``: its data set file's
    ``GraspDataset``; ``regions``: its two target regions)."""
    import learning
    from learning.samplers import TargetRegion

    targets = [TargetRegion(points=points) for points in regions]
    runs = {
        "vcgs_farthest": ("vcgs", {"n": pairs, "pairs": True}),
        "vcgs_regions": ("vcgs", {"n": pairs, "pairs": True, "target_region": targets}),
        "se3dif_farthest": ("se3dif", {"n": pairs, "pairs": True}),
        "se3dif_regions": ("se3dif", {"n": pairs, "pairs": True, "target_region": targets}),
        "cgdf_farthest": ("cgdf", {"n": pairs, "pairs": True}),
        "cgdf_regions": ("cgdf", {"n": pairs, "pairs": True, "target_region": targets}),
        "cgdf_guided": ("cgdf", {"n": singles, "target_region": targets[0]}),
        "cgdf_unguided": ("cgdf", {"n": singles}),
    }
    out = {}
    for method, (learner, options) in runs.items():
        if method not in methods or learner not in checkpoints:
            continue
        path = folder / method / Path(data.path).name
        if not generated_by(path, checkpoints[learner]):
            sample = learning.generate_vcgs if learner == "vcgs" else learning.generate
            sample(
                checkpoints[learner],
                **({} if learner == "vcgs" else {"learner": learner}),
                object=data.category,
                object_seed=data.object_seed,
                seed=seed,
                out=path,
                **options,
            )
        out[method] = path
    return out


def chamfer_record(method: str, ckpt: Path, data, cache: Path, *, seed: int) -> dict:
    """Table 3.2's first row for one object (cached): the SDF surface's Chamfer distance, m."""
    from learning.reconstruction import reconstruction_chamfer

    stem = Path(data.path).stem
    key = {"version": CACHE_VERSION, "checkpoint": file_digest(ckpt), "seed": seed}

    def compute() -> dict:
        record = {"key": key, "object": stem, "method": method}
        try:
            result = reconstruction_chamfer(
                ckpt, object=data.category, object_seed=data.object_seed, seed=seed
            )
            record["chamfer_m"] = float(result.chamfer)
        except ValueError as error:  # no zero level set: the model predicts no surface at all
            record["chamfer_m"] = None
            record["error"] = str(error)
        return record

    return cached_record(cache / method / f"{stem}.json", key, compute)


def generated_by(path: Path, ckpt: Path) -> bool:
    """Whether a generated-grasps file exists and was sampled from this checkpoint's bytes
    (a file left by an earlier checkpoint is sampled again, not evaluated)."""
    if not path.exists():
        return False
    with h5py.File(path, "r") as f:
        config = json.loads(f["meta/config"][()])
    return config.get("checkpoint_sha256") == file_digest(ckpt)


def cached_record(path: Path, key: dict, compute) -> dict:
    """The JSON record at ``path`` if it was made with ``key``; else ``compute()``, written
    (the package's one keyed cache, ``drake_grasp.evaluation.cache_keys.cached_record``)."""
    return cache_keys.cached_record(path, key, compute)


def evaluation_of(
    method: str, grasp_file: Path, regions, cache: Path, *, seed: int, pool, workers: int
) -> dict:
    """One method's evaluation of one object (cached): rates as counts, and the failures."""
    tg_regions = [regions[0]] if method in SINGLE_METHODS else regions
    key = {
        "version": CACHE_VERSION,
        "file": file_digest(grasp_file),
        "seed": seed,
        "regions": hashlib.sha256(np.concatenate(tg_regions).tobytes()).hexdigest(),
    }

    def compute() -> dict:
        row = evaluate_file(
            grasp_file, target_regions=tg_regions, seed=seed, workers=workers, executor=pool
        )
        return {
            "key": key,
            "object": row.name,
            "method": method,
            "rates": {
                m: row.rates[m].to_dict() | {"computed": row.rates[m].computed} for m in METRICS
            },
            "failures": row.failures,
            "pairs": row.pairs_in_file,
        }

    return cached_record(cache / method / f"{grasp_file.stem}.json", key, compute)


def pooled(records: list[dict], metric: str) -> Rate:
    """A metric's rate over several objects' records."""
    rates = [
        Rate(r["rates"][metric]["count"], r["rates"][metric]["total"])
        if r["rates"][metric]["computed"]
        else Rate.missing("")
        for r in records
    ]
    return Rate.pooled(rates)


def cell(rate: Rate) -> str:
    """'61.2 (245/400)' or '-' when not computed."""
    if rate.value is None:
        return "-"
    return f"{100 * rate.value:.1f} ({rate.count}/{rate.total})"


def budget_line(ckpt: Path) -> str:
    """The training budget of a checkpoint, for the tables' captions."""
    import learning
    from learning.learners import learner_spec

    _, config, state = learning.load_checkpoint(ckpt)
    minutes = float(state.get("train_seconds", float("nan"))) / 60
    spec = learner_spec(learning.trainer.checkpoint_learner(state))
    # CGDF's batches hold grasps per object; the pair learners' and classifiers' hold pairs.
    batch = f" x {config.data.grasps_per_object} grasps" if spec.name in ("cgdf", "se3dif") else ""
    return (
        f"{spec.display_name} `{config.preset}` checkpoint "
        f"`{ckpt.name}` (sha256 {file_digest(ckpt)[:12]}): "
        f"{int(state['step'])} steps of {config.train.objects_per_batch} objects{batch}, "
        f"{minutes:.1f} min on "
        f"{state.get('machine', '?')}, "
        f"data set hash {state['dataset_hash'][:12]} ({len(state['dataset_files'])} files)"
    )


def tables_markdown(records: dict, *, budget: str, command: str, seconds: float, asked: int) -> str:
    """Tables 3.1 and 3.2 per split, from the evaluation records."""
    lines = [
        "# CGDF, SE(3)-DiF and VCGS on held-out objects (thesis Tables 3.1 and 3.2)",
        "",
        "Written by `analysis/cgdf_held_out.py`; every object here is one training never saw.",
        "Cells: percent (count/total); FCE and GSR out of the pairs formed (a learner's pairing",
        "may form fewer than asked: the 'pairs formed' rows), GCR the share of",
        "pairs in collision (lower is better), TG the share of grasps within 6 cm of their",
        "target region. Unconstrained learner pairs: the farthest-region heuristic; constrained:",
        "one target region per arm (the object's two extremes), part-guided (CGDF, SE(3)-DiF) or",
        "conditioned on the region's mask (VCGS). The baselines pair the data set pipeline's",
        "antipodal singles of the same object (random; farthest, no single reused); they have no",
        "constrained form here.",
        "",
        f"Training budget: {budget}.",
        "",
        f"Command: `{command}` ({seconds / 60:.1f} min for the evaluations not read from cache).",
        "",
    ]
    for split in SPLITS:
        rows = {m: records.get((split, m), []) for m in METHODS}
        objects = max(len(v) for v in rows.values())
        lines += [f"## {split.replace('_', ' ')} ({objects} objects)", ""]
        lines += ["| Metric | Method | Unconstrained | Constrained |", "|---|---|---|---|"]
        methods = TABLE_3_1
        for metric, title in (("fce", "FCE (%) ↑"), ("gsr", "GSR (%) ↑"), ("gcr", "GCR (%) ↓")):
            for label, free, bound in methods:
                if not rows[free]:
                    continue
                constrained = cell(pooled(rows[bound], metric)) if bound else "-"
                lines.append(
                    f"| {title} | {label} | {cell(pooled(rows[free], metric))} | {constrained} |"
                )
        for label, free, bound in methods:
            if rows[free]:
                formed = [
                    f"{sum(r['pairs'] for r in rows[m])}/{asked * len(rows[m])}" if m else "-"
                    for m in (free, bound)
                ]
                lines.append(f"| pairs formed / asked | {label} | {formed[0]} | {formed[1]} |")
        for label, free, bound in methods:
            if bound and (rows[free] or rows[bound]):
                tg_free = cell(pooled(rows[free], "tg"))
                tg_bound = cell(pooled(rows[bound], "tg"))
                lines.append(
                    f"| TG (%) ↑ | {label} | {tg_free} (no guidance; same regions) | {tg_bound} |"
                )
        guided = pooled(rows["cgdf_guided"], "tg")
        unguided = pooled(rows["cgdf_unguided"], "tg")
        ratio = (
            f"{guided.value / unguided.value:.1f}x"
            if guided.value is not None and unguided.value
            else "-"
        )
        lines += [
            "",
            "Table 3.2: Chamfer distance (mm, the mean of the two directed mean distances) of the",
            "SDF head's zero level set to the true mesh; sample efficiency, the share of sampled",
            "single grasps on the first region.",
            "",
            "| Modification | Metric | Ours (CGDF) | Modified | Ratio |",
            "|---|---|---|---|---|",
        ]
        if rows["cgdf_chamfer"] or rows["se3dif_chamfer"]:
            lines.append(chamfer_row(rows["cgdf_chamfer"], rows["se3dif_chamfer"]))
        lines += [
            f"| w/o PD | SE (%) ↑ | {cell(guided)} | {cell(unguided)} (filter) | {ratio} |",
            "",
        ]
    return "\n".join(lines) + "\n"


def chamfer_row(ours: list[dict], modified: list[dict]) -> str:
    """Table 3.2's Chamfer row: means (mm) over the objects where both SDFs have a surface."""

    def surfaces(records):
        return {r["object"]: r["chamfer_m"] for r in records if r.get("chamfer_m") is not None}

    a, b = surfaces(ours), surfaces(modified)
    common = sorted(set(a) & set(b))
    counts = f"surface on {len(a)}/{len(ours)} and {len(b)}/{len(modified)} objects"
    if not common:
        return f"| w/o Conv | CD (mm) ↓ | - | - | - ({counts}, none in common) |"
    mean_a = 1000 * float(np.mean([a[o] for o in common]))
    mean_b = 1000 * float(np.mean([b[o] for o in common]))
    return (
        f"| w/o Conv | CD (mm) ↓ | {mean_a:.1f} | {mean_b:.1f} | {mean_b / mean_a:.1f}x "
        f"(mean over the {len(common)} objects with a surface in both; {counts}) |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="build_learning_dataset's --out")
    parser.add_argument("--out", required=True, help="folder under analysis/ (or a path)")
    parser.add_argument("--ckpt", type=Path, help="CGDF checkpoint (default: the shipped one)")
    parser.add_argument("--se3dif-ckpt", type=Path, help="SE(3)-DiF checkpoint (its rows)")
    parser.add_argument("--vcgs-ckpt", type=Path, help="VCGS checkpoint (its rows)")
    parser.add_argument("--files", type=Path, help="grasp files' folder (default: DATA/cgdf_eval)")
    parser.add_argument("--pairs", type=int, default=20, help="pairs per object and method")
    parser.add_argument("--singles", type=int, default=64, help="single grasps, Table 3.2")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    import learning
    from learning.generation import object_cloud

    # The lift workers take the other cores; more torch threads only oversubscribe them.
    torch.set_num_threads(1)

    ckpt = args.ckpt or learning.generation.SHIPPED_CHECKPOINT
    checkpoints = {"cgdf": ckpt}
    if args.se3dif_ckpt is not None:
        checkpoints["se3dif"] = args.se3dif_ckpt
    if args.vcgs_ckpt is not None:
        checkpoints["vcgs"] = args.vcgs_ckpt
    out = out_folder(args.out)
    files_root = args.files or args.data / "cgdf_eval"
    command = "python analysis/cgdf_held_out.py " + shlex.join(argv or sys.argv[1:])
    _, config, _ = learning.load_checkpoint(ckpt)
    start = time.monotonic()
    records: dict[tuple[str, str], list[dict]] = {}
    wanted = set(args.methods)
    with lift_pool(args.workers) as pool:
        for k, (split, data_file) in enumerate(held_out_files(args.data)):
            data = read_grasp_file(data_file)
            obj = load_object(data.category, seed=data.object_seed)
            # The cloud generate() draws for this object and seed, so the regions are its own.
            cloud = object_cloud(obj, config.data.num_points, args.seed)
            regions = object_regions(cloud, config.sampler.part_points)
            files = {}
            if wanted & {"antipodal_random", "antipodal_farthest"}:
                files |= write_baselines(data, files_root, pairs=args.pairs, seed=args.seed)
            files |= write_generated(
                data,
                files_root,
                regions,
                checkpoints=checkpoints,
                methods=wanted,
                pairs=args.pairs,
                singles=args.singles,
                seed=args.seed,
            )
            for method in CHAMFER_METHODS:
                learner = method.split("_")[0]
                if method in wanted and learner in checkpoints:
                    records.setdefault((split, method), []).append(
                        chamfer_record(
                            method,
                            checkpoints[learner],
                            data,
                            out / "evaluations",
                            seed=args.seed,
                        )
                    )
            for method in METHODS:
                if method not in wanted or method not in files:
                    continue
                record = evaluation_of(
                    method,
                    files[method],
                    regions,
                    out / "evaluations",
                    seed=args.seed,
                    pool=pool,
                    workers=args.workers,
                )
                records.setdefault((split, method), []).append(record)
            print(f"[{k + 1}] {split}/{data_file.name} done", file=sys.stderr, flush=True)
    budget = "; ".join(budget_line(path) for path in checkpoints.values())
    seconds = time.monotonic() - start
    text = tables_markdown(
        records, budget=budget, command=command, seconds=seconds, asked=args.pairs
    )
    rows = write_rows(records, out / "rows")
    text += table_3_1_files(rows, out)
    write_text_atomic(out / "README.md", text)
    print(text)
    return 0


def write_rows(records: dict, folder: Path) -> dict[tuple[str, str], Path]:
    """Each (split, method)'s pooled rates as ``folder/SPLIT/METHOD.json``.

    The layout is ``drake-grasp evaluate --json``'s overall rates (``fce``, ``gcr``, ``gsr``,
    ``tg``: value, count, total), so ``analysis/tables.py --row LABEL=FILE`` reads them.
    """
    paths = {}
    for (split, method), found in sorted(records.items()):
        if not found or "rates" not in found[0]:
            continue
        rates = {m: pooled(found, m).to_dict() for m in METRICS}
        record = rates | {"objects": [r["object"] for r in found], "method": method}
        path = folder / split / f"{method}.json"
        write_text_atomic(path, json_text(record) + "\n")
        paths[split, method] = path
    return paths


def shown(path: Path) -> str:
    """A path as the commands in the README give it: relative to the repository when inside."""
    path = Path(path).resolve()
    root = ANALYSIS.parent
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(path)


def table_3_1_files(rows: dict[tuple[str, str], Path], out: Path) -> str:
    """Table 3.1 per split through ``analysis/tables.py`` (``OUT/table_3_1_SPLIT.md``, .tex);
    returns the Markdown section naming the files and the command that remakes them."""
    from drake_grasp.reporting.tables import table_3_1, write_table

    text = ["## Table 3.1 through analysis/tables.py", ""]
    for split in SPLITS:
        free = {label: rows[split, m] for label, m, _ in TABLE_3_1 if (split, m) in rows}
        bound = {label: rows[split, m] for label, _, m in TABLE_3_1 if m and (split, m) in rows}
        if not free and not bound:
            continue
        stem = f"table_3_1_{split}"
        write_table(table_3_1(free, bound), out, stem)
        arguments = [f"{label}:unconstrained={shown(path)}" for label, path in free.items()]
        arguments += [f"{label}:constrained={shown(path)}" for label, path in bound.items()]
        command = shlex.join(
            ["python", "analysis/tables.py", "--table", "3.1", "--out", shown(out)]
            + ["--stem", stem]
            + [f"--row={a}" for a in arguments]
        )
        text += [f"`{stem}.md` / `.tex`: `{command}`", ""]
    return "\n".join(text) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
