"""Matplotlib renders of an object mesh with gripper outlines (headless, PNG or SVG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from drake_grasp.files import atomic_output  # noqa: E402
from drake_grasp.grippers import GripperSpec  # noqa: E402

# Edges of a box as pairs of corner indices, corners ordered as GripperBox.corners_G.
_BOX_EDGES = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
]
LABEL_COLOURS = {
    "stable": "tab:green",
    "unstable": "tab:red",
    "colliding": "tab:orange",
    "collision-free": "tab:blue",
}
# Faces drawn at most; larger meshes are shown by a random subset (the outline stays readable).
MAX_DRAWN_FACES = 6000


def gripper_outline_segments_W(spec: GripperSpec, X_WG: np.ndarray) -> np.ndarray:
    """Returns the (S, 2, 3) edges, in W (m), of a gripper's open collision boxes at pose X_WG."""
    segments = []
    for box in spec.boxes_open:
        corners_W = box.corners_G() @ X_WG[:3, :3].T + X_WG[:3, 3]
        segments.extend(corners_W[[a, b]] for a, b in _BOX_EDGES)
    return np.array(segments)


def draw_grasp_pairs(
    axes,
    mesh,
    grippers: Sequence[GripperSpec],
    X_WG: np.ndarray,
    *,
    labels: Sequence[str] | None = None,
    contact_points_W: np.ndarray | None = None,
    view: tuple[float, float] = (25.0, -60.0),
    axis_labels: bool = True,
) -> None:
    """Draws an object and dual-arm grasp pairs on one matplotlib 3D axes.

    Args:
        axes: a 3D axes (``projection="3d"``).
        mesh: the object's trimesh (metres, in W).
        grippers: (left, right) gripper specs.
        X_WG: (N, 2, 4, 4) gripper poses in W.
        labels: per pair, one of ``LABEL_COLOURS`` (default: all "stable").
        contact_points_W: optional (N, 4, 3) contact points to mark, metres.
        view: (elevation, azimuth) in degrees.
        axis_labels: label the axes in metres (off for small gallery panels).

    Raises:
        ValueError: a label is not one of ``LABEL_COLOURS``, or labels and pairs differ in number.
    """
    X_WG = np.asarray(X_WG, dtype=float).reshape(-1, 2, 4, 4)
    labels = list(labels) if labels is not None else ["stable"] * len(X_WG)
    if len(labels) != len(X_WG):
        raise ValueError(f"labels: {len(labels)} labels for {len(X_WG)} pairs")
    unknown = sorted(set(labels) - set(LABEL_COLOURS))
    if unknown:
        raise ValueError(f"labels: unknown {unknown}; choose from {sorted(LABEL_COLOURS)}")
    faces = mesh.faces
    normals = mesh.face_normals
    if len(faces) > MAX_DRAWN_FACES:
        keep = np.random.default_rng(0).choice(len(faces), MAX_DRAWN_FACES, replace=False)
        faces, normals = faces[keep], normals[keep]
    shading = 0.45 + 0.5 * np.abs(normals @ np.array([0.3, -0.4, 0.85]))
    colours = np.clip(shading[:, None] * np.array([[0.75, 0.7, 0.6]]), 0, 1)
    axes.add_collection3d(
        Poly3DCollection(mesh.vertices[faces], facecolors=colours, alpha=0.35, linewidths=0)
    )
    everything = [mesh.vertices]
    for pair, label in zip(X_WG, labels, strict=True):
        for spec, pose in zip(grippers, pair, strict=True):
            segments = gripper_outline_segments_W(spec, pose)
            everything.append(segments.reshape(-1, 3))
            axes.add_collection3d(
                Line3DCollection(segments, colors=LABEL_COLOURS[label], linewidths=1.4)
            )
    if contact_points_W is not None:
        points = np.asarray(contact_points_W).reshape(-1, 3)
        points = points[np.isfinite(points).all(axis=1)]
        axes.scatter(*points.T, color="k", s=12, depthshade=False, label="contacts")
    _set_equal_axes(axes, np.concatenate(everything))
    axes.view_init(elev=view[0], azim=view[1])
    if axis_labels:
        axes.set_xlabel("x (m)")
        axes.set_ylabel("y (m)")
        axes.set_zlabel("z (m)")
    else:
        axes.set_xticklabels([])
        axes.set_yticklabels([])
        axes.set_zticklabels([])


def label_legend_handles(labels: Sequence[str]) -> list:
    """Legend lines for the labels in use, in ``LABEL_COLOURS`` order."""
    return [plt.Line2D([], [], color=c, label=n) for n, c in LABEL_COLOURS.items() if n in labels]


def render_grasp_pairs(
    mesh,
    grippers: Sequence[GripperSpec],
    X_WG: np.ndarray,
    path: str | Path,
    *,
    labels: Sequence[str] | None = None,
    contact_points_W: np.ndarray | None = None,
    title: str = "",
    views: Sequence[tuple[float, float]] = ((25.0, -60.0), (60.0, 30.0)),
) -> Path:
    """Draws an object and dual-arm grasp pairs and writes the picture.

    Args:
        mesh: the object's trimesh (metres, in W).
        grippers: (left, right) gripper specs.
        X_WG: (N, 2, 4, 4) gripper poses in W.
        path: output file (.png or .svg), written atomically; its folder is created.
        labels: per pair, one of ``LABEL_COLOURS`` (default: all "stable").
        contact_points_W: optional (N, 4, 3) contact points to mark, metres.
        title: figure title.
        views: (elevation, azimuth) in degrees of each panel.

    Returns:
        The written path.
    """
    X_WG = np.asarray(X_WG, dtype=float).reshape(-1, 2, 4, 4)
    labels = list(labels) if labels is not None else ["stable"] * len(X_WG)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure = plt.figure(figsize=(6 * len(views), 6))
    for panel, view in enumerate(views):
        axes = figure.add_subplot(1, len(views), panel + 1, projection="3d")
        draw_grasp_pairs(
            axes,
            mesh,
            grippers,
            X_WG,
            labels=labels,
            contact_points_W=contact_points_W,
            view=view,
        )
    figure.legend(handles=label_legend_handles(labels), loc="upper right")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    with atomic_output(path) as temporary:
        figure.savefig(temporary, dpi=110)
    plt.close(figure)
    return path


def _set_equal_axes(axes, points_W: np.ndarray) -> None:
    low, high = points_W.min(axis=0), points_W.max(axis=0)
    center, radius = 0.5 * (low + high), 0.5 * (high - low).max()
    for setter, c in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), center, strict=True):
        setter(c - radius, c + radius)
    axes.set_box_aspect((1, 1, 1))
