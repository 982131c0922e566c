"""One-off: rekey committed measurement caches (cache version 2 -> 3) after checking their inputs.

Version 2 keyed a record by the data set file's sha256 and the whole ``LiftConfig``; version 3
(``drake_grasp.evaluation.measurements.measurement_key``) by digests of what the measurements
read. A record is rekeyed only when the data set file rebuilt here gives, for the record's own
settings, every number the record holds that the file determines:

* the lifted kept pairs: ``sim_index`` (the seeded subset), their stored labels and qualities
  (these to ``cache_keys.QUALITY_BITS``, as the key compares them);
* the counts (kept, labelled, passing pairs), the object's mass, category, grippers and preset;
* each pairing: as many scored pairs as the record and the same number of distinct singles
  (the pairs are drawn from the file's singles, labels and margins), the margin ranking free
  of near-ties (``RANK_GAP``) between pairs measured differently, and the colliding pairs'
  poses among the file's singles (to ``cache_keys.POSE_STEP``);
* the lift: the record's protocol equals the one given here in every setting but
  ``cache_keys.IGNORED_PLANT_FIELDS`` (sampled output ports, shown not to change a lift).

A record that fails a check is left as it is (a rerun measures it again) and named with what
differs. Usage:

    PYTHONPATH=. python analysis/migrate_measurement_keys.py DATA_DIR CACHE_DIR [--lift YAML]

A second step, ``held-out``, rekeys the held-out experiments' records (``OUT/evaluations/METHOD/
STEM.json`` of ``analysis/cgdf_held_out.py`` and ``dual_arm_held_out.py``) from keys of file
bytes to keys of what is read (issue 22):

* a Chamfer record was keyed by its checkpoint's sha256. The checkpoint of those bytes is found
  in this repository's history (``git log -- learning/checkpoints/``; loaded in full, it is our
  own file) and its ``learning.held_out.record_digest`` (weights, config, learner, gripper)
  compared with the shipped checkpoint's today: equal, the record is keyed by that digest;
* an evaluation record was keyed by its grasp file's sha256 (``evaluation.held_out``'s key
  version 1). Those files lived in the data folder of the machine that made them; the record is
  checked against ``FILES/METHOD/STEM.h5`` (the learners' files sampled again from the shipped
  checkpoints, the baselines written from the data set files): the target regions must be
  those it was keyed by, and today's evaluator must give its pairs, FCE, GCR and TG counts and
  failure reasons (GSR too with ``--lift``, which lifts every pair again). Then it is keyed by
  ``evaluation_key`` of that file (version 2: today's evaluator reproduced it on these poses).

    PYTHONPATH=. python analysis/migrate_measurement_keys.py held-out --files FILES OUT... [--lift]
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from drake_grasp.evaluation import json_text
from drake_grasp.evaluation.cache_keys import (
    IGNORED_PLANT_FIELDS,
    POSE_STEP,
    QUALITY_BITS,
    significant_digest,
)
from drake_grasp.evaluation.measurements import (
    CACHE_VERSION,
    MeasurementConfig,
    ObjectMeasurements,
    measurement_key,
    resolve_lift_config,
)
from drake_grasp.evaluation.pairings import (
    MARGIN_QUALITY,
    PAIRINGS,
    distinct_singles,
    margin_ranked_pairs,
    table_pairs,
)
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic
from drake_grasp.scene import GraspScene

ROOT = Path(__file__).resolve().parent.parent

# Relative gap between neighbouring margins above which round-off cannot swap them: 26 times
# the largest change of a stored margin between the records' files and a rebuild (3.8e-8).
RANK_GAP = 1.0e-6


def _without_ignored(lift: dict) -> dict:
    plant = {k: v for k, v in lift["plant"].items() if k not in IGNORED_PLANT_FIELDS}
    return {**lift, "plant": plant}


def differences(
    record: ObjectMeasurements, old_key: dict, path: Path, lift
) -> tuple[list[str], dict]:
    """What the record holds that the file (and protocol) here does not give ([] if none), and
    the record's version-3 key."""
    source = load_source(path)
    data = source.data
    out = []
    config = MeasurementConfig(
        sim_pairs=old_key["sim_pairs"],
        table_pairs=old_key["table_pairs"],
        table_sim_pairs=old_key["table_sim_pairs"],
        seed=old_key["seed"],
        pairings=tuple(old_key["pairings"]),
        lift=lift,
    )
    # Version 2 stored LiftConfig.cache_key(), the repr of every field.
    stored_lift = _without_ignored(ast.literal_eval(old_key["lift"]))
    if stored_lift != _without_ignored(ast.literal_eval(lift.cache_key())):
        out.append("lift protocol")
    rng = np.random.default_rng(config.seed)
    sim_index = np.sort(rng.permutation(len(data))[: config.sim_pairs])
    if not np.array_equal(sim_index, record.sim_index):
        out.append("sim_index")
    elif not np.array_equal(np.asarray(data.labels, bool)[sim_index], record.sim_label):
        out.append("labels")
    else:
        for q, values in record.sim_qualities.items():
            stored = np.asarray(data.qualities.get(q, np.full(len(data), np.nan)), float)
            # Equal as the key sees them (rebuilds differ in the last bits of their floats).
            here = significant_digest(stored[sim_index], bits=QUALITY_BITS)
            if here != significant_digest(values, bits=QUALITY_BITS):
                out.append(f"quality {q}")
    counts = data.counts
    facts = {
        "pairs_kept": (len(data), record.pairs_kept),
        "pairs_labelled": (int(counts.get("pairs_labelled", len(data))), record.pairs_labelled),
        "pairs_passing": (int(counts.get("pairs_passing", -1)), record.pairs_passing),
        "mass": (float(source.obj.mass), record.mass),
        "category": (data.category or "mesh", record.category),
        "grippers": (tuple(source.gripper_names), tuple(record.grippers)),
        "preset": (source.preset, record.preset),
        "name": (source.name, record.name),
    }
    out += [name for name, (here, there) in facts.items() if here != there]
    scene = GraspScene(source.obj, source.gripper_names)
    pairs = table_pairs(
        data, scene.grippers, count=config.table_pairs, seed=config.seed, pairings=config.pairings
    )
    if set(pairs) != set(record.pairings):
        out.append("pairings")
    for m in set(pairs) & set(record.pairings):
        measured = record.pairings[m]
        if len(pairs[m]) != measured.rates["fce"].total:
            out.append(f"{m} pairs")
        elif distinct_singles(pairs[m]) != measured.distinct_singles:
            out.append(f"{m} singles")
    if "margin_selected" in pairs:
        # The records hold counts, not the margin-ranked pairs: the pairs here are the record's
        # unless two neighbouring margins closer than the rebuild's round-off sit at places
        # measured differently (one scored and one not, or one lifted and one not).
        margin = np.asarray(data.qualities[MARGIN_QUALITY], float)
        top = margin[margin_ranked_pairs(data, config.table_pairs + 1)]
        k = len(pairs["margin_selected"])
        order = np.random.default_rng([config.seed, PAIRINGS.index("margin_selected")])
        lifted = np.zeros(len(top), bool)
        lifted[order.permutation(k)[: config.table_sim_pairs]] = True
        scored = np.arange(len(top)) < k
        role = scored.astype(int) + lifted
        gaps = -np.diff(top) / np.maximum(np.abs(top[:-1]), 1e-12)
        close = (gaps < RANK_GAP) & (role[:-1] != role[1:])
        if close.any():
            out.append(f"margin ranking (two margins {gaps[close].min():.1e} apart)")
    singles = data.singles.reshape(len(data.singles), 16)
    for X in record.colliding_pairs.reshape(-1, 4, 4):
        if not (np.abs(singles - X.reshape(16)).max(axis=1) <= POSE_STEP).any():
            out.append("colliding pair poses")
            break
    return out, measurement_key(source, config)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data_dir", type=Path, help="folder of the rebuilt data set files")
    parser.add_argument("cache_dir", type=Path, help="folder of cached measurements (*.json)")
    parser.add_argument("--lift", default=None, help="the records' lift protocol YAML")
    args = parser.parse_args(argv)
    try:
        lift = resolve_lift_config(args.lift)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: --lift: {error}", file=sys.stderr)
        return 2
    records = sorted(args.cache_dir.glob("*.json"))
    if not records:
        print(f"error: '{args.cache_dir}' holds no cached measurements (*.json)", file=sys.stderr)
        return 2
    left = 0
    for cache in records:
        data = json.loads(cache.read_text())
        old_key = data.get("key", {})
        if old_key.get("version") == CACHE_VERSION:
            print(f"{cache.stem}: already version {CACHE_VERSION}")
            continue
        path = args.data_dir / f"{cache.stem}.h5"
        if not path.is_file():
            print(f"{cache.stem}: left as it is: no data set file '{path}'")
            left += 1
            continue
        record = ObjectMeasurements.from_json(data)
        differ, key = differences(record, old_key, path, lift)
        if differ:
            print(f"{cache.stem}: left as it is: {', '.join(differ)} differ")
            left += 1
            continue
        rekeyed = dataclasses.replace(record, key=key)
        write_text_atomic(cache, json_text(rekeyed.to_json(), indent=None))
        print(f"{cache.stem}: rekeyed (checked against '{path}')")
    print(f"{len(records) - left} of {len(records)} records rekeyed", file=sys.stderr)
    return 1 if left else 0


