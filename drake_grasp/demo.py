"""The README's main job: a grasp scene on an embedded object, one dual-arm pair, its contacts.

Steps: build a library object, put it and two grippers into one Drake scene, draw antipodal
candidates for each gripper, keep those that close on the object without collisions (exact
queries on the true mesh), pick the pair whose grasp centres lie farthest apart and do not
collide with each other, print its contacts and collision flags, and draw it.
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
from drake_grasp.visualization import render_grasp_pairs


@dataclass(frozen=True)
class DemoResult:
    """What the demo found and wrote.

    Attributes:
        X_WG: (2, 4, 4) the chosen pair's gripper poses in W.
        contacts: the pair's contacts.
        picture: path of the written picture.
        summary: path of the JSON summary.
    """

    X_WG: np.ndarray
    contacts: Contacts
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
    X_WG = _farthest_collision_free_pair(scene, *graspable)
    contacts = scene.contacts(X_WG)
    _print_pair(contacts)
    picture = render_grasp_pairs(
        obj.mesh,
        specs,
        X_WG[None],
        out_dir / "pair.png",
        labels=["collision-free"],
        contact_points_W=contacts.points,
        title=f"{obj.name}: dual-arm pair",
    )
    summary = out_dir / "pair.json"
    summary.write_text(json.dumps(_summary(obj, specs, X_WG, contacts), indent=2))
    print(f"wrote {picture} and {summary} ({time.perf_counter() - start:.1f} s)")
    return DemoResult(X_WG=X_WG, contacts=contacts, picture=picture, summary=summary)


def _farthest_collision_free_pair(scene: GraspScene, left: np.ndarray, right: np.ndarray):
    if len(left) == 0 or len(right) == 0:
        raise RuntimeError("no graspable single-arm candidate; draw more surface points")
    tcp = [scene.grippers[a].tcp_offset for a in (0, 1)]
    c_left = left[:, :3, 3] + tcp[0] * left[:, :3, 2]
    c_right = right[:, :3, 3] + tcp[1] * right[:, :3, 2]
    distance = np.linalg.norm(c_left[:, None] - c_right[None], axis=2)
    for flat in np.argsort(-distance, axis=None)[:50]:
        i, j = np.unravel_index(flat, distance.shape)
        X_WG = np.stack([left[i], right[j]])
        if scene.contacts(X_WG).graspable[0]:
            return X_WG
    raise RuntimeError("the 50 farthest pairs all collide; draw more surface points")


def _print_pair(contacts: Contacts) -> None:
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


def _summary(obj, specs, X_WG, contacts: Contacts) -> dict:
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
    }
