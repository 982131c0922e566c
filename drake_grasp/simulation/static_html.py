"""A replayable, self-contained Meshcat page of a simulation, written without a Meshcat server.

Drake's ``Meshcat.StaticHtml()`` needs a live ``Meshcat``, and every ``Meshcat`` starts a
websocket server on a listening port (``MeshcatParams`` has no option against it). This module
writes the same kind of page without one: a ``PoseRecorder``, set as the ``Simulator``'s monitor,
samples the world pose of every SceneGraph frame that has illustration geometry, and
``write_static_html`` writes Drake's own viewer page (``meshcat.html`` with ``meshcat.js``
inlined, as ``StaticHtml`` does) whose script replays msgpack-encoded Meshcat commands in
order: ``set_object`` (a three.js BufferGeometry per geometry), ``set_transform``, the camera
and one ``set_animation`` of the sampled poses. The replay loops, holding the final state
``END_HOLD_S`` before it starts again (a replay that plays once at load is over before a reader
has found it); a caption says so, with a colour legend, and the page has a viewport meta tag so
that phones lay it out at their own width. Static ``scenery`` (e.g. the support an object starts
on) is drawn in W and not animated.

Meshcat draws in Drake's world frame W (z up); its camera commands are in three.js's y-up frame,
(x, y, z)_three = (x, z, -y)_W, as Drake's ``Meshcat.SetCameraPose`` sends them.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import os
import re
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import msgpack
import numpy as np
import trimesh
from pydrake.common import FindResourceOrThrow
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    Ellipsoid,
    Mesh,
    Rgba,
    Role,
    SceneGraph,
    Sphere,
)
from pydrake.systems.framework import Context, EventStatus
from scipy.spatial.transform import Rotation

from drake_grasp.files import write_text_atomic

# meshcat.js's default camera is a three.js PerspectiveCamera(75, aspect, 0.01, 100): a 75 deg
# vertical field of view, whatever the window's aspect.
MESHCAT_FOV_DEG = 75.0
# Drake's default illustration colour (an unset "phong"/"diffuse").
DEFAULT_RGBA = (0.9, 0.9, 0.9, 1.0)
# msgpack extension codes that meshcat.js decodes into typed arrays (little-endian).
_EXT_UINT32, _EXT_FLOAT32 = 22, 23
_THREE_LOOP_REPEAT = 2201  # THREE.LoopRepeat (THREE.LoopOnce is 2200)
# s the replay holds the final state before it repeats: time to see the outcome.
END_HOLD_S = 1.0
# Meshcat paths: the recorded frames (``<root>/<frame name>``) and the static scenery.
RECORDING_ROOT = "/drake/recording"
SCENERY_ROOT = "/drake/scenery"
_VIEWPORT_META = '<meta name="viewport" content="width=device-width, initial-scale=1">'
_CAPTION_STYLE = """<style>
    #recording-caption {
      position: fixed; left: 0.5em; bottom: 0.5em; box-sizing: border-box;
      max-width: min(40em, calc(100vw - 1em)); padding: 0.4em 0.6em; border-radius: 4px;
      font: 13px/1.4 sans-serif; color: #222; background: rgba(255, 255, 255, 0.85);
      pointer-events: none; /* drags and pinches go to the viewer under it */
    }
    #recording-caption p { margin: 0; }
    #recording-caption .swatch {
      display: inline-block; width: 0.8em; height: 0.8em; margin: 0 0.25em 0 0.6em;
      vertical-align: -0.05em; border: 1px solid rgba(0, 0, 0, 0.3);
    }
  </style>"""


@dataclass(frozen=True)
class CameraView:
    """A Meshcat camera: where it is and what it looks at.

    Attributes:
        p_WC: (3,) m, the camera position C in W.
        p_WT: (3,) m, the orbit target T in W (the view's centre).
    """

    p_WC: np.ndarray
    p_WT: np.ndarray

    def view_fraction(self, radius: float) -> float:
        """The fraction of the view height that a sphere of ``radius`` m centred on T fills.

        The sphere's silhouette is a cone of half-angle asin(r / d) about the view axis, so its
        image spans tan(asin(r / d)) / tan(fov / 2) of the half-height (fov: Meshcat's 75 deg).
        """
        d = float(np.linalg.norm(np.asarray(self.p_WC) - self.p_WT))
        if d <= radius:
            raise ValueError(f"the camera is inside the sphere (distance {d} <= radius {radius})")
        return radius / np.sqrt(d**2 - radius**2) / np.tan(np.radians(MESHCAT_FOV_DEG) / 2)


def framing_camera(
    p_WS: np.ndarray,
    radius: float,
    *,
    fraction: float,
    direction_W: np.ndarray,
) -> CameraView:
    """The camera looking at the sphere (p_WS, radius) along -direction_W, filling ``fraction``.

    Args:
        p_WS: (3,) m, the sphere's centre S in W (the camera target).
        radius: m, the sphere's radius (> 0).
        fraction: of the view height the sphere fills, in (0, 1).
        direction_W: (3,) from the target towards the camera (any length).
    """
    if not (radius > 0 and 0 < fraction < 1):
        raise ValueError(f"radius {radius} must be > 0 and fraction {fraction} in (0, 1)")
    # Inverse of CameraView.view_fraction: sqrt(d^2 - r^2) = r / (fraction tan(fov / 2)).
    distance = radius * np.sqrt(1.0 + (fraction * np.tan(np.radians(MESHCAT_FOV_DEG) / 2)) ** -2)
    u_W = np.asarray(direction_W, float) / np.linalg.norm(direction_W)
    p_WS = np.asarray(p_WS, float)
    return CameraView(p_WC=p_WS + distance * u_W, p_WT=p_WS)


@dataclass(frozen=True)
class VisualMesh:
    """One illustration geometry G as a triangle mesh in its frame F.

    Attributes:
        path: its Meshcat path (under its frame's path).
        vertices: (V, 3) m, in G.
        faces: (T, 3) vertex indices.
        rgba: (4,) diffuse colour and opacity, each in [0, 1].
        X_FG: (4, 4) its pose in its frame.
    """

    path: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: np.ndarray
    X_FG: np.ndarray


@dataclass(frozen=True)
class PoseRecording:
    """The illustrated frames of a simulation and their sampled poses.

    Attributes:
        frame_paths: (K,) each frame's Meshcat path.
        geometries: the frames' geometries (``VisualMesh.path`` starts with its frame's path).
        period: s, the sampling period (the replay's frame time).
        times: (N,) s, the sample times, increasing.
        X_WF: (N, K, 4, 4) each frame's pose in W at each sample.
    """

    frame_paths: list[str]
    geometries: list[VisualMesh]
    period: float
    times: np.ndarray
    X_WF: np.ndarray


class PoseRecorder:
    """Samples the poses of a SceneGraph's illustrated frames; a ``Simulator`` monitor.

    ``simulator.set_monitor(recorder)`` samples at the first step at or after every multiple of
    ``period`` (and at ``Initialize``); ``sample`` takes one more, e.g. the final state.

    Args:
        scene_graph: the diagram's SceneGraph (its model geometry is read once).
        period: s between samples; a multiple of a discrete plant's time step samples on steps.
    """

    def __init__(self, scene_graph: SceneGraph, *, period: float):
        if not period > 0:
            raise ValueError(f"period must be > 0 s, got {period}")
        self._scene_graph = scene_graph
        self._period = float(period)
        inspector = scene_graph.model_inspector()
        self._frame_ids, self._paths, self._geometries = [], [], []
        for frame_id in inspector.GetAllFrameIds():
            geometry_ids = inspector.GetGeometries(frame_id, Role.kIllustration)
            if frame_id == inspector.world_frame_id() or not geometry_ids:
                continue
            path = f"{RECORDING_ROOT}/{_meshcat_name(inspector.GetName(frame_id))}"
            self._frame_ids.append(frame_id)
            self._paths.append(path)
            for geometry_id in geometry_ids:
                self._geometries.append(_visual_mesh(inspector, geometry_id, path))
        self._times: list[float] = []
        self._poses: list[np.ndarray] = []
        self._next_time = 0.0

    def __call__(self, root_context: Context) -> EventStatus:
        t = root_context.get_time()
        if t >= self._next_time - 1e-9 * self._period:
            # SceneGraph rejects a non-finite pose (a failing episode): that state is not drawn.
            with contextlib.suppress(RuntimeError):
                self.sample(root_context)
        return EventStatus.DidNothing()

    def sample(self, root_context: Context) -> None:
        """Records every frame's pose at the context's time (replacing a sample at that time).

        Raises:
            RuntimeError: from SceneGraph, for a non-finite pose.
            ValueError: for a time before the last sample's.
        """
        t = float(root_context.get_time())
        if self._times and t < self._times[-1] - 1e-12:
            raise ValueError(f"sample at t = {t} s is before the last one, {self._times[-1]} s")
        query = self._scene_graph.get_query_output_port().Eval(
            self._scene_graph.GetMyContextFromRoot(root_context)
        )
        X_WF = np.stack([query.GetPoseInWorld(f).GetAsMatrix4() for f in self._frame_ids])
        if self._times and t <= self._times[-1] + 1e-12:
            del self._times[-1], self._poses[-1]
        self._times.append(t)
        self._poses.append(X_WF)
        self._next_time = (np.floor(t / self._period + 1e-9) + 1.0) * self._period

    def recording(self) -> PoseRecording:
        """The frames, their geometries and the samples so far."""
        return PoseRecording(
            frame_paths=list(self._paths),
            geometries=list(self._geometries),
            period=self._period,
            times=np.array(self._times, float),
            X_WF=np.array(self._poses, float).reshape(-1, len(self._paths), 4, 4),
        )


def write_static_html(
    path: str | os.PathLike,
    recording: PoseRecording,
    camera: CameraView,
    *,
    scenery: Sequence[VisualMesh] = (),
    legend: Sequence[tuple[str, Sequence[float]]] = (),
    title: str = "Drake MeshCat",
) -> None:
    """Writes the recording as one self-contained HTML page (written atomically).

    Args:
        path: the HTML file.
        recording: at least one sample.
        camera: the initial view (the user can orbit and zoom from there).
        scenery: static geometries, each posed in W (``X_FG`` is X_WG), paths under
            ``SCENERY_ROOT``.
        legend: (what, rgba) entries of the caption's colour legend.
        title: the page's title.
    """
    page = static_html(recording, camera, scenery=scenery, legend=legend, title=title)
    write_text_atomic(Path(path), page)


def static_html(
    recording: PoseRecording,
    camera: CameraView,
    *,
    scenery: Sequence[VisualMesh] = (),
    legend: Sequence[tuple[str, Sequence[float]]] = (),
    title: str = "Drake MeshCat",
) -> str:
    """The page's text: Drake's viewer page, meshcat.js inlined, replaying ``meshcat_commands``,
    with a viewport meta tag and a caption (``caption_html``); arguments as
    ``write_static_html``."""
    page = Path(FindResourceOrThrow("drake/geometry/meshcat.html")).read_text()
    script = Path(FindResourceOrThrow("drake/geometry/meshcat.js")).read_text()
    tag = '<script type="text/javascript" src="meshcat.js"></script>'
    begin, end = "<!-- CONNECTION BLOCK BEGIN -->", "<!-- CONNECTION BLOCK END -->"
    head_end, body_start = "</head>", "<body>"
    if any(marker not in page for marker in (tag, begin, end, head_end, body_start)):
        raise RuntimeError(
            "this Drake's meshcat.html lacks the meshcat.js tag, its CONNECTION BLOCK markers or "
            "its head and body tags; write the page with Meshcat.StaticHtml() instead"
        )
    commands = [
        base64.b64encode(msgpack.packb(c, use_bin_type=True)).decode("ascii")
        for c in meshcat_commands(recording, camera, scenery=scenery)
    ]
    # Decoded synchronously, in order (StaticHtml's fetch() of data URLs may reorder them).
    replay = (
        f"const recorded_commands = {json.dumps(commands)};\n"
        "    for (const command of recorded_commands) {\n"
        "      const bytes = Uint8Array.from(atob(command), (c) => c.charCodeAt(0));\n"
        "      viewer.handle_command_bytearray(bytes);\n"
        "    }\n"
    )
    # Head and caption first, while the page is Drake's short one (before meshcat.js is in it).
    page = re.sub(r"<title>.*?</title>", "", page, count=1, flags=re.S)
    head = f"  {_VIEWPORT_META}\n  <title>{html.escape(title)}</title>\n  {_CAPTION_STYLE}\n"
    page = page.replace(head_end, head + head_end, 1)
    caption = caption_html(float(recording.times[-1] - recording.times[0]), legend)
    page = page.replace(body_start, f"{body_start}\n  {caption}", 1)
    page = page.replace(tag, f'<script type="text/javascript">\n{script}\n</script>')
    i, j = page.index(begin), page.index(end) + len(end)
    return page[:i] + replay + page[j:]


def caption_html(duration: float, legend: Sequence[tuple[str, Sequence[float]]] = ()) -> str:
    """The page's caption: that the replay loops, how to control it, and the colour legend.

    Args:
        duration: s of simulated time the replay shows.
        legend: (what, rgba) entries, each shown as a colour swatch and its text.
    """
    lines = [
        f"Replay of {duration:.2f} s of simulation. It loops: the final state is held "
        f"{END_HOLD_S:g} s, then it starts again. Drag to orbit, scroll or pinch to zoom; "
        "Open Controls, Animations to pause, reset or scrub."
    ]
    if legend:
        swatches = []
        for text, rgba in legend:
            r, g, b = (round(255 * float(c)) for c in rgba[:3])
            swatches.append(
                f'<span class="swatch" style="background: rgb({r}, {g}, {b})"></span>'
                + html.escape(text)
            )
        lines.append("".join(swatches))
    paragraphs = "".join(f"<p>{line}</p>" for line in lines)
    return f'<div id="recording-caption">{paragraphs}</div>'


def recoloured(
    recording: PoseRecording, rgba_by_prefix: Mapping[str, Sequence[float]]
) -> PoseRecording:
    """The recording with every geometry under a path prefix drawn in that prefix's colour.

    Args:
        recording: the recording.
        rgba_by_prefix: Meshcat path prefix -> rgba (each in [0, 1]); the geometry's own
            opacity is kept.
    """
    geometries = []
    for geometry in recording.geometries:
        for prefix, rgba in rgba_by_prefix.items():
            if geometry.path.startswith(prefix):
                rgba = np.r_[np.asarray(rgba, float)[:3], geometry.rgba[3]]
                geometry = replace(geometry, rgba=rgba)
                break
        geometries.append(geometry)
    return replace(recording, geometries=geometries)


def meshcat_commands(
    recording: PoseRecording, camera: CameraView, *, scenery: Sequence[VisualMesh] = ()
) -> list[dict]:
    """The Meshcat commands that draw the scenery, the recording's first sample, the camera and
    the animation (looping, ``END_HOLD_S`` on the final state)."""
    if len(recording.times) == 0:
        raise ValueError(
            "the recording has no samples: set the recorder as the Simulator's monitor (a "
            "simulation whose state was never finite has nothing to draw)"
        )
    commands = []
    for k, frame_path in enumerate(recording.frame_paths):
        commands.append(_set_transform(frame_path, recording.X_WF[0, k]))
    for geometry in [*scenery, *recording.geometries]:
        commands.append({"type": "set_object", "path": geometry.path, "object": _object(geometry)})
        commands.append(_set_transform(geometry.path, geometry.X_FG))
    commands += [
        _set_transform("/Cameras/default", np.eye(4)),
        {
            "type": "set_property",
            "path": "/Cameras/default/rotated/<object>",
            "property": "position",
            "value": _three_from_W(camera.p_WC),
        },
        {"type": "set_target", "value": _three_from_W(camera.p_WT)},
    ]
    commands.append(_set_animation(recording))
    return commands


def _set_animation(recording: PoseRecording) -> dict:
    times = recording.times
    # Key times are in frames of ``fps``: whole numbers but for the last (the final state).
    fps = 1.0 / recording.period
    # The clip's duration, s (three.js does not scale it by 1 / fps): past the last key, every
    # track holds its final value.
    duration = float(times[-1]) + END_HOLD_S
    animations = []
    for k, frame_path in enumerate(recording.frame_paths):
        X_WF = recording.X_WF[:, k]
        q_xyzw = Rotation.from_matrix(X_WF[:, :3, :3]).as_quat()
        # Continuous signs, so that each step interpolates the short way.
        flips = np.sum(q_xyzw[1:] * q_xyzw[:-1], axis=1) < 0
        q_xyzw *= np.cumprod(np.where(np.r_[False, flips], -1.0, 1.0))[:, None]
        key_times = (times * fps).tolist()
        keys_p = [
            {"time": t, "value": p} for t, p in zip(key_times, X_WF[:, :3, 3].tolist(), strict=True)
        ]
        keys_q = [{"time": t, "value": q} for t, q in zip(key_times, q_xyzw.tolist(), strict=True)]
        tracks = [
            {"name": ".position", "type": "vector3", "keys": keys_p},
            {"name": ".quaternion", "type": "quaternion", "keys": keys_q},
        ]
        animations.append(
            {
                "path": frame_path,
                "clip": {"fps": fps, "name": "default", "duration": duration, "tracks": tracks},
            }
        )
    options = {
        "play": True,
        "loopMode": _THREE_LOOP_REPEAT,
        "repetitions": float("inf"),  # msgpack float64; meshcat.js reads Infinity
        "clampWhenFinished": False,
    }
    return {"type": "set_animation", "animations": animations, "options": options}


def _object(geometry: VisualMesh) -> dict:
    """The three.js JSON of a Mesh: an indexed BufferGeometry and a flat-shaded Phong material."""
    ids = [str(uuid.uuid5(uuid.NAMESPACE_URL, f"{geometry.path}#{p}")) for p in "gmo"]
    vertices = np.ascontiguousarray(geometry.vertices, dtype="<f4")
    faces = np.ascontiguousarray(geometry.faces, dtype="<u4")
    r, g, b, a = (float(c) for c in geometry.rgba)
    return {
        "metadata": {"type": "Object", "version": 4.5},
        "geometries": [
            {
                "uuid": ids[0],
                "type": "BufferGeometry",
                "data": {
                    "attributes": {
                        "position": {
                            "itemSize": 3,
                            "type": "Float32Array",
                            "array": msgpack.ExtType(_EXT_FLOAT32, vertices.tobytes()),
                            "normalized": False,
                        }
                    },
                    "index": {
                        "itemSize": 1,
                        "type": "Uint32Array",
                        "array": msgpack.ExtType(_EXT_UINT32, faces.tobytes()),
                    },
                },
            }
        ],
        "materials": [
            {
                "uuid": ids[1],
                "type": "MeshPhongMaterial",
                "color": (round(255 * r) << 16) + (round(255 * g) << 8) + round(255 * b),
                "opacity": a,
                "transparent": a < 1.0,
                "side": 2,  # THREE.DoubleSide, as Drake draws
                "flatShading": True,  # no vertex normals needed; faces stay crisp
                "reflectivity": 0.5,
            }
        ],
        "object": {
            "uuid": ids[2],
            "type": "Mesh",
            "geometry": ids[0],
            "material": ids[1],
            "matrix": np.eye(4).ravel().tolist(),
        },
    }


def _set_transform(path: str, X: np.ndarray) -> dict:
    # three.js matrices are column-major.
    return {"type": "set_transform", "path": path, "matrix": np.asarray(X).T.ravel().tolist()}


def _three_from_W(p_W: np.ndarray) -> list[float]:
    x, y, z = (float(c) for c in p_W)
    return [x, z, -y]


def _meshcat_name(name: str) -> str:
    return name.replace("::", "/")


def _visual_mesh(inspector, geometry_id, frame_path: str) -> VisualMesh:
    shape = inspector.GetShape(geometry_id)
    name = inspector.GetName(geometry_id)
    mesh = shape_as_trimesh(shape, name=name)
    rgba = inspector.GetIllustrationProperties(geometry_id).GetPropertyOrDefault(
        "phong", "diffuse", Rgba(*DEFAULT_RGBA)
    )
    return VisualMesh(
        path=f"{frame_path}/{_meshcat_name(name)}",
        vertices=np.asarray(mesh.vertices, float),
        faces=np.asarray(mesh.faces, np.int64),
        rgba=np.array([rgba.r(), rgba.g(), rgba.b(), rgba.a()]),
        X_FG=inspector.GetPoseInFrame(geometry_id).GetAsMatrix4(),
    )


def shape_as_trimesh(shape, *, name: str = "shape") -> trimesh.Trimesh:
    """A Drake shape as a triangle mesh in its own frame, m.

    Args:
        shape: a Drake ``Box``, ``Sphere``, ``Cylinder``, ``Capsule``, ``Ellipsoid``, ``Mesh`` or
            ``Convex`` (a file or in-memory mesh that trimesh reads).
        name: the geometry's name, for errors.
    """
    if isinstance(shape, Box):
        return trimesh.creation.box(extents=(shape.width(), shape.depth(), shape.height()))
    if isinstance(shape, Sphere):
        return trimesh.creation.icosphere(subdivisions=3, radius=shape.radius())
    if isinstance(shape, Ellipsoid):
        sphere = trimesh.creation.icosphere(subdivisions=3)
        sphere.apply_scale((shape.a(), shape.b(), shape.c()))
        return sphere
    if isinstance(shape, Cylinder):  # Drake's and trimesh's: about z, centred
        return trimesh.creation.cylinder(radius=shape.radius(), height=shape.length(), sections=32)
    if isinstance(shape, Capsule):  # trimesh's height is the cylinder's, as Drake's length
        return trimesh.creation.capsule(
            height=shape.length(), radius=shape.radius(), count=[32, 16]
        )
    if isinstance(shape, Mesh | Convex):
        source = shape.source()
        extension = source.extension().lstrip(".")
        if source.is_in_memory():
            data = io.BytesIO(bytes(source.in_memory().mesh_file.contents()))
            mesh = trimesh.load(data, file_type=extension, force="mesh")
        else:
            mesh = trimesh.load(str(source.path()), force="mesh")
        mesh.apply_transform(np.diag([*shape.scale3(), 1.0]))
        return mesh.convex_hull if isinstance(shape, Convex) else mesh
    raise ValueError(f"geometry '{name}': cannot draw a {type(shape).__name__} in a static page")
