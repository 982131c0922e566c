"""Runs lift episodes on one lift diagram, built once and reset for every episode.

An episode (``LiftConfig``): reset the context to its defaults, place the mount frames at the
grasp poses, open the fingers, and check that no gripper overlaps the object or the other
gripper. Then, with the object weightless (an applied force cancels its weight at the centre of
mass: Drake's gravity is a plant constant, not a context parameter, so it cannot be switched in
a reused context), the fingers close and settle; the weight-cancelling force is removed; the
mounts lift both grippers, hold, and optionally shake. The state is checked every
``check_period``; the outcome is classified at the end (``lift_protocol.REASONS``).

The object's motion is measured in the grippers' mean frame M: origin at the midpoint of the two
gripper origins, orientation that of the left gripper. (Not the rotation nearest to the mean of
the two gripper rotations: grippers facing each other are about pi apart, where that mean is
ill-conditioned and flips by pi under sub-degree motions. The mounts keep the two grippers'
relative orientation fixed to a fraction of a degree, so any gripper-fixed orientation measures
the same relative motion.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.analysis import Simulator

from drake_grasp.grippers import GripperSpec
from drake_grasp.simulation.lift_diagram import (
    LiftDiagram,
    build_lift_diagram,
    mount_reference_trajectory,
)
from drake_grasp.simulation.lift_protocol import (
    REASON_DROPPED,
    REASON_EMPTY_GRASP,
    REASON_HELD,
    REASON_INITIAL_PENETRATION,
    REASON_ROTATED,
    REASON_SIMULATION_ERROR,
    REASON_SLIPPED,
    LiftConfig,
    LiftResult,
)

# The settled stop (``LiftConfig.stop_when_settled``): from SETTLE_WAIT s into the hold (the
# lift's slow-down transients have passed), an episode ends as held when its displacement and
# rotation, carried on to the end at their speed over the last SETTLE_WINDOW s, stay below
# SETTLE_MARGIN of the tolerances. On pipeline pairs the creep slows during the hold, so the
# linear extrapolation over-estimates the final motion: on 704 episodes of two seeded draws from
# the 20-object data set, run to their end, the stop would have changed no outcome with any
# wait from 0.05 s to 0.4 s; 0.1 s ends held episodes at 1.4 s instead of 1.7 s of 2.3 s
# (benchmarks/settle_replay.py, benchmarks/RESULTS.md).
SETTLE_WAIT = 0.1
SETTLE_WINDOW = 0.2
SETTLE_MARGIN = 0.7


@dataclass
class EpisodeOutcome:
    """The outcome of one episode (one row of a ``LiftResult``)."""

    reason: str
    displacement: float = np.nan
    rotation: float = np.nan
    end_time: float = 0.0
    forces: np.ndarray | None = None  # (T, 4, 3) when recorded


@dataclass(frozen=True)
class ClosedPadContacts:
    """The simulation's own contact surfaces of the four pads once the fingers have closed.

    Read at the end of closing (``LiftConfig.close_duration``, the object weightless), before
    gravity is switched on; positions are in the object's frame O (O = W at the object's rest
    pose, where the contact queries see it), so that they compare with contacts computed on
    the object at rest whatever the closing moved it. Pads [left 1, left 2, right 1, right 2].

    Attributes:
        touching: (4,) whether each pad has a hydroelastic contact surface with the object.
        area: (4,) each surface's area, m^2 (0 where not touching).
        p_OSc: (4, 3) each surface's area-weighted centroid in O, m (NaN where not touching).
        p_OCp: (4, 3) each surface's centre of pressure (pressure-weighted centroid) in O, m.
        f_O: (4, 3) each pad's contact force on the object in O, N.
        X_OG: (2, 4, 4) the left and right gripper frames in O at the end of closing (the
            closing pushes the free object: these are the poses the surfaces were pressed at).
    """

    touching: np.ndarray
    area: np.ndarray
    p_OSc: np.ndarray
    p_OCp: np.ndarray
    f_O: np.ndarray
    X_OG: np.ndarray


class LiftSimulator:
    """One lift diagram and its Simulator, reused for every episode of one object and gripper pair.

    Args:
        obj: the object (``GraspObject``).
        grippers: the (left, right) gripper specs.
        config: the lift protocol.
        meshcat: optional Meshcat for visualisation (``simulate`` then draws every episode).
    """

    def __init__(
        self,
        obj,
        grippers: tuple[GripperSpec, GripperSpec],
        config: LiftConfig | None = None,
        *,
        meshcat=None,
    ):
        self.config = config or LiftConfig()
        self.grippers = tuple(grippers)
        self.lift: LiftDiagram = build_lift_diagram(
            obj, self.grippers, self.config, meshcat=meshcat
        )
        self.simulator = Simulator(self.lift.diagram)
        self._context = self.simulator.get_mutable_context()
        self._plant_context = self.lift.plant.GetMyMutableContextFromRoot(self._context)
        self._default_context = self.lift.diagram.CreateDefaultContext()
        self._num_checks = self.config.num_checks
        self._geometry_owner = {}
        for arm_index, arm in enumerate(self.lift.arms):
            for geometry_id in arm.geometry_ids:
                self._geometry_owner[geometry_id] = (arm_index, -1)
            for finger, geometry_id in enumerate(arm.pad_geometry_ids):
                self._geometry_owner[geometry_id] = (arm_index, finger)
        self.set_object(obj)

    @property
    def forces_time(self) -> np.ndarray:
        """(T,) s, the times at which contact forces are sampled."""
        return self.config.check_period * np.arange(1, self._num_checks + 1)

    def set_object(self, obj) -> None:
        """Sets the mass properties of the next episodes' object (same mesh and friction).

        Mass, centre of mass and inertia are context parameters, so an object that differs from
        the built one only in them reuses the diagram.
        """
        self._inertia = np.asarray(obj.inertia, dtype=float)
        self._p_OOcm = np.asarray(obj.com, dtype=float)
        self._object_mass = float(obj.mass)
        self._set_load(self._object_mass)

    def _set_load(self, mass: float) -> None:
        """The episode's load: the object's shape at ``mass`` kg (inertia scaled with the mass)."""
        inertia = self._inertia * (mass / self._object_mass)
        I_BBcm_B = RotationalInertia(
            inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]
        )
        self._M_BBo_B = SpatialInertia.MakeFromCentralInertia(float(mass), self._p_OOcm, I_BBcm_B)
        self._mass = float(mass)

    def simulate(
        self,
        X_WG: np.ndarray,
        *,
        shake_axes_W: np.ndarray | None = None,
        record_forces: bool = False,
        masses: np.ndarray | None = None,
        disturbances_W: np.ndarray | None = None,
    ) -> LiftResult:
        """Runs one episode per pair, in order.

        Args:
            X_WG: (N, 2, 4, 4) poses of the left and right gripper frames G in W.
            shake_axes_W: (N, 3) unit shake axes, needed when the config has a shake.
            record_forces: also return the pads' contact forces every ``check_period``.
            masses: (N,) kg, the load of each episode; None for the object's own mass.
            disturbances_W: (N, P, 2, 3) unit force direction and torque axis in W of each of the
                P disturbance pulses, needed when the config has disturbances.

        Returns:
            The N outcomes.
        """
        outcomes = []
        for i, pair in enumerate(np.asarray(X_WG, dtype=float)):
            outcomes.append(
                self.run_episode(
                    pair,
                    shake_axis_W=None if shake_axes_W is None else shake_axes_W[i],
                    record_forces=record_forces,
                    mass=None if masses is None else float(masses[i]),
                    disturbance_W=None if disturbances_W is None else disturbances_W[i],
                )
            )
        return _as_result(outcomes, self.forces_time if record_forces else None)

    def run_episode(
        self,
        X_WG: np.ndarray,
        *,
        shake_axis_W: np.ndarray | None = None,
        record_forces: bool = False,
        mass: float | None = None,
        disturbance_W: np.ndarray | None = None,
    ) -> EpisodeOutcome:
        """Runs one episode of the (2, 4, 4) pair ``X_WG``; never raises for a physical failure.

        Args: as ``simulate``, for one episode (``mass`` in kg, ``disturbance_W`` (P, 2, 3)).
        """
        config = self.config
        if config.shake is not None and shake_axis_W is None:
            raise ValueError("the config has a shake: pass shake_axes_W (N, 3)")
        if config.disturbance is not None and disturbance_W is None:
            raise ValueError("the config has disturbances: pass disturbances_W (N, P, 2, 3)")
        self._set_load(self._object_mass if mass is None else mass)
        self._disturbance_W = disturbance_W
        forces = np.zeros((self._num_checks, 4, 3)) if record_forces else None
        try:
            self._reset(X_WG, shake_axis_W)
            overlap = self._initial_overlap()
        except (RuntimeError, ValueError):  # Drake rejected the pose (not a rigid transform)
            return EpisodeOutcome(REASON_SIMULATION_ERROR, forces=forces)
        if overlap:
            return EpisodeOutcome(REASON_INITIAL_PENETRATION, forces=forces)
        self._set_object_weightless(True)
        outcome = None
        X_MO_closed = None
        empty = False
        history: list[tuple[float, float, float]] = []  # (t s, displacement m, rotation rad)
        try:
            self.simulator.Initialize()
            for k in range(self._num_checks):
                t = (k + 1) * config.check_period
                self._advance_to(t)
                if not np.all(
                    np.isfinite(self.lift.plant.GetPositionsAndVelocities(self._plant_context))
                ):
                    outcome = EpisodeOutcome(REASON_SIMULATION_ERROR)
                    break
                if forces is not None:
                    forces[k] = self._pad_forces_on_object()
                if X_MO_closed is None and t >= config.close_duration - 1e-9:
                    X_MO_closed = self._X_MO()
                    self._set_object_weightless(False)
                    empty = not self._pads_touching().all()
                    if empty and config.stop_on_failure:
                        outcome = EpisodeOutcome(REASON_EMPTY_GRASP)
                        break
                if X_MO_closed is not None and config.stop_on_failure:
                    displacement, rotation = _relative_motion(
                        X_MO_closed, self._X_MO(), self._p_OOcm
                    )
                    if displacement > config.drop_distance:
                        outcome = EpisodeOutcome(REASON_DROPPED)
                        break
                    history.append((t, displacement, rotation))
                    reason = self._decided(history, record_forces)
                    if reason is not None:
                        outcome = EpisodeOutcome(reason)
                        break
        except RuntimeError:  # SAP did not converge, or Drake rejected a state
            outcome = EpisodeOutcome(REASON_SIMULATION_ERROR)
        end_time = float(self._context.get_time())
        if outcome is None:
            displacement, rotation = _relative_motion(X_MO_closed, self._X_MO(), self._p_OOcm)
            outcome = EpisodeOutcome(
                _classify(empty, self._pads_touching().all(), displacement, rotation, config),
                displacement,
                rotation,
            )
        elif X_MO_closed is not None and outcome.reason != REASON_SIMULATION_ERROR:
            outcome.displacement, outcome.rotation = _relative_motion(
                X_MO_closed, self._X_MO(), self._p_OOcm
            )
        outcome.end_time = end_time
        outcome.forces = forces
        return outcome

    def closed_contacts(self, X_WG: np.ndarray) -> ClosedPadContacts | None:
        """Closes the fingers of the (2, 4, 4) pair ``X_WG`` on the weightless object, as an
        episode does, and reads the pads' hydroelastic contact surfaces at the end of closing.

        Returns:
            The four pads' surfaces, or None where the open grippers overlap the object or
            each other (the episode would end as ``initial_penetration``).
        """
        self._set_load(self._object_mass)
        self._reset(np.asarray(X_WG, dtype=float), None)
        if self._initial_overlap():
            return None
        self._set_object_weightless(True)
        self.simulator.Initialize()
        self.simulator.AdvanceTo(self.config.close_duration)
        plant = self.lift.plant
        X_OW = np.linalg.inv(
            plant.EvalBodyPoseInWorld(self._plant_context, self.lift.object_body).GetAsMatrix4()
        )
        R_OW, p_OW = X_OW[:3, :3], X_OW[:3, 3]
        touching, area = np.zeros(4, bool), np.zeros(4)
        p_OSc, p_OCp, f_O = np.full((4, 3), np.nan), np.full((4, 3), np.nan), np.zeros((4, 3))
        results = plant.get_contact_results_output_port().Eval(self._plant_context)
        object_id = self.lift.object_geometry_id
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            id_m, id_n = surface.id_M(), surface.id_N()
            pad = id_m if id_n == object_id else id_n if id_m == object_id else None
            owner = self._geometry_owner.get(pad)
            if owner is None or owner[1] < 0:
                continue
            k = 2 * owner[0] + owner[1]
            # Per face: its area, centroid and the (linear) pressure at the centroid, whose
            # product with the area is the face's pressure integral.
            if surface.is_triangle():
                mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
            else:
                mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
            faces = range(mesh.num_faces())
            areas = np.array([mesh.area(f) for f in faces])
            centroids_W = np.array([mesh.element_centroid(f) for f in faces]).reshape(-1, 3)
            pressures = np.array(
                [field.EvaluateCartesian(f, c) for f, c in zip(faces, centroids_W, strict=True)]
            )
            weights = areas * pressures
            touching[k] = True
            area[k] = float(areas.sum())
            p_OSc[k] = R_OW @ np.asarray(surface.centroid()).reshape(3) + p_OW
            p_OCp[k] = R_OW @ (weights @ centroids_W / weights.sum()) + p_OW
            sign = -1.0 if id_n == object_id else 1.0  # F_Ac_W acts on the body of geometry M
            f_O[k] = R_OW @ (sign * info.F_Ac_W().translational())
        X_OG = np.stack(
            [
                X_OW @ plant.EvalBodyPoseInWorld(self._plant_context, arm.base).GetAsMatrix4()
                for arm in self.lift.arms
            ]
        )
        return ClosedPadContacts(
            touching=touching, area=area, p_OSc=p_OSc, p_OCp=p_OCp, f_O=f_O, X_OG=X_OG
        )

    def _decided(self, history: list, record_forces: bool) -> str | None:
        """The outcome if the checks so far decide it (``stop_on_slip``, ``stop_when_settled``).

        Args:
            history: (t, displacement, rotation) of every check since closing, s, m, rad.
            record_forces: forces over the whole episode are asked for (no settled stop).
        """
        config = self.config
        t, displacement, rotation = history[-1]
        remaining = config.end_time - t
        # Speeds over the last SETTLE_WINDOW (or since closing), m/s and rad/s.
        t0, d0, r0 = next((h for h in history if h[0] >= t - SETTLE_WINDOW - 1e-9), history[0])
        span = max(t - t0, config.check_period)
        speed, spin = (displacement - d0) / span, (rotation - r0) / span
        # A slip past the tolerance is a failure already; its reason stays "slipped" unless at
        # its speed it would reach the drop distance by the end (then the drop comes soon).
        slipped = (
            displacement > config.translation_tolerance or rotation > config.rotation_tolerance
        )
        reaches_drop = displacement + max(speed, 0.0) * remaining > config.drop_distance
        if config.stop_on_slip and slipped and not reaches_drop:
            held = self._pads_touching().all()
            return _classify(False, held, displacement, rotation, config)
        settling = config.disturbance is None and config.shake is None and not record_forces
        if (
            config.stop_when_settled
            and settling
            and remaining > 1e-9
            and t >= config.hold_start + SETTLE_WAIT - 1e-9
        ):
            # Grippers still and the load constant: the creep of a held object only slows down,
            # so its motion at the end is at most the present one carried on at its speed.
            d_end = displacement + max(speed, 0.0) * remaining
            r_end = rotation + max(spin, 0.0) * remaining
            if (
                d_end < SETTLE_MARGIN * config.translation_tolerance
                and r_end < SETTLE_MARGIN * config.rotation_tolerance
                and self._pads_touching().all()
            ):
                return REASON_HELD
        return None

    def _advance_to(self, t: float) -> None:
        """Advances to ``t``, updating the disturbance wrench at every plant step it acts in."""
        disturbance = self.config.disturbance
        if disturbance is None:
            self.simulator.AdvanceTo(t)
            return
        t_start, dt = self.config.disturbance_start, self.config.plant.time_step
        t_end = t_start + disturbance.duration
        now = float(self._context.get_time())
        if t <= t_start or now >= t_end:
            self.simulator.AdvanceTo(t)
            return
        # The plant samples its applied-force input at the start of each step: setting the
        # wrench before every step gives the exact zero-order hold of the pulse envelope.
        step = int(np.floor(now / dt + 1e-9))
        while now < t - 1e-12:
            t_next = min((step + 1) * dt, t)
            if t_next > now + 1e-12:
                self._apply_object_wrench(now)
                self.simulator.AdvanceTo(t_next)
                now = t_next
            step += 1
        self._apply_object_wrench(now)

    def _apply_object_wrench(self, t: float) -> None:
        """Sets the disturbance wrench at time ``t`` (s) at the object's centre of mass."""
        disturbance = self.config.disturbance
        tau = t - self.config.disturbance_start
        envelope = disturbance.envelope(tau)
        direction_W, axis_W = self._disturbance_W[disturbance.pulse_index(tau)]
        g = float(np.linalg.norm(self.lift.plant.gravity_field().gravity_vector()))
        weight = self._mass * g
        f_W = envelope * disturbance.force_fraction * weight * np.asarray(direction_W)
        torque = disturbance.torque_fraction * weight * disturbance.lever_arm
        self._fix_object_wrench(envelope * torque * np.asarray(axis_W), f_W)

    def _fix_object_wrench(self, tau_W: np.ndarray, f_W: np.ndarray) -> None:
        force = ExternallyAppliedSpatialForce_[float]()
        force.body_index = self.lift.object_body.index()
        force.p_BoBq_B = self._p_OOcm
        force.F_Bq_W = SpatialForce(tau_W, f_W)
        port = self.lift.plant.get_applied_spatial_force_input_port()
        port.FixValue(self._plant_context, [force])

    def _reset(self, X_WG: np.ndarray, shake_axis_W: np.ndarray | None) -> None:
        lift, context, plant_context = self.lift, self._context, self._plant_context
        if self.config.shake is not None:
            lift.reference.UpdateTrajectory(mount_reference_trajectory(self.config, shake_axis_W))
        context.SetTimeStateAndParametersFrom(self._default_context)
        lift.object_body.SetSpatialInertiaInBodyFrame(plant_context, self._M_BBo_B)
        for arm, X in zip(lift.arms, X_WG, strict=True):
            arm.origin_frame.SetPoseInParentFrame(plant_context, RigidTransform(X[:3, 3]))
            arm.rotation_frame.SetPoseInParentFrame(
                plant_context, RigidTransform(RotationMatrix(X[:3, :3]), np.zeros(3))
            )
            for joint in arm.finger_joints:
                joint.set_translation(plant_context, arm.spec.finger_travel)
            # Fingers close at their velocity limit; with zero stiffness the positions are unused.
            speed = arm.closing_speed
            lift.plant.get_desired_state_input_port(arm.gripper_instance).FixValue(
                plant_context, np.array([0.0, 0.0, -speed, -speed])
            )
        lift.plant.get_actuation_input_port().FixValue(
            plant_context, np.zeros(lift.plant.num_actuated_dofs())
        )

    def _set_object_weightless(self, weightless: bool) -> None:
        g_W = self.lift.plant.gravity_field().gravity_vector()
        f_W = -self._mass * g_W if weightless else np.zeros(3)
        self._fix_object_wrench(np.zeros(3), f_W)

    def _query_object(self):
        scene_graph = self.lift.scene_graph
        return scene_graph.get_query_output_port().Eval(
            scene_graph.GetMyContextFromRoot(self._context)
        )

    def _contact_pairs(self):
        surfaces, point_pairs = self._query_object().ComputeContactSurfacesWithFallback(
            HydroelasticContactRepresentation.kPolygon
        )
        return [(s.id_M(), s.id_N()) for s in surfaces] + [(p.id_A, p.id_B) for p in point_pairs]

    def _initial_overlap(self) -> bool:
        """Whether a gripper overlaps the object or the other gripper with the fingers open."""
        for id_a, id_b in self._contact_pairs():
            owner_a, owner_b = self._geometry_owner.get(id_a), self._geometry_owner.get(id_b)
            if owner_a is not None or owner_b is not None:
                return True
        return False

    def _pads_touching(self) -> np.ndarray:
        """(2, 2) whether each pad [arm, finger] touches the object."""
        touching = np.zeros((2, 2), bool)
        object_id = self.lift.object_geometry_id
        for id_a, id_b in self._contact_pairs():
            other = id_b if id_a == object_id else id_a if id_b == object_id else None
            owner = self._geometry_owner.get(other)
            if owner is not None and owner[1] >= 0:
                touching[owner] = True
        return touching

    def _pad_forces_on_object(self) -> np.ndarray:
        """(4, 3) N, each pad's contact force on the object in W."""
        f_W = np.zeros((4, 3))
        results = self.lift.plant.get_contact_results_output_port().Eval(self._plant_context)
        object_id = self.lift.object_geometry_id
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            id_m, id_n = surface.id_M(), surface.id_N()
            # F_Ac_W acts on the body of geometry M.
            on_object = info.F_Ac_W().translational()
            pad = id_m if id_n == object_id else id_n if id_m == object_id else None
            if pad is None:
                continue
            sign = -1.0 if id_n == object_id else 1.0
            owner = self._geometry_owner.get(pad)
            if owner is not None and owner[1] >= 0:
                f_W[2 * owner[0] + owner[1]] += sign * on_object
        return f_W

    def _X_MO(self) -> np.ndarray:
        """X_MO: the object's pose in the grippers' mean frame M, (4, 4)."""
        plant, context = self.lift.plant, self._plant_context
        X_WG = [
            plant.EvalBodyPoseInWorld(context, arm.base).GetAsMatrix4() for arm in self.lift.arms
        ]
        X_WM = X_WG[0].copy()
        X_WM[:3, 3] = 0.5 * (X_WG[0][:3, 3] + X_WG[1][:3, 3])
        X_WO = plant.EvalBodyPoseInWorld(context, self.lift.object_body).GetAsMatrix4()
        return np.linalg.solve(X_WM, X_WO)


