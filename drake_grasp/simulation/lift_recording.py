"""One pair's lift episode, optionally drawn in Meshcat and recorded as a replayable HTML page.

The page is written without Meshcat (``static_html``): a live ``Meshcat`` always opens a
listening port, which a file on disk does not need. The page draws each arm in its own colour
(the two grippers are often the same model) and, for reference, the support the object would
start on: the simulation has none (the object starts free and weightless), so without it the
object seems to float.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np
import trimesh

from drake_grasp.grippers import GripperSpec
from drake_grasp.simulation.lift_protocol import LiftConfig, LiftResult
from drake_grasp.simulation.lift_simulator import LiftSimulator
from drake_grasp.simulation.simulate_lift import disturbance_directions, shake_axes
from drake_grasp.simulation.static_html import (
    RECORDING_ROOT,
    SCENERY_ROOT,
    CameraView,
    PoseRecorder,
    PoseRecording,
    VisualMesh,
    framing_camera,
    recoloured,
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
# Each arm's colour in the page (all of its gripper's geometry): blue and red, told apart with the
# common colour-vision deficiencies, and unlike the objects' default tan.
LEFT_RGBA = (0.15, 0.35, 0.85, 1.0)
RIGHT_RGBA = (0.85, 0.20, 0.15, 1.0)
# The drawn support: a slab whose top is SUPPORT_GAP below the object's lowest point at rest (no
# z-fighting with a flat bottom), SUPPORT_SIZE times the object's largest extent across, and
# translucent, so that a finger below the object's bottom stays visible through it.
SUPPORT_RGBA = (0.78, 0.76, 0.72, 0.8)
SUPPORT_GAP = 5e-4  # m
SUPPORT_THICKNESS = 0.01  # m
SUPPORT_SIZE = 3.0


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
        write_lift_page(html, recorder.recording(), obj, view)
    return result


def write_lift_page(
    path: str | os.PathLike, recording: PoseRecording, obj, view: CameraView
) -> None:
    """Writes a lift's recording with the arms coloured, the support drawn and their legend."""
    arms = {f"{RECORDING_ROOT}/left/": LEFT_RGBA, f"{RECORDING_ROOT}/right/": RIGHT_RGBA}
    legend = (
        ("left gripper", LEFT_RGBA),
        ("right gripper", RIGHT_RGBA),
        (
            "the object's start height (drawn only: the object starts free, not on a table)",
            SUPPORT_RGBA,
        ),
    )
    write_static_html(
        path,
        recoloured(recording, arms),
        view,
        scenery=(support_mesh(obj),),
        legend=legend,
        title=f"drake-grasp lift: {obj.name}",
    )


def support_mesh(obj) -> VisualMesh:
    """The drawn support: its top just below the object's lowest point at rest, centred under it.

    Args:
        obj: the object (``GraspObject``); its mesh bounds in W, m.
    """
    low, high = np.asarray(obj.mesh.bounds, float)
    side = SUPPORT_SIZE * float(np.max(high - low))
    slab = trimesh.creation.box(extents=(side, side, SUPPORT_THICKNESS))
    X_WS = np.eye(4)
    X_WS[:3, 3] = [*(0.5 * (low + high))[:2], low[2] - SUPPORT_GAP - 0.5 * SUPPORT_THICKNESS]
    return VisualMesh(
        path=f"{SCENERY_ROOT}/support",
        vertices=np.asarray(slab.vertices, float),
        faces=np.asarray(slab.faces, np.int64),
        rgba=np.array(SUPPORT_RGBA),
        X_FG=X_WS,
    )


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
