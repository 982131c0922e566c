"""The lift's HTML replay: written without a Meshcat server, replaying the episode, on the object.

The episode is ``test_simulation_physics``'s held box (0.40 x 0.06 x 0.10 m, turned 0.3 rad
about z). The page's commands are decoded here from the page itself (base64 msgpack, typed
arrays as msgpack extensions 22 = uint32 and 23 = float32, as meshcat.js reads them).
"""

from __future__ import annotations

import base64
import json
import os
import re
import threading
import time
import types
from pathlib import Path

import msgpack
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from test_simulation_physics import box, symmetric_pair

from drake_grasp.simulation import LiftConfig, LiftSimulator, write_lift_html
from drake_grasp.simulation.lift_recording import (
    LEFT_RGBA,
    RIGHT_RGBA,
    SUPPORT_GAP,
    lift_camera_view,
)
from drake_grasp.simulation.static_html import END_HOLD_S

pytest_plugins = ["test_simulation_physics"]

OBJECT_PATH = "/drake/recording/object/object"
# Plant step 4 ms (LiftConfig's default); 30 fps rounds to 8 steps a frame.
FRAME_PERIOD = 8 * 4.0e-3
FOV = np.radians(75.0)  # meshcat.js's default camera


def page_commands(path: Path) -> list[dict]:
    text = path.read_text()
    encoded = json.loads(re.search(r"const recorded_commands = (\[.*?\]);", text).group(1))
    dtypes = {22: "<u4", 23: "<f4"}

    def ext_hook(code, data):
        return np.frombuffer(data, dtype=dtypes[code])

    return [
        msgpack.unpackb(base64.b64decode(c), ext_hook=ext_hook, strict_map_key=False)
        for c in encoded
    ]


def listening_sockets() -> set[str]:
    """Inodes of this process's TCP sockets in the LISTEN state (Linux /proc)."""
    own = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            own.add(target[len("socket:[") : -1])
    listening = set()
    for table in ("/proc/self/net/tcp", "/proc/self/net/tcp6"):
        if Path(table).exists():
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                if fields[3] == "0A":  # TCP_LISTEN
                    listening.add(fields[9])
    return own & listening


class ListenWatch:
    """Polls for listening sockets of this process while the ``with`` block runs."""

    def __init__(self):
        self.seen: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _poll(self):
        while not self._stop.is_set():
            self.seen |= listening_sockets()
            self._stop.wait(0.002)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.seen |= listening_sockets()


needs_proc = pytest.mark.skipif(
    not Path("/proc/self/net/tcp").exists(), reason="listening sockets are read from /proc"
)


@needs_proc
def test_the_watch_sees_a_live_meshcat_port():
    from pydrake.geometry import Meshcat, MeshcatParams

    before = listening_sockets()
    with ListenWatch() as watch:
        meshcat = Meshcat(MeshcatParams(host="localhost"))
        live = listening_sockets() - before
        # The polling thread must see the port while it is open (on a busy machine, later).
        deadline = time.monotonic() + 10.0
        while not live <= watch.seen and time.monotonic() < deadline:
            time.sleep(0.01)
        del meshcat
    assert live and live <= watch.seen


