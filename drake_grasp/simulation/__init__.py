"""Lift simulation of dual-arm grasps in Drake: hydroelastic contact, floating PD grippers."""

from drake_grasp.simulation.lift_protocol import (
    REASONS,
    DisturbanceConfig,
    LiftConfig,
    LiftResult,
    LoadConfig,
    MountGains,
    ShakeConfig,
    reference_lift_config,
)
from drake_grasp.simulation.lift_recording import simulate_pair, write_lift_html
from drake_grasp.simulation.lift_simulator import LiftSimulator
from drake_grasp.simulation.simulate_lift import (
    LiftTask,
    lift_worker_pool,
    run_lift_task,
    simulate_lift,
)

__all__ = [
    "REASONS",
    "DisturbanceConfig",
    "LiftConfig",
    "LiftResult",
    "LiftSimulator",
    "LiftTask",
    "LoadConfig",
    "MountGains",
    "ShakeConfig",
    "lift_worker_pool",
    "reference_lift_config",
    "run_lift_task",
    "simulate_lift",
    "simulate_pair",
    "write_lift_html",
]
