"""Meshcat recordings of measured lifts: a few held and failed pairs, re-run and written as HTML.

Each recording re-runs its pair's episode with the same protocol, so its outcome is the measured
one; a recording that disagrees says so (``Recording.agrees``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.measurements import ObjectMeasurements
from drake_grasp.evaluation.metrics import INVALID_POSE
from drake_grasp.evaluation.sources import EvaluationSource
from drake_grasp.simulation import LiftConfig

# Failures not worth watching: nothing moves (the pair starts in collision or is not a pose).
_UNWATCHABLE = ("initial_penetration", INVALID_POSE)


@dataclass(frozen=True)
class Recording:
    """One written recording.

    Attributes:
        object: object name. pair: the pair's index in its data set file.
        path: the HTML file. reason: the recorded episode's reason.
        measured_held, recorded_held: the measured outcome and the recording's.
    """

    object: str
    pair: int
    path: Path
    reason: str
    measured_held: bool
    recorded_held: bool

    @property
    def agrees(self) -> bool:
        return self.measured_held == self.recorded_held


def choose_recordings(
    objects: list[ObjectMeasurements], count: int
) -> list[tuple[ObjectMeasurements, int]]:
    """Up to ``count`` (object, row of its lifted pairs): held and failed pairs alternately."""
    candidates = {
        held: [
            (m, int(k))
            for m in objects
            for k in np.flatnonzero(
                (m.sim_gsr == held) & (held | ~np.isin(m.sim_reason, _UNWATCHABLE))
            )
        ]
        for held in (True, False)
    }
    chosen = []
    for k in range(count):
        pool = candidates[k % 2 == 0]
        if pool:
            chosen.append(pool.pop(0))
    return chosen


def record_lifts(
    objects: list[ObjectMeasurements],
    sources: dict[str, EvaluationSource],
    *,
    count: int,
    lift: LiftConfig,
    folder: str | os.PathLike,
) -> list[Recording]:
    """Writes ``folder/<object>_pair<i>.html`` for up to ``count`` lifted pairs.

    Args:
        objects: the measurements (their lifted pairs are the candidates).
        sources: file -> its loaded source (``load_source``).
        count: most recordings.
        lift: the protocol the pairs were measured with.
        folder: where the HTML files go.
    """
    from drake_grasp.grippers import load_gripper
    from drake_grasp.simulation import write_lift_html

    recordings = []
    for m, k in choose_recordings(objects, count):
        source = sources[m.file]
        pair = int(m.sim_index[k])
        grippers = tuple(load_gripper(g) for g in m.grippers)
        path = Path(folder) / f"{m.name}_pair{pair}.html"
        result = write_lift_html(source.obj, grippers, source.data.X_WG[pair], path, config=lift)
        recordings.append(
            Recording(
                object=m.name,
                pair=pair,
                path=path,
                reason=str(result.reason[0]),
                measured_held=bool(m.sim_gsr[k]),
                recorded_held=bool(result.success[0]),
            )
        )
    return recordings