@needs_proc
def test_the_html_replays_the_episode_and_opens_no_port(box_path, panda, tmp_path, monkeypatch):
    import pydrake.geometry

    def no_meshcat(*args, **kwargs):
        raise AssertionError("a Meshcat (a websocket server) was started")

    monkeypatch.setattr(pydrake.geometry, "Meshcat", no_meshcat)
    obj = box(box_path, 1.0)
    X_WG = symmetric_pair(obj, panda)
    path = tmp_path / "lift.html"
    before = listening_sockets()
    with ListenWatch() as watch:
        result = write_lift_html(obj, (panda, panda), X_WG, path)
    assert not watch.seen - before
    assert result.reason[0] == "held"

    text = path.read_text()
    assert "<script src=" not in text and 'src="meshcat.js"' not in text  # self-contained
    assert "WebSocket(" not in text.split("</script>", 1)[1]  # the page does not connect
    commands = page_commands(path)

    # The object's mesh, vertex for vertex (float32), in its body frame (= W at rest).
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    (object_path,) = [p for p in objects if p.startswith(OBJECT_PATH + "/")]
    data = objects[object_path]["geometries"][0]["data"]
    vertices = data["attributes"]["position"]["array"].reshape(-1, 3)
    faces = data["index"]["array"].reshape(-1, 3)
    np.testing.assert_allclose(vertices[faces], obj.mesh.vertices[obj.mesh.faces], atol=1e-6)
    assert len(objects) == 8  # the object, each hand's palm and two fingers, the support

    # One key per frame period up to the episode's end, and the end state.
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in animation["animations"]}
    clip = tracks[OBJECT_PATH]
    end_time = float(result.end_time[0])
    expected = int(np.floor(end_time / FRAME_PERIOD + 1e-9)) + 1
    expected += not np.isclose(end_time / FRAME_PERIOD, np.round(end_time / FRAME_PERIOD))
    position, quaternion = clip["tracks"]
    assert len(position["keys"]) == len(quaternion["keys"]) == expected
    assert clip["fps"] == pytest.approx(1.0 / FRAME_PERIOD)
    assert position["keys"][-1]["time"] / clip["fps"] == pytest.approx(end_time)

    # The last key is the simulated final pose: the same episode on its own simulator.
    simulator = LiftSimulator(obj, (panda, panda), LiftConfig())
    simulator.simulate(X_WG[None])
    plant = simulator.lift.plant
    context = plant.GetMyContextFromRoot(simulator.simulator.get_context())
    X_WO = plant.EvalBodyPoseInWorld(context, simulator.lift.object_body).GetAsMatrix4()
    np.testing.assert_allclose(position["keys"][-1]["value"], X_WO[:3, 3], atol=1e-9)
    R_WO = Rotation.from_quat(quaternion["keys"][-1]["value"]).as_matrix()
    np.testing.assert_allclose(R_WO, X_WO[:3, :3], atol=1e-9)
    # Held: the object went up with the hands, by the lift height.
    assert position["keys"][0]["value"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert position["keys"][-1]["value"][2] == pytest.approx(LiftConfig().lift_height, abs=2e-3)
    hand = tracks["/drake/recording/left/panda_hand/base"]["tracks"][0]["keys"]
    assert hand[-1]["value"][2] - hand[0]["value"][2] == pytest.approx(0.1, abs=2e-3)

    # The page's camera is the framing of the object (three.js y-up: (x, z, -y) of W).
    camera = lift_camera_view(obj, lift_height=LiftConfig().lift_height)
    (position_command,) = [c for c in commands if c.get("property") == "position"]
    (target,) = [c for c in commands if c["type"] == "set_target"]
    x, y, z = camera.p_WC
    assert position_command["value"] == pytest.approx([x, z, -y])
    x, y, z = camera.p_WT
    assert target["value"] == pytest.approx([x, z, -y])


def projected(p_WC, p_WT, p_W):
    """(N, 2) image coordinates of points in units of the half-height (|y| <= 1 is in view)."""
    forward = (p_WT - p_WC) / np.linalg.norm(p_WT - p_WC)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d_C = np.asarray(p_W) - p_WC
    depth = d_C @ forward
    return np.stack([d_C @ right, d_C @ up], axis=1) / depth[:, None] / np.tan(FOV / 2)


def test_the_view_is_framed_on_the_object_and_keeps_it_in_view_while_lifted():
    angle, lift = 0.3, 0.10
    rotated = trimesh.creation.box((0.40, 0.06, 0.10))
    rotated.apply_transform(trimesh.transformations.rotation_matrix(angle, [0, 0, 1]))
    cases = {
        # Bounding box 0.40 cos + 0.06 sin by 0.40 sin + 0.06 cos by 0.10; r its half-diagonal.
        "box": (
            rotated,
            (
                0.40 * np.cos(angle) + 0.06 * np.sin(angle),
                0.4 * np.sin(angle) + 0.06 * np.cos(angle),
                0.10,
            ),
        ),
        "cube_4cm": (trimesh.creation.box((0.04, 0.04, 0.04)), (0.04, 0.04, 0.04)),
    }
    for name, (mesh, extents) in cases.items():
        r = 0.5 * np.linalg.norm(extents)
        view = lift_camera_view(types.SimpleNamespace(mesh=mesh), lift_height=lift)
        np.testing.assert_allclose(view.p_WT, [0.0, 0.0, 0.5 * lift], atol=1e-12)
        d = np.linalg.norm(view.p_WC - view.p_WT)
        if name == "box":
            # The sphere fills 0.55 of the height: sqrt(d^2 - r^2) tan(fov / 2) = r / 0.55.
            assert d == pytest.approx(r * np.sqrt(1.0 + 1.0 / (0.55 * np.tan(FOV / 2)) ** 2))
        else:
            # Too small for 0.55 while in view: the sphere around rest and lift fills 0.9.
            r_sweep = r + 0.5 * lift
            assert d == pytest.approx(r_sweep * np.sqrt(1.0 + 1.0 / (0.9 * np.tan(FOV / 2)) ** 2))
        # The sphere's silhouette, projected: its height against the view's.
        u = np.random.default_rng(0).normal(size=(20000, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        image = projected(view.p_WC, view.p_WT, view.p_WT + r * u)
        fraction = 0.5 * (image[:, 1].max() - image[:, 1].min())
        assert fraction == pytest.approx(view.view_fraction(r), abs=2e-3)
        assert 0.3 < fraction < 0.7, (name, fraction)
        # Every corner of the object, at rest and lifted, is in view.
        corners = trimesh.bounds.corners(mesh.bounds)
        for dz in (0.0, lift):
            image = projected(view.p_WC, view.p_WT, corners + [0.0, 0.0, dz])
            assert np.abs(image).max() < 1.0, (name, dz)


@needs_proc
def test_simulate_html_alone_opens_no_port(box_path, panda, tmp_path, monkeypatch, capsys):
    import pydrake.geometry

    from drake_grasp.cli import main

    def no_meshcat(*args, **kwargs):
        raise AssertionError("a Meshcat (a websocket server) was started")

    monkeypatch.setattr(pydrake.geometry, "Meshcat", no_meshcat)
    pairs = tmp_path / "pairs.npz"
    np.savez(pairs, X_WG=symmetric_pair(box(box_path, 1.0), panda)[None])
    page = tmp_path / "lift.html"
    argv = ["simulate", str(pairs), "--mesh", str(box_path), "--mass", "1", "--html", str(page)]
    before = listening_sockets()
    with ListenWatch() as watch:
        assert main([*argv, "--json"]) == 0
    assert not watch.seen - before
    assert json.loads(capsys.readouterr().out)["html"] == str(page)
    assert any(c["type"] == "set_animation" for c in page_commands(page))


def _rgb(material: dict) -> np.ndarray:
    return np.array([(material["color"] >> shift) & 255 for shift in (16, 8, 0)]) / 255.0


def test_the_replay_loops_tells_the_arms_apart_and_shows_the_support(box_path, panda, tmp_path):
    obj = box(box_path, 1.0)
    path = tmp_path / "lift.html"
    result = write_lift_html(obj, (panda, panda), symmetric_pair(obj, panda), path)
    text = path.read_text()
    head = text[: text.index("<script")]
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in head
    assert "It loops" in head and "left gripper" in head and "right gripper" in head
    commands = page_commands(path)

    # Repeats for ever (THREE.LoopRepeat, infinite repetitions), each time holding the final
    # state END_HOLD_S after the episode's end (the clip's duration, s).
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    options = animation["options"]
    assert options["loopMode"] == 2201 and options["repetitions"] == float("inf")
    assert options["play"] and not options["clampWhenFinished"]
    end_time = float(result.end_time[0])
    for clip in (a["clip"] for a in animation["animations"]):
        assert clip["duration"] == pytest.approx(end_time + END_HOLD_S)
        assert clip["tracks"][0]["keys"][-1]["time"] / clip["fps"] == pytest.approx(end_time)

    # Every geometry of the left arm is drawn in its colour, of the right arm in the other.
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    for arm, rgba in (("left", LEFT_RGBA), ("right", RIGHT_RGBA)):
        materials = [o["materials"][0] for p, o in objects.items() if f"/recording/{arm}/" in p]
        assert len(materials) == 3  # palm and two fingers
        for material in materials:
            np.testing.assert_allclose(_rgb(material), rgba[:3], atol=1 / 255)
    assert np.abs(np.subtract(LEFT_RGBA, RIGHT_RGBA)[:3]).max() > 0.5

    # The support: a slab whose top is SUPPORT_GAP under the object's lowest point at rest, and
    # whose top covers the object's footprint.
    transforms = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    support = objects["/drake/scenery/support"]["geometries"][0]["data"]
    vertices_S = support["attributes"]["position"]["array"].reshape(-1, 3).astype(float)
    X_WS = np.array(transforms["/drake/scenery/support"]).reshape(4, 4).T  # column-major
    p_WV = vertices_S @ X_WS[:3, :3].T + X_WS[:3, 3]
    low, high = obj.mesh.bounds
    assert p_WV[:, 2].max() == pytest.approx(low[2] - SUPPORT_GAP, abs=1e-6)
    assert np.all(p_WV[:, :2].min(axis=0) < low[:2]) and np.all(p_WV[:, :2].max(axis=0) > high[:2])
