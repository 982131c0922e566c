"""Pictures of a data set: one per object (its pairs coloured by label) and a gallery of objects.

Colours follow the thesis' figures (``drake_grasp.visualization.LABEL_COLOURS``): green pairs
pass the force-closure test, red ones fail it, orange ones put a gripper into the object or into
the other gripper.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_grasp.files import atomic_output  # noqa: E402
from drake_grasp.grippers import GripperSpec  # noqa: E402
from drake_grasp.visualization.grasp_pictures import (  # noqa: E402
    draw_grasp_pairs,
    label_legend_handles,
)


@dataclass(frozen=True)
class LabelledPairs:
    """Pairs of one object to draw, with their labels.

    Attributes:
        title: the panel's title.
        mesh: the object's trimesh (m, in W).
        grippers: (left, right) gripper specs.
        X_WG: (N, 2, 4, 4) the pairs' gripper poses in W.
        labels: (N,) "stable", "unstable" or "colliding".
    """

    title: str
    mesh: object
    grippers: tuple[GripperSpec, GripperSpec]
    X_WG: np.ndarray
    labels: tuple[str, ...]


def choose_pairs_to_draw(
    X_WG: np.ndarray,
    stable: np.ndarray,
    colliding_X_WG: np.ndarray,
    *,
    per_label: int,
    seed: int = 0,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Up to ``per_label`` stable and unstable pairs (seeded) and one colliding pair.

    Args:
        X_WG: (N, 2, 4, 4) an object's labelled pairs.
        stable: (N,) their force-closure labels.
        colliding_X_WG: (C, 2, 4, 4) pairs known to collide (may be empty).
        per_label: most stable and most unstable pairs.
        seed: seed of the choice.

    Returns:
        The (M, 2, 4, 4) pairs and their M labels.
    """
    rng = np.random.default_rng(seed)
    chosen, labels = [], []
    for label, mask in (("stable", stable), ("unstable", ~stable)):
        index = np.flatnonzero(mask)
        index = index[rng.permutation(len(index))[:per_label]]
        chosen.append(X_WG[index])
        labels += [label] * len(index)
    chosen.append(np.asarray(colliding_X_WG).reshape(-1, 2, 4, 4)[:1])
    labels += ["colliding"] * len(chosen[-1])
    return np.concatenate(chosen), tuple(labels)


def write_gallery(
    entries: list[LabelledPairs], path: str | os.PathLike, *, columns: int = 4
) -> Path:
    """Writes a grid of objects, one panel each, with their pairs coloured by label.

    Args:
        entries: one per panel.
        path: the PNG (or SVG) to write.
        columns: panels per row.

    Raises:
        ValueError: no entries.
    """
    if not entries:
        raise ValueError("write_gallery: no objects to draw")
    columns = min(columns, len(entries))
    rows = math.ceil(len(entries) / columns)
    figure = plt.figure(figsize=(3.6 * columns, 3.6 * rows + 0.6))
    used = set()
    for k, entry in enumerate(entries):
        axes = figure.add_subplot(rows, columns, k + 1, projection="3d")
        draw_grasp_pairs(
            axes, entry.mesh, entry.grippers, entry.X_WG, labels=entry.labels, axis_labels=False
        )
        axes.set_title(entry.title, fontsize=9)
        used.update(entry.labels)
    figure.legend(
        handles=label_legend_handles(sorted(used)),
        loc="lower center",
        ncol=max(1, len(used)),
        frameon=False,
    )
    figure.suptitle("Dual-arm grasp pairs by force-closure label")
    figure.tight_layout(rect=(0, 0.04, 1, 0.97))
    path = Path(path)
    with atomic_output(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)
    return path
