"""The harder lift protocols: a fixed or capacity-scaled load, force and torque disturbances, YAML.

Hand values on the box of ``test_simulation_physics``: two Panda hands squeeze it with F = 70 N on
four contacts of friction mu, so they hold at most 4 mu F (11.42 kg under g). With the grippers
still, a downward force d m g on the centre of mass makes the load m (1 + d) g: the box drops
once m (1 + d) g > 4 mu F, so the held mass falls from 4 mu F / g to 4 mu F / (g (1 + d)).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_simulation_physics import G, box, limit_mass, symmetric_pair

import drake_grasp as dg
from drake_grasp.simulation import DisturbanceConfig, LiftConfig, LoadConfig, ShakeConfig
from drake_grasp.simulation.simulate_lift import disturbance_directions

pytest_plugins = ["test_simulation_physics"]

DOWNWARD = 0.5  # d: the disturbance adds half the weight


def downward_disturbance() -> DisturbanceConfig:
    """One quasi-static pulse straight down: 0.2 s raised-cosine ramps around a 0.6 s plateau."""
    return DisturbanceConfig(
        force_fraction=DOWNWARD,
        pulses=1,
        pulse_duration=1.0,
        ramp_duration=0.2,
        force_direction=[0.0, 0.0, -1.0],
    )


def test_a_downward_disturbance_lowers_the_held_mass_to_the_hand_value(box_path, panda):
    template = box(box_path, 1.0)
    predicted = limit_mass(template, panda) / (1.0 + DOWNWARD)  # 7.61 kg
    scene = dg.GraspScene(template, grippers=(panda, panda))
    X_WG = np.stack([symmetric_pair(template, panda)] * 2)
    disturbed = LiftConfig(
        disturbance=downward_disturbance(), load=LoadConfig(mode="capacity", fraction=1.0)
    )
    capacity = predicted * np.array([0.95, 1.05])  # loads 5 % either side of the prediction
    result = dg.simulate_lift(scene, X_WG, config=disturbed, workers=1, capacity=capacity)
    assert result.reason.tolist()[0] == "held"
    assert not result.success[1] and result.reason[1] in ("slipped", "dropped")
    # The same 1.05 x load holds without the disturbance (it is 0.70 x 4 mu F / g).
    plain = LiftConfig(load=LoadConfig(mode="fixed", mass=float(capacity[1])))
    assert dg.simulate_lift(scene, X_WG[:1], config=plain, workers=1).reason[0] == "held"


def test_the_simulation_lifts_the_fixed_load_mass(box_path, panda):
    obj = box(box_path, 1.0)  # its own mass is 1 kg; the load is 5 kg
    config = LiftConfig(load=LoadConfig(mode="fixed", mass=5.0))
    scene = dg.GraspScene(obj, grippers=(panda, panda))
    result = dg.simulate_lift(
        scene, symmetric_pair(obj, panda), config=config, workers=1, record_forces=True
    )
    assert result.success[0]
    t, f_W = result.forces_time, result.forces[0]
    hold = (t > config.hold_start + 0.2) & (t <= config.end_time)
    # The pads carry the load's weight, 5 kg g, not the object's 1 kg g.
    np.testing.assert_allclose(f_W[hold][:, :, 2].sum(axis=1), 5.0 * G, rtol=0.02)


def test_load_masses_and_their_errors():
    np.testing.assert_array_equal(LoadConfig().masses(2.0, 3), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(LoadConfig(mode="fixed", mass=4.0).masses(2.0, 2), [4.0, 4.0])
    capacity = np.array([10.0, 6.0])
    scaled = LoadConfig(mode="capacity", fraction=0.5).masses(2.0, 2, capacity)
    np.testing.assert_array_equal(scaled, [5.0, 3.0])
    with pytest.raises(ValueError, match="capacity=KG"):
        LoadConfig(mode="capacity").masses(2.0, 2)
    with pytest.raises(ValueError, match="2 positive finite masses"):
        LoadConfig(mode="capacity").masses(2.0, 2, np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="mode must be one of"):
        LoadConfig(mode="heavy")


def test_disturbances_are_seeded_per_pair_and_fixed_axes_are_kept():
    config = DisturbanceConfig(pulses=3)
    a = disturbance_directions(config, 0, np.array([0, 1, 2]))
    b = disturbance_directions(config, 0, np.array([2]))
    assert a.shape == (3, 3, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0)
    np.testing.assert_array_equal(a[2], b[0])  # depends on the pair's index, not the chunk
    assert not np.allclose(a[0], a[1])
    assert not np.allclose(a, disturbance_directions(config, 1, np.array([0, 1, 2])))
    fixed = DisturbanceConfig(force_direction=[0, 0, -2], torque_axis=[1, 0, 0])
    d = disturbance_directions(fixed, 5, np.array([7]))
    np.testing.assert_array_equal(d[0, :, 0], [[0, 0, -1]] * 4)
    np.testing.assert_array_equal(d[0, :, 1], [[1, 0, 0]] * 4)


def test_pulse_envelope_is_quasi_static():
    pulse = DisturbanceConfig(pulses=2, pulse_duration=1.0, ramp_duration=0.2)
    assert pulse.duration == 2.0
    assert [pulse.envelope(t) for t in (0.0, 0.1, 0.5, 0.9, 1.1, 2.0)] == pytest.approx(
        [0.0, 0.5, 1.0, 0.5, 0.5, 0.0]
    )
    assert pulse.pulse_index(1.5) == 1


def test_phases_follow_each_other(box_path):
    config = LiftConfig(disturbance=DisturbanceConfig(), shake=ShakeConfig())
    assert config.disturbance_start == pytest.approx(config.hold_start + config.hold_duration)
    assert config.shake_start == pytest.approx(config.disturbance_start + 2.0)
    assert config.end_time == pytest.approx(config.shake_start + 1.0)
    # Peak acceleration of the default shake: A (2 pi f)^2 = 0.02 (4 pi)^2.
    assert ShakeConfig().peak_acceleration == pytest.approx(0.02 * (4 * np.pi) ** 2)
    shake = ShakeConfig.from_peak_acceleration(5.0, frequency=3.0)
    assert shake.amplitude * (6 * np.pi) ** 2 == pytest.approx(5.0)


def test_yaml_loads_the_new_fields_and_defaults_stay(tmp_path):
    path = tmp_path / "lift.yaml"
    path.write_text("{}\n")
    assert LiftConfig.from_yaml(path).cache_key() == LiftConfig().cache_key()
    path.write_text(
        "hold_duration: 0.5\n"
        "load: {mode: fixed, mass: 3.5}\n"
        "disturbance:\n"
        "  force_fraction: 0.3\n"
        "  torque_fraction: 0.2\n"
        "  lever_arm: 0.05\n"
        "  pulses: 2\n"
        "  force_direction: [0, 0, -1]\n"
        "shake: {amplitude: 0.01}\n"
    )
    config = LiftConfig.from_yaml(path)
    assert config.hold_duration == 0.5
    assert config.load == LoadConfig(mode="fixed", mass=3.5)
    assert config.disturbance == DisturbanceConfig(
        force_fraction=0.3,
        torque_fraction=0.2,
        lever_arm=0.05,
        pulses=2,
        force_direction=[0.0, 0.0, -1.0],
    )
    assert config.shake == ShakeConfig(amplitude=0.01)


def test_a_settled_hold_ends_early_with_the_full_episodes_outcome(box_path, panda):
    obj = box(box_path, 0.6 * limit_mass(box(box_path, 1.0), panda))
    scene = dg.GraspScene(obj, grippers=(panda, panda))
    X_WG = symmetric_pair(obj, panda)
    fast = dg.simulate_lift(scene, X_WG, workers=1)
    full = dg.simulate_lift(
        scene, X_WG, workers=1, config=LiftConfig(stop_when_settled=False, stop_on_slip=False)
    )
    assert fast.reason[0] == full.reason[0] == "held"
    config = LiftConfig()
    assert config.hold_start < fast.end_time[0] < full.end_time[0] == pytest.approx(config.end_time)
    assert fast.displacement[0] <= full.displacement[0] + 1e-4  # the creep only slows down


def test_simulate_pair_replays_the_batch_episode_with_disturbances(box_path, panda):
    from drake_grasp.simulation import simulate_pair

    obj = box(box_path, 1.0)
    config = LiftConfig(
        load=LoadConfig(mode="fixed", mass=3.0),
        disturbance=DisturbanceConfig(
            force_fraction=0.3, torque_fraction=0.3, pulses=2, pulse_duration=0.3
        ),
    )
    X_WG = np.stack([symmetric_pair(obj, panda, offset=0.06), symmetric_pair(obj, panda)])
    scene = dg.GraspScene(obj, grippers=(panda, panda))
    batch = dg.simulate_lift(scene, X_WG, config=config, workers=1, seed=5)
    single = simulate_pair(obj, (panda, panda), X_WG[1], config=config, seed=5, index=1)
    assert batch.reason[1] == single.reason[0] == "held"
    # Same seeded wrenches, same load: the same motion (with disturbances a fresh simulator and
    # a reused one differ by about 5e-8 m in the displacement; without, they are bit-identical).
    assert single.displacement[0] == pytest.approx(batch.displacement[1], rel=1e-3)
    other = simulate_pair(obj, (panda, panda), X_WG[1], config=config, seed=6, index=1)
    assert other.rotation[0] != pytest.approx(single.rotation[0], rel=1e-2)  # other wrenches
