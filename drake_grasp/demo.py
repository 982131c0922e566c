"""The README's main job: a grasp scene on an embedded object, one dual-arm pair, its contacts.

Steps: build a library object, put it and two grippers into one Drake scene, draw antipodal
candidates for each gripper, keep those that close on the object without collisions (exact
queries on the true mesh), pick the pair whose grasp centres lie farthest apart, do not collide
with each other and hold the object by force closure (the ``physical`` preset: the object's mass
and mu, each gripper's grip force), print its contacts, collision flags and force-closure
residual, and draw it.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_grasp.grippers import load_gripper
from drake_grasp.objects import load_object
from drake_grasp.sampling import antipodal_candidate_poses
from drake_grasp.scene import Contacts, GraspScene
from drake_grasp.stability import ForceClosureResult, force_closure
from drake_grasp.visualization import render_grasp_pairs


@dataclass(frozen=True)
class DemoResult:
    """What the demo found and wrote.

    Attributes:
        X_WG: (2, 4, 4) the chosen pair's gripper poses in W.
        contacts: the pair's contacts.
        stability: the pair's force-closure result (``physical`` preset).
        picture: path of the written picture.
        summary: path of the JSON summary.
    """

    X_WG: np.ndarray
    contacts: Contacts
    stability: ForceClosureResult
    picture: Path
    summary: Path


def run_demo(
    out_dir: str | Path,
    *,
    object_name: str = "bucket",
    grippers: tuple[str, str] = ("panda_hand", "robotiq_2f85"),
    seed: int = 0,
    num_surface_points: int = 150,
) -> DemoResult:
    """Runs the demo and writes ``pair.png`` and ``pair.json`` into ``out_dir``.

    Args:
        out_dir: output folder (created).
        object_name: library object to grasp.
        grippers: (left, right) gripper names; they may differ.
        seed: seed for the object and the candidates.
        num_surface_points: surface points drawn per gripper for candidates.

    Raises:
        RuntimeError: no collision-free pair was found (try more surface points).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    obj = load_object(object_name, seed=seed)
    specs = tuple(load_gripper(g) for g in grippers)
    scene = GraspScene(obj, grippers=specs)
    print(
        f"object {obj.name}: {len(obj.mesh.faces)} faces, {obj.mass:.2f} kg, grippers "
        f"{specs[0].name} + {specs[1].name}; scene built in {time.perf_counter() - start:.2f} s"
    )

    graspable = []
    for arm, spec in enumerate(specs):
        candidates = antipodal_candidate_poses(
            obj.mesh, spec, num_surface_points=num_surface_points, seed=seed + arm
        )
        singles = scene.single_contacts(candidates, arm=arm)
        ok = singles.found[:, arm] & ~singles.object_collision[:, arm]
        graspable.append(candidates[ok])
        print(
            f"{spec.name}: {ok.sum()} of {len(candidates)} candidates close on the object "
            f"without collision"
        )
    X_WG = _farthest_stable_pair(scene, *graspable)
    contacts = scene.contacts(X_WG)
    stability = force_closure(contacts.points, contacts.normals, obj, grippers=specs)
    _print_pair(contacts, stability)
    picture = render_grasp_pairs(
        obj.mesh,
        specs,
        X_WG[None],
        out_dir / "pair.png",
        labels=["stable" if stability.stable[0] else "collision-free"],
        contact_points_W=contacts.points,
        title=f"{obj.name}: dual-arm pair",
    )
    summary = out_dir / "pair.json"
    summary.write_text(json.dumps(_summary(obj, specs, X_WG, contacts, stability), indent=2))
    print(f"wrote {picture} and {summary} ({time.perf_counter() - start:.1f} s)")
    return DemoResult(
        X_WG=X_WG, contacts=contacts, stability=stability, picture=picture, summary=summary
    )


def _farthest_stable_pair(scene: GraspScene, left: np.ndarray, right: np.ndarray):
    """The collision-free pair with the farthest grasp centres that holds by force closure
    (the first collision-free one of the farthest 200 if none of them holds)."""
    if len(left) == 0 or len(right) == 0:
        raise RuntimeError("no graspable single-arm candidate; draw more surface points")
    tcp = [scene.grippers[a].tcp_offset for a in (0, 1)]
    c_left = left[:, :3, 3] + tcp[0] * left[:, :3, 2]
    c_right = right[:, :3, 3] + tcp[1] * right[:, :3, 2]
    distance = np.linalg.norm(c_left[:, None] - c_right[None], axis=2)
    order = np.argsort(-distance, axis=None)[:200]
    i, j = np.unravel_index(order, distance.shape)
    X_WG = np.stack([left[i], right[j]], axis=1)
    contacts = scene.contacts(X_WG)
    ok = contacts.graspable
    if not ok.any():
        raise RuntimeError("the 200 farthest pairs all collide; draw more surface points")
    stable = np.zeros(len(X_WG), bool)
    stable[ok] = force_closure(
        contacts.points[ok], contacts.normals[ok], scene.obj, grippers=scene.grippers
    ).stable
    return X_WG[np.argmax(stable) if stable.any() else np.argmax(ok)]


def _print_pair(contacts: Contacts, stability: ForceClosureResult) -> None:
    names = ["left finger 1", "left finger 2", "right finger 1", "right finger 2"]
    for k, name in enumerate(names):
        p, n = contacts.points[0, k], contacts.normals[0, k]
        print(
            f"  {name:15s} p_WC = [{p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}] m   "
            f"n_WC = [{n[0]:+.3f} {n[1]:+.3f} {n[2]:+.3f}]"
        )
    print(
        f"  widths {contacts.widths[0, 0]:.4f} m, {contacts.widths[0, 1]:.4f} m; "
        f"palm collision {contacts.palm_collision[0].tolist()}, finger collision "
        f"{contacts.finger_collision[0].tolist()}, gripper-gripper collision "
        f"{bool(contacts.gripper_collision[0])}"
    )
    print(
        f"  force closure (physical preset): {stability.status[0]}, residual "
        f"{stability.residual[0]:.2e} N, grasp-matrix rank {int(stability.rank[0])}"
    )


def _summary(obj, specs, X_WG, contacts: Contacts, stability: ForceClosureResult) -> dict:
    return {
        "object": obj.name,
        "grippers": [s.name for s in specs],
        "X_WG": X_WG.tolist(),
        "contact_points": contacts.points[0].tolist(),
        "contact_normals": contacts.normals[0].tolist(),
        "widths": contacts.widths[0].tolist(),
        "palm_collision": contacts.palm_collision[0].tolist(),
        "finger_collision": contacts.finger_collision[0].tolist(),
        "gripper_collision": bool(contacts.gripper_collision[0]),
        "force_closure": {
            "preset": "physical",
            "status": str(stability.status[0]),
            "residual_N": float(stability.residual[0]),
            "contact_forces_N": stability.forces[0].tolist(),
        },
    }
