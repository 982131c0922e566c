"""One pair's lift episode, optionally drawn in Meshcat and recorded as a replayable HTML page.

The page is written without Meshcat (``static_html``): a live ``Meshcat`` always opens a
listening port, which a file on disk does not need.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np

from drake_grasp.grippers import GripperSpec
from drake_grasp.simulation.lift_protocol import LiftConfig, LiftResult
from drake_grasp.simulation.lift_simulator import LiftSimulator
from drake_grasp.simulation.simulate_lift import disturbance_directions, shake_axes
from drake_grasp.simulation.static_html import (
    CameraView,
    PoseRecorder,
    framing_camera,
    write_static_html,
)

# The recording's frame rate, Hz: sampled on plant steps, the nearest whole number of them.
RECORDING_FPS = 30.0
# The view: the object's bounding sphere (of its bounding box) fills OBJECT_VIEW_FRACTION of the
# view height, unless the lift would carry it out of view; then the sphere around the object at
# rest and lifted fills SWEEP_VIEW_FRACTION (room to spare for the perspective off the axis).
OBJECT_VIEW_FRACTION = 0.55
SWEEP_VIEW_FRACTION = 0.9
# From the target towards the camera: in front of the object (-y), to its right (+x), above.
CAMERA_DIRECTION_W = (1.0, -1.0, 0.8)


def simulate_pair(
    obj,
    grippers: tuple[GripperSpec, GripperSpec],
    X_WG: np.ndarray,
    *,
    meshcat=None,
    html: str | os.PathLike | None = None,
    config: LiftConfig | None = None,
    seed: int = 0,
    index: int = 0,
    capacity: float | None = None,
) -> LiftResult:
    """Lifts one pair; with ``meshcat`` the episode is drawn there, with ``html`` written there.

    The episode is the one ``simulate_lift(scene, X_WG_all, seed=seed)`` runs for pair
    ``index`` of ``X_WG_all`` (the index seeds the optional shake axis), so its outcome is the
    same.

    Args:
        obj: the object (``GraspObject``).
        grippers: (left, right) gripper specs.
        X_WG: (2, 4, 4) poses of the left and right gripper frames G in W.
        meshcat: a ``pydrake.geometry.Meshcat`` whose recording replays the episode, or None.
        html: a self-contained HTML file to write the episode's replay to (atomically), or None.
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
    view = lift_camera_view(obj, lift_height=config.lift_height)
    visualizer = simulator.lift.visualizer
    if meshcat is not None:
        meshcat.SetCameraPose(view.p_WC, view.p_WT)
    if visualizer is not None:
        visualizer.StartRecording()
    recorder = None
    if html is not None:
        period = recording_period(config.plant.time_step)
        recorder = PoseRecorder(simulator.lift.scene_graph, period=period)
        simulator.simulator.set_monitor(recorder)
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
    if recorder is not None:
        simulator.simulator.clear_monitor()
        # The final state (an episode ends between samples, or before any: a penetrating pose);
        # a non-finite one (a simulation error) is not drawn, the last finite one ends the replay.
        with contextlib.suppress(RuntimeError):
            recorder.sample(simulator.simulator.get_context())
        write_static_html(html, recorder.recording(), view)
    return result


def recording_period(time_step: float) -> float:
    """s between recorded frames: about 1 / RECORDING_FPS, a whole number of plant steps (s)."""
    if time_step <= 0:  # a continuous plant: any period
        return 1.0 / RECORDING_FPS
    return max(1, round(1.0 / (RECORDING_FPS * time_step))) * time_step


def lift_camera_view(obj, *, lift_height: float = 0.0) -> CameraView:
    """The view of a lift: on the object lifted half-way, from the front, right and above.

    Args:
        obj: the object (``GraspObject``); its mesh bounds in W, m.
        lift_height: how far the episode lifts the object, m.
    """
    low, high = np.asarray(obj.mesh.bounds, float)
    p_WS = 0.5 * (low + high) + [0.0, 0.0, 0.5 * lift_height]  # the view's centre S
    radius = 0.5 * float(np.linalg.norm(high - low))
    object_view = framing_camera(
        p_WS, radius, fraction=OBJECT_VIEW_FRACTION, direction_W=CAMERA_DIRECTION_W
    )
    sweep_view = framing_camera(
        p_WS,
        radius + 0.5 * abs(lift_height),
        fraction=SWEEP_VIEW_FRACTION,
        direction_W=CAMERA_DIRECTION_W,
    )
    distance = [np.linalg.norm(v.p_WC - v.p_WT) for v in (object_view, sweep_view)]
    return object_view if distance[0] >= distance[1] else sweep_view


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
    """Lifts one pair and writes its replay as a self-contained HTML file; opens no port.

    Args: as ``simulate_pair``, and ``path``, the HTML file (written atomically).

    Returns:
        The episode's ``LiftResult`` (one entry).
    """
    return simulate_pair(obj, grippers, X_WG, html=path, config=config, seed=seed, index=index)