def history_checkpoints(wanted: set[str]) -> dict[str, dict]:
    """sha256 of a checkpoint's bytes -> its record, for the ``wanted`` digests among every
    ``learning/checkpoints/*.pt`` this repository's history holds (trusted: unpickled in full)."""
    import torch

    def git(*args: str) -> bytes:
        return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True).stdout

    commits = git("log", "--format=%H", "--", "learning/checkpoints/").decode().split()
    blobs = set()
    for commit in commits:
        for line in git("ls-tree", commit, "learning/checkpoints/").decode().splitlines():
            meta, path = line.split("\t")
            if path.endswith(".pt"):
                blobs.add(meta.split()[2])
    found = {}
    for blob in sorted(blobs):
        content = git("cat-file", "blob", blob)
        sha = hashlib.sha256(content).hexdigest()
        if sha in wanted:
            found[sha] = torch.load(io.BytesIO(content), map_location="cpu", weights_only=False)
    return found


def rekey_chamfer(data: dict, history: dict[str, dict]) -> tuple[str, dict | None]:
    """(what differs or "", the new key) of a Chamfer record keyed by checkpoint bytes."""
    from learning.held_out import chamfer_key, record_digest
    from learning.registry import shipped_checkpoint

    old = data["key"]
    if old["checkpoint"] not in history:
        return f"no checkpoint of sha256 {old['checkpoint'][:12]} in the history", None
    key = chamfer_key(shipped_checkpoint(data["method"].split("_")[0]), seed=old["seed"])
    if record_digest(history[old["checkpoint"]]) != key["checkpoint"]:
        return "the shipped checkpoint's weights or config", None
    return "", key