def _relative_motion(X_MO_a: np.ndarray, X_MO_b: np.ndarray, p_OOcm: np.ndarray):
    """Translation (m) of the object's com and rotation angle (rad) in M from pose a to pose b."""
    p_a = X_MO_a[:3, :3] @ p_OOcm + X_MO_a[:3, 3]
    p_b = X_MO_b[:3, :3] @ p_OOcm + X_MO_b[:3, 3]
    R_ab = X_MO_b[:3, :3] @ X_MO_a[:3, :3].T
    cos_angle = np.clip(0.5 * (np.trace(R_ab) - 1.0), -1.0, 1.0)
    return float(np.linalg.norm(p_b - p_a)), float(np.arccos(cos_angle))


def _classify(empty, held, displacement, rotation, config: LiftConfig) -> str:
    if empty:
        return REASON_EMPTY_GRASP
    if not held or displacement > config.drop_distance:
        return REASON_DROPPED
    if displacement > config.translation_tolerance:
        return REASON_SLIPPED
    if rotation > config.rotation_tolerance:
        return REASON_ROTATED
    return REASON_HELD


def _as_result(outcomes: list[EpisodeOutcome], forces_time: np.ndarray | None) -> LiftResult:
    reason = np.array([o.reason for o in outcomes], dtype=object)
    return LiftResult(
        success=reason == REASON_HELD,
        displacement=np.array([o.displacement for o in outcomes], dtype=float),
        rotation=np.array([o.rotation for o in outcomes], dtype=float),
        reason=reason,
        end_time=np.array([o.end_time for o in outcomes], dtype=float),
        forces_time=forces_time,
        forces=None
        if forces_time is None
        else np.stack([o.forces for o in outcomes])
        if outcomes
        else np.zeros((0, len(forces_time), 4, 3)),
    )
