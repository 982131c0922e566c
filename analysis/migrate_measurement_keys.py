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
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import sys
from pathlib import Path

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


if __name__ == "__main__":
    sys.exit(main())
