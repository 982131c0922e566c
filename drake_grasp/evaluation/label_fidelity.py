"""How well the force-closure label's physics matches the lift simulation's (issue 23).

Measurements behind ``analysis/contact_patches_vs_simulation.py`` and
``analysis/relabel_lifted_pairs.py``:

* :func:`patches_against_simulation`: each finger's contact patch (``GraspScene.contact_patches``)
  under a contact model against the simulation's own hydroelastic contact surface once the
  fingers have closed (``LiftSimulator.closed_contacts``): distance from the label's contact
  point to the simulated centre of pressure, between area centroids, and the area ratio;
* :func:`closed_poses`: the grippers' poses relative to the object at the end of the simulated
  closing (the closing pushes the free object), for labels computed where the closing leaves it;
* :func:`model_labels`: the label of lifted pairs under variants of its contact model
  (:mod:`drake_grasp.evaluation.contact_models`), the tilt limited to the rotation the lift
  tolerates (:func:`tolerated_rotation`), under the weight or under every load a lift protocol
  puts on the object (:func:`protocol_loads`);
* :func:`perturbed_lift`: the lift again with each gripper's pose moved slightly, for the
  agreement the lift has with itself (a ceiling for any label read from the poses).
"""

from __future__ import annotations

import numpy as np

from drake_grasp.evaluation.contact_models import ContactModel, model_stable, pair_patches
from drake_grasp.evaluation.sources import EvaluationSource
from drake_grasp.poses import grasp_centers
from drake_grasp.scene import GraspScene, SceneConfig
from drake_grasp.simulation import LiftConfig, LiftResult, LiftSimulator, simulate_lift
from drake_grasp.simulation.simulate_lift import disturbance_directions
from drake_grasp.stability.object_tilt import STEP_PEAK
from drake_grasp.stability.presets import resolve_physics

QUANTITIES = ("point_to_pressure", "centroid", "area_ratio", "at_rest")
"""Per pad: label point to the simulated centre of pressure (m) and area centroid to the simulated
centroid (m), both at the closed pose; patch area over the simulated area; and the label point
at the stored (rest) pose to the simulated centre of pressure (m)."""


def model_name(band: float | None) -> str:
    """The contact model's name: "pressed" (the default), or the band in millimetres."""
    return "pressed" if band is None else f"band {band * 1e3:g} mm"


def patches_against_simulation(
    source: EvaluationSource, index: np.ndarray, bands: list[float | None]
) -> tuple[dict[str, dict[str, list[float]]], int]:
    """Per contact model and quantity (:data:`QUANTITIES`), one value per pad that touches.

    Args:
        source: a loaded data set file.
        index: (K,) the kept pairs to close.
        bands: the contact models: None for the pressed patch, a number for a fixed band (m).

    Returns:
        {model name: {quantity: values}}, and how many pairs overlapped the object when open
        (not closed).
    """
    scenes = {
        model_name(b): GraspScene(
            source.obj, source.gripper_names, config=SceneConfig(contact_band=b)
        )
        for b in bands
    }
    simulator = LiftSimulator(source.obj, next(iter(scenes.values())).grippers)
    rows = {name: {q: [] for q in QUANTITIES} for name in scenes}
    skipped = 0
    for i in np.asarray(index, int):
        X_WG = source.data.X_WG[i]
        closed = simulator.closed_contacts(X_WG)
        if closed is None:
            skipped += 1
            continue
        for name, scene in scenes.items():
            at_rest = scene.contact_patches(X_WG)
            for k, patch in enumerate(scene.contact_patches(closed.X_OG)):
                if patch is None or not closed.touching[k] or patch.area <= 0.0:
                    continue
                row = rows[name]
                row["point_to_pressure"].append(float(np.linalg.norm(patch.p_WC - closed.p_OCp[k])))
                row["centroid"].append(float(np.linalg.norm(patch.p_WPcm - closed.p_OSc[k])))
                row["area_ratio"].append(float(patch.area / closed.area[k]))
                if at_rest[k] is not None:
                    row["at_rest"].append(float(np.linalg.norm(at_rest[k].p_WC - closed.p_OCp[k])))
    return rows, skipped


def closed_poses(source: EvaluationSource, X_WG: np.ndarray) -> np.ndarray:
    """(N, 2, 4, 4) X_OG: the grippers in the object's frame at the end of the simulated closing
    of each (2, 4, 4) pair of ``X_WG`` (the pose itself where the open grippers overlap)."""
    scene = GraspScene(source.obj, source.gripper_names)
    simulator = LiftSimulator(source.obj, scene.grippers)
    closed = [simulator.closed_contacts(X) for X in X_WG]
    return np.stack([X if c is None else c.X_OG for X, c in zip(X_WG, closed, strict=True)])


