"""The lift protocol: phases, gains, tolerances and the result of a batch of lift episodes.

The protocol follows the thesis' simulation benchmark (sections 4.3.2 and 5.4.3), run in Drake
instead of Isaac Gym: two floating grippers start open at the grasp poses with the object free
and weightless; the fingers close with the gripper's grip force and settle; gravity is switched
on; both grippers lift the object by ``lift_height`` and hold it for ``hold_duration``; an
optional shake (as ACRONYM does) makes the test harsher. The grasp succeeds when, at the end,
every finger pad of both grippers still touches the object and the object has moved relative to
the grippers by less than ``translation_tolerance`` and ``rotation_tolerance``.

Everything here is data: ``LiftConfig`` embeds Drake's ``MultibodyPlantConfig`` and loads from
YAML with Drake's ``yaml_load_typed``.
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlantConfig

# Why an episode ended as it did. The order is the order of precedence: the first that applies
# is reported.
REASON_HELD = "held"
REASON_INITIAL_PENETRATION = "initial_penetration"  # a gripper overlaps the object or the other
REASON_EMPTY_GRASP = "empty_grasp"  # after closing, a gripper's pads do not both touch the object
REASON_SIMULATION_ERROR = "simulation_error"  # solver failure or a non-finite state
REASON_DROPPED = "dropped"  # at the end a pad no longer touches, or the object fell away
REASON_SLIPPED = "slipped"  # still held, but translated more than the tolerance
REASON_ROTATED = "rotated"  # still held and in place, but rotated more than the tolerance
REASONS = (
    REASON_HELD,
    REASON_INITIAL_PENETRATION,
    REASON_EMPTY_GRASP,
    REASON_SIMULATION_ERROR,
    REASON_DROPPED,
    REASON_SLIPPED,
    REASON_ROTATED,
)


# SAP's near-rigid threshold beta. Drake's default (1.0) saturates the stiffness of stiff
# contacts, which lets a squeezed finger creep along the object (a box held at 80% of its friction
# limit slid 4 mm in 1.9 s at 2 ms steps, and the holding limit fell 11% below 4 mu F / g).
# With 0.01, as Drake's documentation advises for near-rigid contact, the limit is the same
# (0.95 of 4 mu F / g, the lift's 5% acceleration) at every step from 1 to 6 ms, and at 0.5 ms
# with beta = 1 (benchmarks/RESULTS.md).
SAP_NEAR_RIGID_THRESHOLD = 0.01


def default_lift_plant_config() -> MultibodyPlantConfig:
    """The plant of the lift simulation: SAP (needed for drake:mimic and implicit PD).

    The time step, 4 ms, is the largest that passed the agreement test against the 1 ms
    reference (``reference_lift_config``) on 110 pairs drawn from data set files built by the
    pipeline: 96.4 % identical outcomes, where 4.5 ms gave 94.5 %, 5 ms 93.6 % and 6 ms 94.5 %
    (on 110 randomly paired antipodal grasps 6 ms had given 98.2 %; benchmarks/RESULTS.md).
    """
    return MultibodyPlantConfig(
        time_step=4.0e-3,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
        sap_near_rigid_threshold=SAP_NEAR_RIGID_THRESHOLD,
    )


@dataclass
class MountGains:
    """PD gains of the six single-axis joints that hold a floating gripper (SAP's implicit PD).

    The translational stiffness keeps a gripper within 0.3 mm of its reference under the weight
    of a 6 kg object shared by two grippers (29 N); the rotational stiffness within 3 mrad under
    that load on a 0.1 m lever. The damping ratios are above critical for the gripper's mass and
    inertia. The object's motion is measured relative to the grippers, so this compliance does
    not enter the success test.

    Attributes:
        translation_stiffness: N/m, per prismatic joint.
        translation_damping: N s/m.
        rotation_stiffness: N m/rad, per revolute joint.
        rotation_damping: N m s/rad.
    """

    translation_stiffness: float = 1.0e5
    translation_damping: float = 2.0e3
    rotation_stiffness: float = 1.0e3
    rotation_damping: float = 20.0


@dataclass
class ShakeConfig:
    """An optional shake after the hold (ACRONYM's harsher test): both grippers oscillate together.

    The motion is a translation of both grippers along a unit axis that is vertical blended with a
    horizontal direction drawn from the episode's seed, ``amplitude * sin(2 pi frequency t)``.

    Attributes:
        amplitude: m.
        frequency: Hz.
        duration: s (whole cycles are advised).
    """

    amplitude: float = 0.02
    frequency: float = 2.0
    duration: float = 1.0


@dataclass
class LiftConfig:
    """The lift protocol and its simulation settings.

    Attributes:
        plant: Drake's plant configuration (time step, SAP, hydroelastic contact).
        close_duration: s with the object weightless while the fingers close at the finger
            joints' velocity limit (from the SDF) and settle; long enough for a full closing
            (0.04 m at 0.2 m/s is 0.2 s) plus 0.1 s to settle.
        closing_force_margin: the fingers are velocity controlled with damping gain
            ``closing_force_margin * grip_force / closing_speed``, so a blocked finger pushes with
            the saturated effort, exactly the grip force.
        settle_duration: s with gravity on before the lift starts.
        lift_height: m, straight up in W, for both grippers.
        lift_speed: m/s, cruise speed of the lift (trapezoidal velocity profile).
        lift_acceleration: m/s^2, of the lift's speed-up and slow-down. 0.5 m/s^2 is 5% of g:
            the lift's inertial load changes the friction a hold needs by at most 5%, so the
            simulated holding limit stays within 5% of the static one (4 mu F >= m g).
        hold_duration: s at the top.
        shake: the optional shake after the hold, or None.
        translation_tolerance: m; largest motion of the object's centre of mass relative to the
            grippers' mean frame, between the end of closing and the end, of a success. Loading
            the compliant pads with the weight moves a held object by tenths of a millimetre
            (a box at 80% of its friction limit: 0.3-0.8 mm); 1 cm over the 2 s after closing
            is a sustained slip of 5 mm/s, a fifth of the 5.4 cm Panda pad length.
        rotation_tolerance: rad (5.7 degrees); same for the object's rotation, which also moves
            the centre of mass of an object held far from it (0.1 rad at 0.1 m is 1 cm).
        drop_distance: m; an object that has moved this far relative to the grippers (about the
            pad length) has fallen out (stops the episode early when ``stop_on_failure``).
        check_period: s between checks of the state (and force samples when recorded).
        stop_on_failure: end an episode as soon as its outcome is decided (an empty grasp after
            closing, a drop, a non-finite state); the outcome is the same, only faster.
        gains: the PD gains holding the grippers.
    """

    plant: MultibodyPlantConfig = field(default_factory=default_lift_plant_config)
    close_duration: float = 0.30
    closing_force_margin: float = 10.0
    settle_duration: float = 0.10
    lift_height: float = 0.10
    lift_speed: float = 0.20
    lift_acceleration: float = 0.50
    hold_duration: float = 1.00
    shake: ShakeConfig | None = None
    translation_tolerance: float = 0.01
    rotation_tolerance: float = 0.10
    drop_distance: float = 0.05
    check_period: float = 0.05
    stop_on_failure: bool = True
    gains: MountGains = field(default_factory=MountGains)

    def __post_init__(self) -> None:
        for name in (
            "close_duration",
            "lift_speed",
            "lift_acceleration",
            "check_period",
            "translation_tolerance",
            "rotation_tolerance",
            "drop_distance",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"LiftConfig.{name} must be positive, got {getattr(self, name)}")
        checks = self.close_duration / self.check_period
        if abs(checks - round(checks)) > 1e-9:
            raise ValueError(
                f"LiftConfig.close_duration ({self.close_duration} s) must be a multiple of "
                f"check_period ({self.check_period} s): gravity is switched on at a check"
            )

    @property
    def num_checks(self) -> int:
        """Checks of one episode; the last is at or just after ``end_time``."""
        return int(np.ceil(self.end_time / self.check_period - 1e-9))

    @property
    def lift_start(self) -> float:
        """Time at which gravity is on and the lift begins, s."""
        return self.close_duration + self.settle_duration

    @property
    def lift_ramp_duration(self) -> float:
        """Duration of the lift's speed-up (and of its slow-down), s."""
        ramp = self.lift_speed / self.lift_acceleration
        # A short lift never reaches the cruise speed: a triangular profile.
        return min(ramp, float(np.sqrt(self.lift_height / self.lift_acceleration)))

    @property
    def lift_duration(self) -> float:
        """Duration of the lift, s."""
        ramp = self.lift_ramp_duration
        cruise_speed = self.lift_acceleration * ramp
        return 2.0 * ramp + (self.lift_height - cruise_speed * ramp) / cruise_speed

    @property
    def hold_start(self) -> float:
        """Time at which the grippers reach the top, s."""
        return self.lift_start + self.lift_duration

    @property
    def end_time(self) -> float:
        """Duration of one episode, s."""
        shake = self.shake.duration if self.shake is not None else 0.0
        return self.hold_start + self.hold_duration + shake

    def with_time_step(self, time_step: float) -> "LiftConfig":
        """A copy with another plant time step (e.g. the careful reference)."""
        plant = MultibodyPlantConfig(**{**_struct_fields(self.plant), "time_step": time_step})
        return dataclasses.replace(self, plant=plant)

    def cache_key(self) -> str:
        """A string identifying every setting that changes the built diagram or the episode."""
        return repr({**dataclasses.asdict(self), "plant": _struct_fields(self.plant)})

    def __getstate__(self) -> dict:
        # Drake's config structs do not pickle; a worker process receives their fields.
        return {**self.__dict__, "plant": _struct_fields(self.plant)}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({**state, "plant": MultibodyPlantConfig(**state["plant"])})

    @staticmethod
    def from_yaml(path: str | Path) -> "LiftConfig":
        """Loads a config from a YAML file; fields not given keep their defaults."""
        from pydrake.common.yaml import yaml_load_typed

        return yaml_load_typed(schema=LiftConfig, filename=str(path), defaults=LiftConfig())


REFERENCE_TIME_STEP = 1.0e-3


def reference_lift_config(config: LiftConfig | None = None) -> LiftConfig:
    """The careful reference that fast settings are validated against: ``config`` at 1 ms steps."""
    return (config or LiftConfig()).with_time_step(REFERENCE_TIME_STEP)


def _struct_fields(config: MultibodyPlantConfig) -> dict:
    return {f.name: getattr(config, f.name) for f in config.__fields__}


@dataclass(frozen=True)
class LiftResult:
    """Outcomes of N lift episodes.

    Attributes:
        success: (N,) bool, reason == "held".
        displacement: (N,) m, translation of the object's centre of mass relative to the
            grippers' mean frame M between the end of closing and the end of the episode (NaN
            where closing was not simulated).
        rotation: (N,) rad, angle of the object's rotation relative to M over the same span.
        reason: (N,) str, one of ``REASONS``.
        end_time: (N,) s, simulated time at which each episode ended.
        forces_time: (T,) s, sample times of ``forces`` (None unless forces were recorded).
        forces: (N, T, 4, 3) N, f_W: total contact force of each finger pad on the object
            [left finger 1, left finger 2, right finger 1, right finger 2] expressed in W,
            zero where the episode had ended (None unless recorded).
    """

    success: np.ndarray
    displacement: np.ndarray
    rotation: np.ndarray
    reason: np.ndarray
    end_time: np.ndarray
    forces_time: np.ndarray | None = None
    forces: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.success)

    @staticmethod
    def concatenate(parts: list["LiftResult"]) -> "LiftResult":
        """Joins results of consecutive chunks of pairs, in order."""
        forces = None
        if parts and parts[0].forces is not None:
            forces = np.concatenate([p.forces for p in parts])
        return LiftResult(
            success=np.concatenate([p.success for p in parts]),
            displacement=np.concatenate([p.displacement for p in parts]),
            rotation=np.concatenate([p.rotation for p in parts]),
            reason=np.concatenate([p.reason for p in parts]),
            end_time=np.concatenate([p.end_time for p in parts]),
            forces_time=parts[0].forces_time if parts else None,
            forces=forces,
        )
