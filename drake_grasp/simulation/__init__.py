"""Lift simulation of dual-arm grasps in Drake: hydroelastic contact, floating PD grippers."""

from typing import TYPE_CHECKING

from drake_grasp.lazy_exports import lazy_exports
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
from drake_grasp.simulation.lift_simulator import LiftSimulator
from drake_grasp.simulation.simulate_lift import (
    LiftTask,
    lift_worker_pool,
    run_lift_task,
    simulate_lift,
)

# The recordings' HTML writer (trimesh) is imported on first use, so that a lift worker
# imports Drake and the simulation only.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "simulate_pair": "drake_grasp.simulation.lift_recording",
        "write_lift_html": "drake_grasp.simulation.lift_recording",
    },
)

if TYPE_CHECKING:
    from drake_grasp.simulation.lift_recording import simulate_pair, write_lift_html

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