def com_distance(source: EvaluationSource, X_WG: np.ndarray, tcp_offsets) -> np.ndarray:
    """(N,) the centre of mass's distance from the segment between the two grasp centres, m.

    Args:
        source: the data set file (its object's ``com`` in W).
        X_WG: (N, 2, 4, 4) the pairs' gripper poses.
        tcp_offsets: the (left, right) grippers' grasp-centre offsets along z_G, m.
    """
    p_WT = np.stack([grasp_centers(X_WG[:, arm], tcp_offsets[arm]) for arm in range(2)], axis=1)
    com = np.asarray(source.obj.com, float)
    a, d = p_WT[:, 0], p_WT[:, 1] - p_WT[:, 0]
    s = np.clip(((com - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + s[:, None] * d - com, axis=1)


def tolerated_rotation(
    X_WG: np.ndarray, scene: GraspScene, step_peak: float = STEP_PEAK
) -> np.ndarray:
    """(N,) the object's static rotation relative to the grippers that the default lift
    tolerates, rad, over `step_peak` (the label's, ``GraspScene.tolerated_rotation``, has
    ``object_tilt.STEP_PEAK``: the peak over the static deflection of a lightly damped elastic
    support under the step load the lift applies)."""
    return scene.tolerated_rotation(X_WG) * (STEP_PEAK / step_peak)


def protocol_loads(
    lift: LiftConfig, mass: float, gravity: float, seed: int, episodes: np.ndarray
) -> np.ndarray:
    """(K, L, 6) the wrenches a lift protocol puts on the object of K episodes, about its centre
    of mass, [force (N); moment (N m)] in W, each a quasi-static load the grasp must balance:

    * the weight, m g along -z (the hold);
    * the weight and the inertia of the lift's speed-up, m (g + a) along -z (``lift_acceleration``
      a; the slow-down lightens the load);
    * with a ``disturbance``, the weight and each pulse at its peak: a force
      ``force_fraction`` m g along the episode's seeded direction and a torque
      ``torque_fraction`` m g ``lever_arm`` about its seeded axis (the simulation's own
      ``disturbance_directions`` of ``(seed, episode)``).

    Args:
        lift: the protocol; a shake is not a quasi-static load and is refused.
        mass: kg, the lifted load (the object's own mass: ``LoadConfig`` mode "object").
        gravity: m/s^2.
        seed: the lift's seed (the measurements' ``seed``).
        episodes: (K,) the pairs' indices in the lifted batch.
    """
    if lift.shake is not None:
        raise ValueError("protocol_loads: a shake is not a quasi-static load (no label models it)")
    if lift.load.mode != "object":
        raise ValueError(f"protocol_loads: LoadConfig mode {lift.load.mode!r} is not modelled")
    weight = mass * gravity
    down = np.array([0.0, 0.0, -1.0])
    loads = [np.concatenate([weight * down, np.zeros(3)])]
    loads.append(np.concatenate([mass * (gravity + lift.lift_acceleration) * down, np.zeros(3)]))
    out = np.tile(np.stack(loads), (len(episodes), 1, 1))
    disturbance = lift.disturbance
    if disturbance is None:
        return out
    directions = disturbance_directions(disturbance, seed, np.asarray(episodes))  # (K, P, 2, 3)
    force = disturbance.force_fraction * weight * directions[:, :, 0]
    torque = disturbance.torque_fraction * weight * disturbance.lever_arm * directions[:, :, 1]
    pulses = np.concatenate([force, torque], axis=-1) + loads[0]
    return np.concatenate([out, pulses], axis=1)


def model_labels(
    source: EvaluationSource,
    X_WG: np.ndarray,
    models: list[ContactModel],
    step_peak: float,
    prefix: str,
    *,
    loads: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """{"PREFIX, MODEL NAME": (N,) label} of the pairs X_WG (poses relative to the object at
    rest) under each contact model on pressed-patch contacts, the tilt limited to
    :func:`tolerated_rotation`, the pair stable when it balances the weight; with ``loads``
    ((N, L, 6), :func:`protocol_loads`) also "PREFIX, MODEL NAME, protocol loads", stable when
    it balances each of them (the same contacts and patches)."""
    names = [model.name for model in models]
    if loads is not None:
        names += [f"{name}, protocol loads" for name in names]
    if not len(X_WG):
        return {f"{prefix}, {name}": np.zeros(0, bool) for name in names}
    scene = GraspScene(source.obj, source.gripper_names)
    c = scene.contacts(X_WG)
    physics = resolve_physics(source.obj, source.preset, grippers=scene.grippers)
    patches = pair_patches(scene, X_WG, tolerated_rotation(X_WG, scene, step_peak))
    labels = [model_stable(c.points, c.normals, physics, model, patches) for model in models]
    if loads is not None:
        labels += [
            model_stable(c.points, c.normals, physics, model, patches, loads=loads)
            for model in models
        ]
    return {f"{prefix}, {name}": label for name, label in zip(names, labels, strict=True)}


def perturbed_poses(
    X_WG: np.ndarray, translation: float, rotation: float, rng: np.random.Generator
) -> np.ndarray:
    """(N, 2, 4, 4) each gripper pose moved by its own random rigid motion: a translation of
    length `translation` (m) and a rotation by `rotation` (rad) about its origin, both along
    uniformly random directions, for the lift's sensitivity to the grasp pose."""
    X_WG = np.array(X_WG, float)
    shape = X_WG.shape[:-2]
    t = rng.normal(size=shape + (3,))
    t *= translation / np.linalg.norm(t, axis=-1, keepdims=True)
    axis = rng.normal(size=shape + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    # Rodrigues: R = I + sin(a) [k]x + (1 - cos(a)) [k]x^2.
    K = np.zeros(shape + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    R = np.eye(3) + np.sin(rotation) * K + (1.0 - np.cos(rotation)) * K @ K
    X_WG[..., :3, :3] = R @ X_WG[..., :3, :3]
    X_WG[..., :3, 3] += t
    return X_WG


def perturbed_lift(
    source: EvaluationSource,
    index: np.ndarray,
    *,
    translation: float,
    rotation: float,
    seed: int = 0,
    workers: int = 1,
) -> LiftResult:
    """The lift of the kept pairs `index` with each gripper's pose perturbed
    (:func:`perturbed_poses`, default ``LiftConfig``): its agreement with the unperturbed lift
    bounds how well any label that reads the poses only to this precision can agree with it."""
    scene = GraspScene(source.obj, source.gripper_names)
    rng = np.random.default_rng(seed)
    X_WG = perturbed_poses(source.data.X_WG[np.asarray(index, int)], translation, rotation, rng)
    return simulate_lift(scene, X_WG, workers=workers)