@functools.cache
def _cgdf_config():
    """The shipped CGDF checkpoint's config: the held-out regions are on its cloud."""
    import learning
    from learning.registry import shipped_checkpoint

    return learning.load_checkpoint(shipped_checkpoint("cgdf"))[1]


def rekey_evaluation(data: dict, method: str, path: Path, *, lift: bool) -> tuple[str, dict | None]:
    """(what differs or "", the new key) of an evaluation record keyed by its file's bytes."""
    from drake_grasp.evaluation.evaluate import evaluate_file
    from drake_grasp.evaluation.held_out import evaluation_key, regions_digest
    from learning.held_out import SINGLE_METHODS, held_out_regions

    if not path.is_file():
        return f"no grasp file '{path}'", None
    old = data["key"]
    source = load_source(path)
    config = _cgdf_config()
    obj = SimpleNamespace(category=source.data.category, object_seed=source.data.object_seed)
    regions = held_out_regions(obj, config, old["seed"])
    regions = regions[:1] if method in SINGLE_METHODS else regions
    if regions_digest(regions) != old["regions"]:
        return "target regions", None
    metrics = tuple(m for m in ("fce", "gcr", "gsr", "tg") if lift or m != "gsr")
    row = evaluate_file(path, metrics=metrics, target_regions=regions, seed=old["seed"], workers=1)
    differ = [] if row.pairs_in_file == data["pairs"] else ["pairs"]
    for m in metrics:
        rate, stored = row.rates[m], data["rates"][m]
        here = (rate.computed, rate.count if rate.computed else None, rate.total)
        there = (stored["computed"], stored["count"] if stored["computed"] else None)
        if here[:2] != there or (rate.computed and rate.total != stored["total"]):
            differ.append(f"{m} {stored['count']}/{stored['total']} -> {rate.count}/{rate.total}")
        elif dict(row.failures.get(m, {})) != dict(data["failures"].get(m, {})):
            differ.append(f"{m} failures")
    if differ:
        return ", ".join(differ), None
    return "", evaluation_key(path, regions, seed=old["seed"])


def held_out_main(argv: list[str]) -> int:
    """The ``held-out`` step (module docstring); exit status 0, or 1 when a record was left."""
    from drake_grasp.evaluation.held_out import EVALUATION_VERSION
    from learning.held_out import CHAMFER_VERSION

    parser = argparse.ArgumentParser(prog="migrate_measurement_keys.py held-out")
    parser.add_argument("outs", nargs="+", type=Path, help="folders holding evaluations/")
    parser.add_argument("--files", required=True, type=Path, help="FILES/METHOD/STEM.h5")
    parser.add_argument("--lift", action="store_true", help="lift every pair again (GSR)")
    args = parser.parse_args(argv)
    paths = sorted(p for out in args.outs for p in (out / "evaluations").glob("*/*.json"))
    records = {p: json.loads(p.read_text()) for p in paths}
    chamfer = {p for p, r in records.items() if "chamfer_m" in r}
    history = history_checkpoints({records[p]["key"]["checkpoint"] for p in chamfer})
    left = 0
    for path, data in records.items():
        name = f"{path.parent.name}/{path.stem}"
        current = CHAMFER_VERSION if path in chamfer else EVALUATION_VERSION
        if data["key"].get("version") == current:
            print(f"{name}: already version {current}")
            continue
        if path in chamfer:
            differ, key = rekey_chamfer(data, history)
        else:
            grasp_file = args.files / path.parent.name / f"{path.stem}.h5"
            differ, key = rekey_evaluation(data, path.parent.name, grasp_file, lift=args.lift)
        if key is None:
            print(f"{name}: left as it is: {differ} differ", flush=True)
            left += 1
            continue
        write_text_atomic(path, json_text(data | {"key": key}, indent=2) + "\n")
        print(f"{name}: rekeyed", flush=True)
    print(f"{len(records) - left} of {len(records)} records rekeyed", file=sys.stderr)
    return 1 if left else 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["held-out"]:
        sys.exit(held_out_main(sys.argv[2:]))
    sys.exit(main())
