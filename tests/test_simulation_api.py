"""simulate_lift's batch API: the worker pool, reproducibility, failures as reasons, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_simulation_physics import box, limit_mass, symmetric_pair

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.simulation import REASONS, LiftConfig, LiftSimulator, ShakeConfig
from drake_grasp.simulation.simulate_lift import SimulatorCache

pytest_plugins = ["test_simulation_physics"]


class AdvanceHook:
    """Wraps a Drake Simulator (whose methods cannot be patched), calling ``hook`` after steps."""

    def __init__(self, simulator, hook):
        self._simulator, self._hook, self.calls = simulator, hook, 0

    def __getattr__(self, name):
        return getattr(self._simulator, name)

    def AdvanceTo(self, t):
        self.calls += 1
        status = self._simulator.AdvanceTo(t)
        self._hook(self.calls)
        return status


@pytest.fixture(scope="module")
def scene_and_pairs(box_path, panda):
    obj = box(box_path, 6.0)
    pairs = [symmetric_pair(obj, panda), symmetric_pair(obj, panda, offset=0.06)]
    colliding = symmetric_pair(obj, panda)
    colliding[0, 2, 3] -= 0.04  # palm inside the box
    empty = symmetric_pair(obj, panda)
    empty[1, 2, 3] += 0.5  # right hand above the box
    X_WG = np.stack([*pairs, colliding, empty])
    return dg.GraspScene(obj, grippers=(panda, panda)), X_WG


def test_pool_gives_the_serial_results(scene_and_pairs):
    scene, X_WG = scene_and_pairs
    serial = dg.simulate_lift(scene, X_WG, workers=1)
    pooled = dg.simulate_lift(scene, X_WG, workers=2, chunk_size=1)
    np.testing.assert_array_equal(serial.reason, pooled.reason)
    np.testing.assert_array_equal(serial.displacement, pooled.displacement)
    np.testing.assert_array_equal(serial.rotation, pooled.rotation)
    assert serial.reason.tolist() == ["held", "held", "initial_penetration", "empty_grasp"]
    assert serial.success.tolist() == [True, True, False, False]
    assert set(serial.reason) <= set(REASONS)
    assert np.isnan(serial.displacement[2])  # never simulated


def test_ray_gives_the_serial_results(scene_and_pairs):
    pytest.importorskip("ray")
    scene, X_WG = scene_and_pairs
    serial = dg.simulate_lift(scene, X_WG[:2], workers=1)
    on_ray = dg.simulate_lift(scene, X_WG[:2], workers=2, ray_address="local", chunk_size=1)
    np.testing.assert_array_equal(serial.reason, on_ray.reason)
    np.testing.assert_array_equal(serial.displacement, on_ray.displacement)


def test_a_solver_failure_is_a_reason_not_a_crash(scene_and_pairs, panda, monkeypatch):
    scene, X_WG = scene_and_pairs
    simulator = LiftSimulator(scene.obj, (panda, panda), LiftConfig())

    def fail(calls):
        if calls == 3:  # the first episode's third check
            raise RuntimeError("SAP solver failed to converge")

    monkeypatch.setattr(simulator, "simulator", AdvanceHook(simulator.simulator, fail))
    result = simulator.simulate(X_WG[:2])
    assert result.reason.tolist() == ["simulation_error", "held"]


def test_a_non_finite_state_is_a_reason(scene_and_pairs, panda, monkeypatch):
    scene, X_WG = scene_and_pairs
    simulator = LiftSimulator(scene.obj, (panda, panda), LiftConfig())
    plant = simulator.lift.plant
    context = plant.GetMyMutableContextFromRoot(simulator.simulator.get_mutable_context())

    def diverge(calls):
        if calls == 4:  # a velocity blows up in the first episode (Drake's setters refuse NaN)
            state = context.get_mutable_discrete_state_vector()
            state.SetAtIndex(state.size() - 1, np.nan)

    monkeypatch.setattr(simulator, "simulator", AdvanceHook(simulator.simulator, diverge))
    result = simulator.simulate(X_WG[:2])
    assert result.reason.tolist() == ["simulation_error", "held"]
    # A pose Drake rejects is reported too, without stopping the batch.
    X_bad = X_WG[:2].copy()
    X_bad[0, 0, :3, :3] *= 2.0  # not a rotation
    assert simulator.simulate(X_bad).reason.tolist() == ["simulation_error", "held"]


def test_simulators_are_built_once_per_mesh_and_reused_across_masses(box_path, panda):
    cache = SimulatorCache()
    config = LiftConfig()
    first = cache.get(box(box_path, 2.0), (panda, panda), config)
    second = cache.get(box(box_path, 7.0), (panda, panda), config)
    assert first is second and cache.builds == 1
    cache.get(box(box_path, 2.0), (panda, panda), config.with_plant(time_step=1e-3))
    assert cache.builds == 2


def test_shake_is_seeded_and_a_firm_hold_survives_it(box_path, panda):
    obj = box(box_path, 1.0)
    scene = dg.GraspScene(box(box_path, 0.5 * limit_mass(obj, panda)), grippers=(panda, panda))
    config = LiftConfig(shake=ShakeConfig())
    X_WG = symmetric_pair(obj, panda)[None]
    a = dg.simulate_lift(scene, X_WG, config=config, workers=1, seed=3)
    b = dg.simulate_lift(scene, X_WG, config=config, workers=1, seed=3)
    c = dg.simulate_lift(scene, X_WG, config=config, workers=1, seed=4)
    assert a.reason[0] == "held"
    assert a.displacement[0] == b.displacement[0]
    assert a.displacement[0] != c.displacement[0]  # another shake axis
    assert a.end_time[0] == pytest.approx(config.end_time)


def test_cli_simulates_one_pair_and_writes_html(scene_and_pairs, box_path, tmp_path, capsys):
    _, X_WG = scene_and_pairs
    pairs = tmp_path / "pairs.npz"
    np.savez(pairs, X_WG=X_WG)
    html = tmp_path / "lift.html"
    argv = ["simulate", str(pairs), "--index", "1", "--mesh", str(box_path), "--mass", "6"]
    assert main([*argv, "--html", str(html), "--json"]) == 0
    outcome = json.loads(capsys.readouterr().out)
    assert outcome["reason"] == "held" and outcome["success"]
    text = html.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:2000].lower()
    assert len(text) > 100_000  # meshcat's viewer is embedded
    assert "set_animation" in text  # and the recorded episode


def test_cli_reports_a_bad_index(scene_and_pairs, box_path, tmp_path, capsys):
    _, X_WG = scene_and_pairs
    pairs = tmp_path / "pairs.json"
    pairs.write_text(json.dumps({"X_WG": X_WG.tolist()}))
    assert main(["simulate", str(pairs), "--index", "9", "--mesh", str(box_path)]) == 2
    assert "--index 9" in capsys.readouterr().err
