"""One pair's lift episode, optionally drawn in Meshcat and recorded (replayable, or as HTML)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from drake_grasp.files import write_text_atomic
from drake_grasp.grippers import GripperSpec
from drake_grasp.simulation.lift_protocol import LiftConfig, LiftResult
from drake_grasp.simulation.lift_simulator import LiftSimulator
from drake_grasp.simulation.simulate_lift import disturbance_directions, shake_axes


def simulate_pair(
    obj,
    grippers: tuple[GripperSpec, GripperSpec],
    X_WG: np.ndarray,
    *,
    meshcat=None,
    config: LiftConfig | None = None,
    seed: int = 0,
    index: int = 0,
    capacity: float | None = None,
) -> LiftResult:
    """Lifts one pair; with ``meshcat`` the episode is drawn there and recorded.

    The episode is the one ``simulate_lift(scene, X_WG_all, seed=seed)`` runs for pair
    ``index`` of ``X_WG_all`` (the index seeds the optional shake axis), so its outcome is the
    same.

    Args:
        obj: the object (``GraspObject``).
        grippers: (left, right) gripper specs.
        X_WG: (2, 4, 4) poses of the left and right gripper frames G in W.
        meshcat: a ``pydrake.geometry.Meshcat`` whose recording replays the episode, or None.
        config: the lift protocol (``LiftConfig()`` by default).
        seed: the batch seed of the episode.
        index: the pair's index in its batch.
        capacity: kg, the pair's capacity, for a config whose load is a fraction of it.

    Returns:
        The episode's ``LiftResult`` (one entry).
    """
    config = config or LiftConfig()
    masses = None
    if config.load.mode != "object":
        masses = config.load.masses(float(obj.mass), 1, None if capacity is None else [capacity])
    disturbances = None
    if config.disturbance is not None:
        disturbances = disturbance_directions(config.disturbance, seed, np.array([index]))
    simulator = LiftSimulator(obj, grippers, config, meshcat=meshcat)
    visualizer = simulator.lift.visualizer
    if meshcat is not None:
        frame_on_object(meshcat, obj, lift_height=config.lift_height)
    if visualizer is not None:
        visualizer.StartRecording()
    axes = shake_axes(seed, np.array([index])) if config.shake is not None else None
    result = simulator.simulate(
        np.asarray(X_WG, float)[None],
        shake_axes_W=axes,
        masses=masses,
        disturbances_W=disturbances,
    )
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
    return result


# Camera distance from the object's centre, in units of its largest extent: the object (and
# the grippers around it) fill most of the view instead of a few percent of it.
CAMERA_DISTANCE_PER_EXTENT = 1.8


def frame_on_object(meshcat, obj, *, lift_height: float = 0.0) -> None:
    """Points Meshcat's camera at the object (lifted half-way), from the front and above.

    Args:
        meshcat: the ``Meshcat`` instance (its static HTML keeps the camera pose).
        obj: the object (``GraspObject``); its mesh bounds in W, m.
        lift_height: how far the episode lifts the object, m.
    """
    low, high = np.asarray(obj.mesh.bounds, float)
    p_WT = 0.5 * (low + high) + [0.0, 0.0, 0.5 * lift_height]  # camera target T
    direction_W = np.array([1.0, -1.0, 0.8]) / np.linalg.norm([1.0, -1.0, 0.8])
    distance = CAMERA_DISTANCE_PER_EXTENT * max(float(np.max(high - low)), 0.1)
    meshcat.SetCameraPose(p_WT + distance * direction_W, p_WT)


def write_lift_html(
    obj,
    grippers: tuple[GripperSpec, GripperSpec],
    X_WG: np.ndarray,
    path: str | os.PathLike,
    *,
    config: LiftConfig | None = None,
    seed: int = 0,
    index: int = 0,
) -> LiftResult:
    """Lifts one pair and writes the recording as a self-contained Meshcat HTML file.

    Args: as ``simulate_pair``, and ``path``, the HTML file (written atomically).

    Returns:
        The episode's ``LiftResult`` (one entry).
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    result = simulate_pair(
        obj, grippers, X_WG, meshcat=meshcat, config=config, seed=seed, index=index
    )
    write_text_atomic(Path(path), meshcat.StaticHtml())
    return result
