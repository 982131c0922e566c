"""The lift protocol: phases, gains, tolerances and the result of a batch of lift episodes.

The protocol follows the thesis' simulation benchmark (sections 4.3.2 and 5.4.3), run in Drake
instead of Isaac Gym: two floating grippers start open at the grasp poses with the object free
and weightless; the fingers close with the gripper's grip force and settle; gravity is switched
on; both grippers lift the object by ``lift_height`` and hold it for ``hold_duration``; optional
random force and torque disturbances on the object (``DisturbanceConfig``) and an optional shake
(as ACRONYM does) make the test harsher. The lifted load is the object's own mass by default, a
fixed mass, or a fraction of each pair's capacity (``LoadConfig``). The grasp succeeds when, at
the end, every finger pad of both grippers still touches the object and the object has moved
relative to the grippers by less than ``translation_tolerance`` and ``rotation_tolerance``.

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

    The output ports are not sampled: an episode reads contact results at a few checks only,
    and sampled ports store every step's (7 % of an episode's time; the trajectory is the same
    to the bit). Recorded pad forces are then those of the step that starts at each check
    rather than of the step that ended there.
    """
    return MultibodyPlantConfig(
        time_step=4.0e-3,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
        sap_near_rigid_threshold=SAP_NEAR_RIGID_THRESHOLD,
        use_sampled_output_ports=False,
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

    @property
    def peak_acceleration(self) -> float:
        """Peak acceleration of the shake, m/s^2: amplitude (2 pi frequency)^2."""
        return self.amplitude * (2.0 * np.pi * self.frequency) ** 2

    @staticmethod
    def from_peak_acceleration(
        peak_acceleration: float, *, frequency: float = 2.0, duration: float = 1.0
    ) -> "ShakeConfig":
        """A shake of the stated peak acceleration (m/s^2) at ``frequency`` (Hz)."""
        amplitude = peak_acceleration / (2.0 * np.pi * frequency) ** 2
        return ShakeConfig(amplitude=amplitude, frequency=frequency, duration=duration)


@dataclass
class DisturbanceConfig:
    """Force and torque disturbances on the object after the hold, grippers still.

    ``pulses`` consecutive pulses of ``pulse_duration`` each; a pulse ramps up over
    ``ramp_duration`` (raised cosine), stays at its peak, and ramps down, so that the load is
    quasi-static (no impact doubles it). Pulse k applies at the object's centre of mass a force of
    magnitude ``force_fraction * m g`` along a unit direction and a torque of magnitude
    ``torque_fraction * m g * lever_arm`` about a unit axis, both in W, m being the lifted load
    (``LoadConfig``). Directions and axes are uniform on the sphere, drawn from the batch seed
    and the pair's index (so the same seed gives the same disturbances), unless fixed here.

    Attributes:
        force_fraction: peak force as a fraction of the load's weight m g.
        torque_fraction: peak torque as a fraction of m g ``lever_arm``.
        lever_arm: m, the lever arm of the torque's reference (a force m g at 0.1 m).
        pulses: number of pulses (each with its own direction and axis).
        pulse_duration: s, each pulse including its ramps.
        ramp_duration: s, rise (and fall) time of a pulse.
        force_direction: fixed unit direction of every pulse's force in W (e.g. [0, 0, -1] adds
            to the weight), or None for seeded random directions.
        torque_axis: fixed unit axis of every pulse's torque in W, or None for random axes.
    """

    force_fraction: float = 0.5
    torque_fraction: float = 0.0
    lever_arm: float = 0.1
    pulses: int = 4
    pulse_duration: float = 0.5
    ramp_duration: float = 0.1
    force_direction: list[float] | None = None
    torque_axis: list[float] | None = None

    def __post_init__(self) -> None:
        if self.pulses < 1 or not self.pulse_duration > 0.0:
            raise ValueError(
                f"DisturbanceConfig: pulses ({self.pulses}) and pulse_duration "
                f"({self.pulse_duration} s) must be positive"
            )
        if not 0.0 <= self.ramp_duration <= 0.5 * self.pulse_duration:
            raise ValueError(
                f"DisturbanceConfig.ramp_duration ({self.ramp_duration} s) must be within "
                f"[0, pulse_duration / 2] ([0, {0.5 * self.pulse_duration}] s)"
            )
        for name in ("force_direction", "torque_axis"):
            value = getattr(self, name)
            if value is not None and (len(value) != 3 or not np.linalg.norm(value) > 0.0):
                raise ValueError(f"DisturbanceConfig.{name} must be a non-zero 3-vector or None")

    @property
    def duration(self) -> float:
        """Duration of the disturbance phase, s."""
        return self.pulses * self.pulse_duration

    def envelope(self, t: float) -> float:
        """The pulse envelope in [0, 1] at time ``t`` (s) from the start of the phase."""
        if not 0.0 <= t < self.duration:
            return 0.0
        tau = t - self.pulse_duration * np.floor(t / self.pulse_duration)
        rise = self.ramp_duration
        if rise <= 0.0:
            return 1.0
        ramp = min(tau, self.pulse_duration - tau) / rise
        return 1.0 if ramp >= 1.0 else 0.5 * (1.0 - np.cos(np.pi * ramp))

    def pulse_index(self, t: float) -> int:
        """The pulse that time ``t`` (s, from the start of the phase) falls in."""
        return int(min(max(t, 0.0) // self.pulse_duration, self.pulses - 1))


LOAD_MODES = ("object", "fixed", "capacity")


@dataclass
class LoadConfig:
    """The mass the grippers lift (the object's geometry and centre of mass stay as they are).

    A load other than the object's own mass scales the object's mass and inertia together (the
    same shape at another uniform density).

    Attributes:
        mode: "object" (the object's own mass), "fixed" (``mass`` for every pair), or
            "capacity" (``fraction`` of each pair's capacity, the largest mass the pair holds,
            which the caller computes, e.g. with the force-closure solver, and passes to
            ``simulate_lift(..., capacity=...)``).
        mass: kg, the load in "fixed" mode.
        fraction: of each pair's capacity, in "capacity" mode.
    """

    mode: str = "object"
    mass: float = 1.0
    fraction: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in LOAD_MODES:
            raise ValueError(f"LoadConfig.mode must be one of {LOAD_MODES}, got {self.mode!r}")
        if not (self.mass > 0.0 and self.fraction > 0.0):
            raise ValueError(
                f"LoadConfig.mass ({self.mass}) and fraction ({self.fraction}) must be positive"
            )

    def masses(
        self, object_mass: float, num_pairs: int, capacity: np.ndarray | None = None
    ) -> np.ndarray:
        """(num_pairs,) kg, the load of each pair.

        Args:
            object_mass: kg, the object's own mass.
            num_pairs: pairs in the batch.
            capacity: (num_pairs,) kg, each pair's capacity; required in "capacity" mode.

        Raises:
            ValueError: "capacity" mode without a finite, positive capacity per pair.
        """
        if self.mode == "object":
            return np.full(num_pairs, float(object_mass))
        if self.mode == "fixed":
            return np.full(num_pairs, float(self.mass))
        if capacity is None:
            raise ValueError(
                "LoadConfig(mode='capacity') needs each pair's capacity: pass "
                "simulate_lift(..., capacity=KG) with one mass (kg) per pair"
            )
        capacity = np.asarray(capacity, dtype=float).reshape(-1)
        if len(capacity) != num_pairs or not np.all(np.isfinite(capacity) & (capacity > 0.0)):
            raise ValueError(
                f"capacity must hold {num_pairs} positive finite masses (kg), one per pair; "
                f"got shape {capacity.shape}"
            )
        return self.fraction * capacity


@dataclass
class LiftConfig:
    """The lift protocol and its simulation settings.

    Attributes:
        plant: Drake's plant configuration (time step, SAP, hydroelastic contact).
        close_duration: s with the object weightless while the fingers close at the finger
            joints' velocity limit (from the SDF) and settle; long enough for a full closing
            (0.04 m at 0.2 m/s is 0.2 s) plus 0.1 s to settle.
        closing_force_margin: the fingers are velocity controlled with damping gain
            ``closing_force_margin * grip_force / closing_speed``, so a blocked finger's
            actuator pushes with the saturated effort, exactly the grip force F; the drake:mimic
            coupling can pass load from one finger to the other, so the two pads' pushes sum to
            2F (F each when nothing else loads them; the label bounds each at F, see
            docs/design.md, "Physics presets").
        settle_duration: s with gravity on before the lift starts.
        lift_height: m, straight up in W, for both grippers.
        lift_speed: m/s, cruise speed of the lift (trapezoidal velocity profile).
        lift_acceleration: m/s^2, of the lift's speed-up and slow-down. 0.5 m/s^2 is 5% of g:
            the lift's inertial load changes the friction a hold needs by at most 5%, so the
            simulated holding limit stays within 5% of the static one (4 mu F >= m g).
        hold_duration: s at the top.
        disturbance: optional force and torque disturbances on the object after the hold, or
            None.
        shake: the optional shake after the hold (and the disturbances), or None.
        load: the lifted mass (the object's own by default).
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
        stop_on_slip: with ``stop_on_failure``, also end it as ``slipped`` (``rotated``) once
            the object has moved (rotated) relative to the grippers by more than the tolerance,
            unless at its current speed it would pass ``drop_distance`` by the end (then it goes
            on to its drop). A slip past the tolerance does not come back (a held object does
            not slide up), so success is decided; only a later acceleration into a drop could
            change the failure's reason. False runs such episodes to the end (the behaviour
            before this option; ``reference_lift_config`` keeps it).
        stop_when_settled: with ``stop_on_failure``, also end an episode as ``held`` during the
            hold once its relative motion, carried on to the end at its present speed, stays
            below 70 % of both tolerances (never with disturbances, a shake or recorded
            forces, which need the whole episode); its displacement and rotation are then
            those at the stop. False runs held episodes to the end.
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
    disturbance: DisturbanceConfig | None = None
    shake: ShakeConfig | None = None
    load: LoadConfig = field(default_factory=LoadConfig)
    translation_tolerance: float = 0.01
    rotation_tolerance: float = 0.10
    drop_distance: float = 0.05
    check_period: float = 0.05
    stop_on_failure: bool = True
    stop_on_slip: bool = True
    stop_when_settled: bool = True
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
    def disturbance_start(self) -> float:
        """Time at which the disturbances begin (the end of the hold), s."""
        return self.hold_start + self.hold_duration

    @property
    def shake_start(self) -> float:
        """Time at which the shake begins (after the hold and the disturbances), s."""
        disturbance = self.disturbance.duration if self.disturbance is not None else 0.0
        return self.disturbance_start + disturbance

    @property
    def end_time(self) -> float:
        """Duration of one episode, s."""
        shake = self.shake.duration if self.shake is not None else 0.0
        return self.shake_start + shake

    def with_plant(self, **fields) -> "LiftConfig":
        """A copy whose plant config has these ``MultibodyPlantConfig`` fields changed.

        For example ``with_plant(time_step=1e-3)``, the careful reference's step.
        """
        plant = MultibodyPlantConfig(**{**_struct_fields(self.plant), **fields})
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
    """The careful reference that fast settings are validated against: ``config`` at 1 ms steps.

    Every episode runs to its end or its drop (``stop_on_slip`` and ``stop_when_settled`` off),
    so the reference also checks the early stops.
    """
    reference = (config or LiftConfig()).with_plant(time_step=REFERENCE_TIME_STEP)
    return dataclasses.replace(reference, stop_on_slip=False, stop_when_settled=False)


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
            [left finger 1, left finger 2, right finger 1, right finger 2] expressed in W, over
            the plant step that starts at each sample time (the step that ends there when
            ``plant.use_sampled_output_ports`` is on); zero where the episode had ended (None
            unless recorded).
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
