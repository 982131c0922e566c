"""The force-closure label of lifted pairs under other contact models and squeeze bounds.

Reads a lift experiment's measurements (``OUT/<protocol>/objects/*.json``: which kept pairs of
each data set file were lifted, and whether they held), recomputes each lifted pair's contacts
under each contact model (the pressed patch, the default ``SceneConfig``; fixed bands
``--bands``, m) and its `physical` label under each squeeze bound, and prints the label's
agreement with the lift: pooled, on each half of the objects (``--half-a`` names one half, the
other files the other), the hold rate of pairs labelled stable, and the disagreements by kind
(issue 23, item 3):

* ``vertical``: a gripper's closing axis within 30 degrees of vertical (the lower finger carries
  the weight);
* ``far_com``: the centre of mass more than ``--far-com`` m from the line between the two grasp
  centres.

Squeeze bounds (``--squeeze``): ``finger`` (the library's `physical` preset, f_n <= F per
finger) and ``gripper_sum`` (f_n1 + f_n2 <= 2 F per gripper, what the mimic-coupled simulated
gripper squeezes in total; solved here by a MathematicalProgram variant of the reference SOCP).

``--models`` adds labels on the pressed-patch contacts under other contact models
(``contact_models.ContactModel``), each written SQUEEZE[+torsion][+tilt|+object_tilt][+kern]:
SQUEEZE one of ``finger``, ``normal_sum``, ``axial_sum``, ``axial_equal``; ``torsion`` the soft
finger's torque about the normal; ``tilt`` the patch's moments about its tangent axes at the
rotation the lift tolerates, each contact on its own (``object_tilt``: all four from one
rotation of the object; ``+kern`` keeps each centre of pressure within its patch's kern, where
the patch does not lift off). The tolerated rotation is ``label_fidelity.tolerated_rotation``:
min(rotation_tolerance, translation_tolerance / d) of the default ``LiftConfig``, d the centre
of mass's distance from the line between the grasp centres, divided by ``--step-peak`` (the
lift removes the weight-cancelling force at once, and a lightly damped elastic support under a
step load peaks at twice its static deflection).

With ``--loads LIFT_YAML`` (the protocol the pairs were lifted under, e.g.
``analysis/lift_protocol_disturbed.yaml``) every ``--models`` label is also computed under the
loads that protocol puts on the object (``label_fidelity.protocol_loads``: the weight, the
weight with the lift's speed-up, and each disturbance pulse at its peak in the lift's own seeded
direction), model "MODEL, protocol loads": stable when it balances each of them.

With ``--closed-pose`` the contacts are also computed at the grippers' poses relative to the
object at the end of the simulated closing (``LiftSimulator.closed_contacts``; the closing
pushes the free object), model "pressed at closed pose": what the label would say if it knew
where the closing leaves the object, which separates the static model's errors from the
closing's.

Usage: PYTHONPATH=. python analysis/relabel_lifted_pairs.py LIFT_OUT [--protocol default]
           [--bands 1e-4 1e-3] [--squeeze finger gripper_sum] [--half-a NAME ...] [--json F]
           [--closed-pose] [--models axial_equal+torsion finger+tilt ...] [--loads LIFT_YAML]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.contact_models import SQUEEZES as MODEL_SQUEEZES
from drake_grasp.evaluation.contact_models import ContactModel, gripper_sum_stable
from drake_grasp.evaluation.label_fidelity import (
    closed_poses,
    com_distance,
    model_labels,
    model_name,
    protocol_loads,
)
from drake_grasp.evaluation.measurements import resolve_lift_config
from drake_grasp.evaluation.sources import load_source
from drake_grasp.files import write_text_atomic
from drake_grasp.scene import GraspScene, SceneConfig
from drake_grasp.stability import force_closure
from drake_grasp.stability.presets import resolve_physics

SQUEEZES = ("finger", "gripper_sum")
VERTICAL_COSINE = np.cos(np.radians(30.0))


def parse_model(text: str) -> ContactModel:
    """A ``--models`` entry, SQUEEZE[+torsion][+tilt]."""
    squeeze, *extras = text.split("+")
    tilts = {"tilt": "contact", "object_tilt": "object"}
    if squeeze not in MODEL_SQUEEZES or not set(extras) <= {"torsion", "kern", *tilts}:
        raise argparse.ArgumentTypeError(
            f"--models {text!r}: expected one of {MODEL_SQUEEZES}, then +torsion, +tilt or "
            "+object_tilt"
        )
    tilt = next((tilts[e] for e in extras if e in tilts), None)
    centre = "kern" if "kern" in extras else "patch"
    return ContactModel(squeeze=squeeze, torsion="torsion" in extras, tilt=tilt, centre=centre)


def kinds(source, X_WG: np.ndarray, spec_offsets, far_com: float) -> dict[str, np.ndarray]:
    """(N,) flags of the pairs: a vertical pinch, the com far from the grasps' line."""
    vertical = (np.abs(X_WG[:, :, 2, 0]) > VERTICAL_COSINE).any(axis=1)
    distance = com_distance(source, X_WG, spec_offsets)
    return {"vertical": vertical, "far_com": distance > far_com}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("lift_out", type=Path, help="a lift experiment's --out folder")
    parser.add_argument("--protocol", default="default")
    parser.add_argument("--bands", type=float, nargs="*", default=[1.0e-4, 1.0e-3])
    parser.add_argument("--squeeze", nargs="+", choices=SQUEEZES, default=["finger"])
    parser.add_argument("--half-a", nargs="*", default=None, help="object names of half A")
    parser.add_argument("--far-com", type=float, default=0.1, help="m")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--closed-pose", action="store_true")
    parser.add_argument("--models", type=parse_model, nargs="*", default=[])
    parser.add_argument(
        "--step-peak", type=float, default=2.0, help="peak over static tilt under the step load"
    )
    parser.add_argument(
        "--loads",
        type=Path,
        default=None,
        help="LiftConfig YAML of the protocol: --models also under its loads",
    )
    args = parser.parse_args(argv)
    records_dir = args.lift_out / args.protocol / "objects"
    records = sorted(records_dir.glob("*.json"))
    if not records:
        print(f"{records_dir}: no measurements (run analysis/lift_experiment.py)", file=sys.stderr)
        return 2
    lift = None if args.loads is None else resolve_lift_config(args.loads)
    names = [json.loads(r.read_text())["name"] for r in records]
    half_a = set(args.half_a) if args.half_a is not None else set(names[::2])
    models: list[float | None] = [None, *args.bands]
    rows = []  # one per lifted pair
    for record_path in records:
        record = json.loads(record_path.read_text())
        source = load_source(record["file"])
        index = np.asarray(record["sim_index"], int)
        X_WG = source.data.X_WG[index]
        held = np.asarray(record["sim_gsr"], bool)
        labels = {}
        for band in models:
            scene = GraspScene(
                source.obj, source.gripper_names, config=SceneConfig(contact_band=band)
            )
            c = scene.contacts(X_WG)
            physics = resolve_physics(source.obj, source.preset, grippers=scene.grippers)
            for squeeze in args.squeeze:
                name = f"{model_name(band)}, {squeeze}"
                if squeeze == "finger":
                    stable = force_closure(c.points, c.normals, source.obj, physics=physics).stable
                else:
                    stable = gripper_sum_stable(c.points, c.normals, physics)
                labels[name] = stable
        if args.models:
            # The lifted kept pairs are the first episodes of the file's lift batch.
            loads = None
            if lift is not None:
                seed, episodes = record["key"]["seed"], np.arange(len(index))
                loads = protocol_loads(lift, physics.mass, physics.gravity, seed, episodes)
            labels.update(
                model_labels(source, X_WG, args.models, args.step_peak, "pressed", loads=loads)
            )
        if args.closed_pose:
            X_OG = closed_poses(source, X_WG)
            c = GraspScene(source.obj, source.gripper_names).contacts(X_OG)
            # Where the closing pushed the object out of a gripper's reach, no label can hold.
            found = c.found.all(axis=1)
            stable = np.zeros(len(X_WG), bool)
            if found.any():
                stable[found] = force_closure(
                    c.points[found], c.normals[found], source.obj, physics=physics
                ).stable
            labels["pressed at closed pose, finger"] = stable
            if args.models:
                closed = model_labels(
                    source, X_OG[found], args.models, args.step_peak, "pressed at closed pose"
                )
                for name, value in closed.items():
                    labels[name] = np.zeros(len(X_WG), bool)
                    labels[name][found] = value
        flags = kinds(source, X_WG, [g.tcp_offset for g in scene.grippers], args.far_com)
        for i in range(len(index)):
            rows.append(
                {
                    "object": record["name"],
                    "half": "A" if record["name"] in half_a else "B",
                    "mass": record["mass"],
                    "held": bool(held[i]),
                    "reason": record["sim_reason"][i],
                    "file_label": bool(record["sim_label"][i]),
                    **{k: bool(v[i]) for k, v in flags.items()},
                    **{name: bool(v[i]) for name, v in labels.items()},
                }
            )
        print(f"{record['name']}: {len(index)} lifted pairs", file=sys.stderr)
    held = np.array([r["held"] for r in rows])
    half = np.array([r["half"] for r in rows])
    print(f"{len(rows)} lifted pairs of {len(records)} objects; half A: {sorted(half_a)}")
    print(
        f"{'model':28s} {'agreement':>16s} {'half A':>16s} {'half B':>16s} "
        f"{'stable held':>16s} {'false stable':>12s} {'false unstable':>14s}"
    )
    model_names = [k for k in rows[0] if k.startswith(("pressed", "band"))]
    for name in ["file_label", *model_names]:
        label = np.array([r[name] for r in rows])
        agree = label == held

        def rate(mask, agree=agree):
            return f"{100 * agree[mask].mean():.1f} ({agree[mask].sum()}/{mask.sum()})"

        stable_held = f"{100 * held[label].mean():.1f} ({held[label].sum()}/{label.sum()})"
        print(
            f"{name:28s} {rate(np.ones(len(rows), bool)):>16s} {rate(half == 'A'):>16s} "
            f"{rate(half == 'B'):>16s} {stable_held:>16s} {int((label & ~held).sum()):>12d} "
            f"{int((~label & held).sum()):>14d}"
        )
        for kind in ("vertical", "far_com"):
            flag = np.array([r[kind] for r in rows])
            print(
                f"    {kind:10s}: {flag.sum()} pairs; false stable "
                f"{int((label & ~held & flag).sum())}, false unstable "
                f"{int((~label & held & flag).sum())}"
            )
    if args.json is not None:
        write_text_atomic(args.json, json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
